"""Every table of the analysis written at once: the top of sphconv.analysis.

:func:`write_analysis` analyses a results folder's cases table once
(:func:`sphconv.analysis.slopes.analyse`) and writes, beside it, the slopes and points
tables, cheapest.md (:func:`sphconv.analysis.cheapest.cheapest_table`) and methods.md
(:func:`sphconv.analysis.methods_table.methods_table`).  It sits on top of those
modules so that none of them imports another's writer: slopes knows nothing of the
tables built from its points.
"""
from __future__ import annotations

from pathlib import Path

from sphconv.analysis.cheapest import cheapest_table
from sphconv.analysis.methods_table import methods_table
from sphconv.analysis.slopes import analyse, write_points_and_slopes
from sphconv.results.store import atomic_write, read_cases

__all__ = ["write_analysis"]


def write_analysis(results_dir, targets=(1e-2, 1e-4, 1e-6, 1e-8)) -> list[Path]:
    """Write slopes/points (parquet and csv), cheapest.md and methods.md beside the cases.

    Parameters
    ----------
    results_dir : path
        A results folder with a cases table.
    targets : sequence of float
        The rmse targets of cheapest.md.

    Returns
    -------
    list of Path
        The tables written, then cheapest.md and methods.md.
    """
    root = Path(results_dir)
    cases = read_cases(root)
    points, slope_rows = analyse(cases)  # once, for the tables and cheapest.md
    paths = write_points_and_slopes(root, points, slope_rows)
    md = root / "cheapest.md"
    text = cheapest_table(None, targets, points=points)
    atomic_write(md, lambda p: p.write_text(text))
    mt = root / "methods.md"
    table = methods_table(cases, slope_rows)
    atomic_write(mt, lambda p: p.write_text(table))
    return paths + [md, mt]
