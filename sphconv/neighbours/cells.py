"""Cell lists: the d-dimensional neighbour structure (d = 1, 2, 3).

Contract
--------
``CellList.build(x, radius)`` takes positions ``x`` of shape ``(N, d)`` and the support
radius ``R > 0``.  The neighbours of particle i are all j (i itself included) with

    sqrt(sum_k (x_i[k] - x_j[k])**2) < R

evaluated in float64 in exactly that order: the differences, their squares summed in
axis order 0..d-1 starting from 0.0, ``math.sqrt``, then the strict comparison
(``distance`` below is that expression).  In d = 1 this is the 1D rule ``abs(x_i - x_j)
< R`` of ``sphconv.neighbours.windows`` bit for bit, since ``sqrt(fl(t*t)) == |t|`` in
IEEE double absent underflow and overflow.

The grid.  ``origin`` is the per-axis minimum of x and ``E_k`` the per-axis extent.
Axis k has ``n_k = max(1, floor(E_k / R))`` cells of edge ``size_k = E_k / n_k``, except
that ``n_k`` is lowered (by one, rarely more) while ``E_k / n_k`` falls short of ``R``
plus a rounding margin of ``8 u (E_k + R)`` (``u = 2**-53``; only when ``E_k / R``
is within about ``8 u n_k`` of an integer, as on a lattice with R a multiple of its
spacing): that margin is what makes the stencil exact despite the rounding of the cell
coordinates (below).  An axis with one cell has ``size_k = max(E_k, R)`` (R on an axis of
zero extent), so every ``size_k >= R``.  When ``prod n_k`` exceeds ``max(4 N, 64)`` (a
sparse cloud, a far outlier, a huge box) the axes are coarsened (``size_k`` grows) until
it does not, so memory stays O(N + n_cells) = O(N).  Cells are numbered row-major, the
LAST axis fastest.  Particle p lies in the cell of coordinates ``c_k = min(n_k - 1,
floor((x[k] - origin[k]) / size_k))`` (a particle on the max face joins the last cell).

Why the 3^d stencil is exact: membership implies ``|fl(x_i[k] - x_j[k])| < R`` on every
axis (the rounded sum of squares is at least each rounded square), hence a true
``|x_i[k] - x_j[k]| < R``; the computed coordinates ``fl(fl(x - origin) / size)`` are
within ``2.0001 u E_k / size_k`` of their exact values, so two of them differ by at most
``(R + 4.0002 u E_k) / size_k <= 1`` and their cells by at most one.  (Where squares
underflow, below offsets of ``2**-510``, about 1.5e-154, the rule's distance can be less
than an offset: ``n_k`` is computed with ``max(R, 2**-510)`` in place of R, so no axis
of several cells has cells narrower than that.)

The sort.  A counting sort (cell ids, histogram, prefix sum, stable scatter): O(N +
n_cells) time and memory, deterministic, and stable, so the particles of a cell keep
their input order (sorted 1D input keeps its order: ``order`` is the identity).

Iteration order (what the gradient engine's sums depend on).  The stencil of cell c is
its 3^d neighbouring cells clipped at the grid edges.  As the last axis is fastest, the
(up to) 3 of them along the last axis are contiguous in cell order, so the stencil is
3^(d-1) contiguous runs of particles, ``[lo[r], hi[r])``, which ``stencil_runs`` lists
in increasing cell index (1 run in 1D, up to 3 in 2D and 9 in 3D; an empty run has
``lo == hi`` and is not skipped).  The neighbours of particle p are visited run by run,
each run in increasing p (cell order, not input order).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import prange

from sphconv._jit import jit
from sphconv.values import is_finite_real

__all__ = ["CellList", "stencil_runs", "cell_coords", "distance", "grid_for"]

#: unit roundoff of float64
_U = 2.0 ** -53
#: below this offset a square underflows and the rule's distance can undershoot |offset|:
#: cells are never narrower (only a radius under 1e-154 notices)
_REACH_MIN = 2.0 ** -510
#: cells per block of a parallel pass (one block per prange iteration)
_BLOCK = 64


@jit(inline=True)
def distance(x, p, q, d):
    """``sqrt(sum_k (x[p, k] - x[q, k])**2)`` over the first ``d`` axes in axis order:
    the membership expression (compare it with ``< radius``)."""
    s = 0.0
    for k in range(d):
        t = x[p, k] - x[q, k]
        s += t * t
    return math.sqrt(s)


@jit(inline=True)
def cell_coords(c, shape, out):
    """Fill ``out[:d]`` with the coordinates of row-major cell ``c`` (last axis fastest)
    of a grid of ``shape`` (d ints); return nothing."""
    d = len(shape)
    for k in range(d - 1, -1, -1):
        nk = shape[k]
        out[k] = c % nk
        c //= nk


@jit(inline=True)
def stencil_runs(start, shape, c, lo, hi):
    """The stencil of cell ``c`` as contiguous particle runs: fill ``lo[r], hi[r]`` (int64
    arrays of length >= 3^(d-1)) with the ranges ``[lo, hi)`` in increasing cell order and
    return the number of runs (3^(d-1) inside the grid, fewer at its edges; empty runs
    are kept).  ``shape`` is a tuple of d = 1, 2 or 3 ints (a UniTuple in jitted code,
    so d is a compile-time constant); any other d returns -1."""
    d = len(shape)
    # indices d - 1 etc. rather than constants: a constant index past the end of a
    # shorter tuple would not type, even in a branch that never runs for it
    nl = shape[d - 1]
    rest = c // nl
    cl = c - rest * nl
    a = max(cl - 1, 0)
    b = min(cl + 1, nl - 1) + 1
    if d == 1:
        lo[0] = start[a]
        hi[0] = start[b]
        return 1
    if d == 2:
        n0 = shape[d - 2]
        r = 0
        for i0 in range(max(rest - 1, 0), min(rest + 1, n0 - 1) + 1):
            base = i0 * nl
            lo[r] = start[base + a]
            hi[r] = start[base + b]
            r += 1
        return r
    if d == 3:
        n0 = shape[d - 3]
        n1 = shape[d - 2]
        c0 = rest // n1
        c1 = rest - c0 * n1
        r = 0
        for i0 in range(max(c0 - 1, 0), min(c0 + 1, n0 - 1) + 1):
            for i1 in range(max(c1 - 1, 0), min(c1 + 1, n1 - 1) + 1):
                base = (i0 * n1 + i1) * nl
                lo[r] = start[base + a]
                hi[r] = start[base + b]
                r += 1
        return r
    return -1


@jit
def _bounds(x, lo, hi):
    """Fill ``lo``, ``hi`` with the per-axis min and max of ``x`` (N >= 1); return
    whether every value is finite (one pass; NumPy's strided ``min(axis=0)`` is slower
    than the whole sort)."""
    n, d = x.shape
    finite = True
    for k in range(d):
        lo[k] = x[0, k]
        hi[k] = x[0, k]
    for i in range(n):
        for k in range(d):
            v = x[i, k]
            finite = finite and (v - v == 0.0)
            if v < lo[k]:
                lo[k] = v
            if v > hi[k]:
                hi[k] = v
    return finite


@jit
def _sort_by_cell(x, origin, size, shape, start, xs, order):
    """Counting sort of the particles by cell: fill ``start`` (zeroed, n_cells + 1),
    ``xs`` (the positions in cell order) and ``order`` (their input indices)."""
    n = x.shape[0]
    d = len(shape)
    n_cells = start.size - 1
    cid = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = 0
        for k in range(d):
            nk = shape[k]
            ck = int((x[i, k] - origin[k]) / size[k])  # >= 0, so int() is floor
            if ck > nk - 1:
                ck = nk - 1
            c = c * nk + ck
        cid[i] = c
        start[c + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    cursor = start[:n_cells].copy()
    for i in range(n):
        c = cid[i]
        p = cursor[c]
        cursor[c] = p + 1
        for k in range(d):
            xs[p, k] = x[i, k]
        order[p] = i


@jit(parallel=True)
def _count_neighbours(x, start, shape, radius, order, out):
    """``out[order[p]]`` = the number of neighbours of particle p (itself included), one
    block of cells per parallel iteration (integer counts: identical at any thread
    count)."""
    d = len(shape)
    n_cells = start.size - 1
    m = 3 ** (d - 1)
    for blk in prange((n_cells + _BLOCK - 1) // _BLOCK):
        lo = np.empty(m, dtype=np.int64)
        hi = np.empty(m, dtype=np.int64)
        for c in range(blk * _BLOCK, min(n_cells, (blk + 1) * _BLOCK)):
            nr = stencil_runs(start, shape, c, lo, hi)
            for p in range(start[c], start[c + 1]):
                count = 0
                for r in range(nr):
                    for q in range(lo[r], hi[r]):
                        if distance(x, p, q, d) < radius:
                            count += 1
                out[order[p]] = count


@jit
def _candidate_pairs(start, shape):
    """Sum over cells of (particles in the cell) x (particles in its stencil)."""
    m = 3 ** (len(shape) - 1)
    lo = np.empty(m, dtype=np.int64)
    hi = np.empty(m, dtype=np.int64)
    total = 0
    for c in range(start.size - 1):
        k = start[c + 1] - start[c]
        if k == 0:
            continue
        nr = stencil_runs(start, shape, c, lo, hi)
        s = 0
        for r in range(nr):
            s += hi[r] - lo[r]
        total += k * s
    return total


def _cells_on_axis(extent: float, radius: float, limit: int) -> int:
    """``max(1, floor(E / R))`` cells, lowered until ``E / n`` clears the rounding margin
    (module docstring), and at most ``limit``; computed in float (no int overflow)."""
    if extent <= 0.0:
        return 1
    reach = max(radius, _REACH_MIN)
    safe = reach + 8.0 * _U * (extent + reach)
    m = max(1.0, min(math.floor(min(extent / reach, float(limit))), float(limit)))
    while m > 1.0 and extent / m < safe:
        m -= 1.0
    return int(m)


def _coarsen(cells: list[float], limit: int) -> list[float]:
    """Shrink the counts of the axes with more than one cell by a common factor until
    their product is at most ``limit`` (each pass strictly lowers every such count)."""
    cells = list(cells)
    while math.prod(cells) > limit:
        big = [k for k, m in enumerate(cells) if m > 1.0]
        factor = (math.prod(cells) / limit) ** (1.0 / len(big))
        for k in big:
            m = math.floor(cells[k] / factor)
            cells[k] = float(max(1, min(m, cells[k] - 1)))
    return cells


def grid_for(lo: np.ndarray, hi: np.ndarray, radius: float, n: int):
    """``(shape, size)`` of the grid over the box ``[lo, hi]`` (per-axis float64) for the
    support radius ``radius`` and ``n`` particles: the rule of the module docstring."""
    extent = hi - lo
    limit = max(4 * n, 64)
    cells = [float(_cells_on_axis(float(e), radius, limit)) for e in extent]
    cells = _coarsen(cells, limit)
    shape = tuple(int(m) for m in cells)
    size = np.array([e / m if m > 1 else max(e, radius) for e, m in zip(extent, shape)],
                    dtype=np.float64)
    return shape, size


def _checked(x, radius) -> tuple[np.ndarray, float]:
    x = np.asarray(x)
    if x.ndim != 2:
        raise ValueError(f"x: positions must be a 2D array of shape (N, d), got shape "
                         f"{x.shape}")
    if x.shape[1] not in (1, 2, 3):
        raise ValueError(f"x: positions must have d = 1, 2 or 3 columns, got shape "
                         f"{x.shape}")
    if not (np.issubdtype(x.dtype, np.integer) or np.issubdtype(x.dtype, np.floating)):
        raise ValueError(f"x: positions must be real numbers, got dtype {x.dtype}")
    x = np.ascontiguousarray(x, dtype=np.float64)
    if not (is_finite_real(radius) and radius > 0.0):
        raise ValueError(f"radius: must be a positive finite number, got {radius!r}")
    r = float(radius)
    return x, r


@dataclass(frozen=True, eq=False)
class CellList:
    """Particles sorted by cell on a uniform grid of cells of edge >= ``radius`` (module
    docstring: the grid, the membership rule and the iteration order)."""

    x: np.ndarray        # float64 (N, d) C-contiguous: positions in cell order (a copy)
    order: np.ndarray    # int64 (N,): x[p] == x_original[order[p]]
    start: np.ndarray    # int64 (n_cells + 1,): cell c holds p in [start[c], start[c+1])
    shape: tuple         # d Python ints: cells per axis, row-major, LAST axis fastest
    origin: np.ndarray   # float64 (d,): the low corner of the grid
    size: np.ndarray     # float64 (d,): cell edge per axis, each >= radius
    radius: float        # the support radius R the grid is built for

    @classmethod
    def build(cls, x, radius) -> CellList:
        """The cell list of positions ``x`` ((N, d) with d = 1, 2, 3; copied) for the
        support radius ``radius``.  Raises ValueError, naming the argument, for x not
        2D, not real, not finite or with another d, or a radius not positive finite;
        positions whose extent overflows float64 are refused too."""
        x, r = _checked(x, radius)
        n, d = x.shape
        lo, hi = np.zeros(d), np.zeros(d)
        if n and not _bounds(x, lo, hi):
            raise ValueError("x: positions must be finite (found NaN or inf)")
        with np.errstate(over="ignore"):
            spans = np.isfinite(hi - lo).all()
        if not spans:
            raise ValueError("x: the extent of the positions overflows float64")
        shape, size = grid_for(lo, hi, r, n)
        start = np.zeros(math.prod(shape) + 1, dtype=np.int64)
        xs = np.empty((n, d), dtype=np.float64)
        order = np.empty(n, dtype=np.int64)
        origin = np.ascontiguousarray(lo, dtype=np.float64).copy()
        if n:
            _sort_by_cell(x, origin, size, shape, start, xs, order)
        return cls(x=xs, order=order, start=start, shape=shape, origin=origin, size=size,
                   radius=r)

    @property
    def n(self) -> int:
        """Number of particles N."""
        return int(self.x.shape[0])

    @property
    def dim(self) -> int:
        """Dimension d."""
        return int(self.x.shape[1])

    @property
    def n_cells(self) -> int:
        """Number of cells, ``prod(shape)``."""
        return int(self.start.size - 1)

    @cached_property
    def n_neighbours(self) -> np.ndarray:
        """int64 (N,), read-only, in the ORIGINAL particle order: the exact number of j
        with ``|x_i - x_j| < R``, i itself included (one parallel pass over cells)."""
        out = np.zeros(self.n, dtype=np.int64)
        if self.n:
            _count_neighbours(self.x, self.start, self.shape, self.radius, self.order, out)
        out.flags.writeable = False
        return out

    @cached_property
    def n_pairs(self) -> int:
        """Exact number of ordered pairs (self pairs included): ``sum(n_neighbours)``."""
        return int(self.n_neighbours.sum())

    @cached_property
    def n_pairs_estimate(self) -> int:
        """Upper bound of ``n_pairs``: the candidate pairs of the stencil, in
        O(n_cells * 3^(d-1)) without a distance evaluated (to choose a thread count
        before any pair pass)."""
        return int(_candidate_pairs(self.start, self.shape)) if self.n else 0
