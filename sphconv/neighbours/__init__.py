"""Neighbour structures: who interacts with whom within the support radius.

``windows`` (module ``sphconv.neighbours.windows``): contiguous windows ``lo <= j < hi``
on sorted 1D positions, what the 1D line engine of ``sphconv.methods`` reads.
``CellList`` (module ``sphconv.neighbours.cells``): the d-dimensional cell list (d = 1,
2, 3) the cells engine reads, with ``stencil_runs``, the runs of cells a particle's
support can reach.

``from sphconv.neighbours import windows`` gives the function: it shadows the module
of the same name as an attribute of this package, so reach the module itself (for
example ``_windows``) with ``importlib.import_module("sphconv.neighbours.windows")``.
"""
from __future__ import annotations

from sphconv.neighbours.windows import windows, windows_and_pairs
from sphconv.neighbours.cells import CellList, stencil_runs

__all__ = ["windows", "windows_and_pairs", "CellList", "stencil_runs"]
