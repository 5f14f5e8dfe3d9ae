"""The cells engine: every method in d = 1, 2, 3 dimensions, on a cell list.

Contract (what a method module gets from here)
----------------------------------------------
Particles arrive in cell order (``sphconv.neighbours.cells.CellList``: ``x`` (N, d),
``start``, ``shape``; ``vol`` and ``f`` permuted alike, ``f`` of shape (N, m)).  For
particle i, ``gather`` collects every j with ``sqrt(sum_k (x_i[k] - x_j[k])^2) < R``
(the cell list's membership rule, self included), visiting the cell's stencil runs in
order and each run in increasing j, and fills, for the ``cnt`` neighbours t < cnt:

    J[t]               the neighbour's index j (cell order)
    S[k cap + t]       s_k = (x_i[k] - x_j[k]) / h, the scaled offset
    A[t]               a = V_j W_ij = V_j / h^d * norm * w(|s| qscale)   (if with_w)
    B[k cap + t]       b_k = h V_j dW_ij/dx_i[k]
                         = V_j / h^d * (norm qscale) * dw(|s| qscale) * s_k / |s|
                       (0 at s = 0)

with ``cap`` the scratch length (at least the chunk's largest stencil).  The kernel's
shape is evaluated for all neighbours of a particle in one call (``sphconv.kernels.
shape_eval``, through the kernel index's address).  A method then sums over t in increasing
order and writes particle i's results at ``perm[i]`` (the caller's original order), so
every result is a fixed sequence of IEEE operations on the particle's neighbours,
whatever the thread count or the chunking (fastmath off).

How it runs
-----------
``run_cells`` splits the cells into chunks holding about ``CELL_CHUNK`` particles
(boundaries from the particle counts, so empty cells cost nothing), one ``prange``
iteration each; the method's chunk function is called through its address (as in the
line engine, ``sphconv._jit``).  A chunk allocates its scratch once.  Memory is O(N)
for the arguments and O(chunk stencil) per thread: no pair list.
"""
from __future__ import annotations

import math

import numpy as np
from numba import int64, prange, uint64

from sphconv._jit import address_of, call_native, jit
from sphconv.kernels.index import shape_eval
from sphconv.neighbours.cells import stencil_runs

__all__ = ["CELL_CHUNK", "MAX_RUNS", "run_cells", "sweep_cells", "gather", "chunk_scratch",
           "chunk_bounds", "take_rows"]

#: Particles per chunk of the parallel loop (about).
CELL_CHUNK = 256
#: Most runs of cells a stencil row has (3^(d-1) for d <= 3).
MAX_RUNS = 9


@jit
def take_rows(f, order, out):
    """``out[p] = f[order[p]]`` for 2D f: the field in cell order (``order`` a
    ``CellList.order``), what every cells routine reads."""
    for p in range(order.size):
        for c in range(f.shape[1]):
            out[p, c] = f[order[p], c]


@jit(wrappers=False)
def chunk_bounds(start, target):
    """Cell indices ``b`` with chunk q holding cells [b[q], b[q + 1]): each chunk gets
    whole cells until it holds at least ``target`` particles."""
    ncell = start.size - 1
    n = start[ncell]
    est = n // target + 2
    b = np.empty(est + 1, dtype=np.int64)
    q = 0
    b[0] = 0
    c = 0
    while c < ncell:
        first = start[c]
        while c < ncell and start[c + 1] - first < target:
            c += 1
        if c < ncell:
            c += 1
        q += 1
        b[q] = c
    return b[:q + 1]


@jit
def chunk_scratch(start, shape, c0, c1, lo, hi):
    """``cap``: the largest stencil (particles in a cell's runs) of the cells [c0, c1)."""
    cap = 1
    for c in range(c0, c1):
        if start[c + 1] > start[c]:
            nr = stencil_runs(start, shape, c, lo, hi)
            tot = 0
            for r in range(nr):
                tot += hi[r] - lo[r]
            cap = max(cap, tot)
    return cap


@jit(inline=True)
def gather(d, x, vol, h, hd, sid, qscale, norm, radius, r2hi, i, lo, hi, nr, cap, J, S, A,
           B, R, Q, W, D, with_w):
    """Fill the neighbour arrays of particle i (module docstring); return ``(cnt, n_in)``:
    the slots filled and how many of them are neighbours.

    The ``cnt - n_in`` other slots are candidates just outside the support (``r^2``
    below ``r2hi`` but ``sqrt(r^2) >= R``): their shape values are exact zeros (the
    shape is evaluated at q = inf), so their ``a`` and ``b`` are +0.0 and add nothing
    to any sum; a method loops over all ``cnt`` slots and counts ``n_in``.

    Why this is long: the candidate scan, the shape evaluation and the scaled values
    are three passes over the same scratch, kept together for the compiler.  ``d`` is
    ``len(shape)``, a compile-time constant, so the loops over axes unroll."""
    cnt = 0
    # pass 1: every candidate of the runs, kept when r^2 < r2hi (a superset of the
    # members), branch-free (the store always happens, the count moves only on a keep)
    for r in range(nr):
        for j in range(lo[r], hi[r]):
            r2 = 0.0
            for k in range(d):
                t = x[i, k] - x[j, k]
                S[k * cap + cnt] = t
                r2 += t * t
            J[cnt] = j
            R[cnt] = r2
            cnt += 1 if r2 < r2hi else 0
    # pass 2: the exact rule sqrt(r^2) < R; q = inf outside it
    n_in = 0
    qh = qscale / h
    # unsigned indices in the loops over slots: no negative-index wraparound code, which
    # would keep them from vectorising
    for t in range(uint64(cnt)):
        dist = math.sqrt(R[t])
        inside = dist < radius
        R[t] = dist
        Q[t] = dist * qh if inside else np.inf
        n_in += 1 if inside else 0
    shape_eval(sid, Q, int64(cnt), W, D, with_w)
    # one division per pair: the rest are products with 1 / h and 1 / h^d (exact
    # reciprocals when h is a power of two, so scaling x, vol and h by one scales grad
    # exactly, rule 2 of the registry)
    ih = 1.0 / h
    ihd = 1.0 / hd
    nq = norm * qscale
    ucap = uint64(cap)
    for t in range(uint64(cnt)):
        j = uint64(J[t])
        vj = vol[j] * ihd
        rs = R[t] * ih
        g = vj * nq * D[t] / (rs if rs > 0.0 else np.inf)
        for k in range(d):
            e = uint64(k) * ucap + t
            sk = S[e] * ih
            S[e] = sk
            B[e] = g * sk
        if with_w:
            A[t] = vj * norm * W[t]
    return cnt, n_in


@jit(inline=True)
def sweep_cells(x, vol, f, h, sid, qscale, norm, radius, start, shape, tabs, cond_limit,
                perm, grad, cond, flag, c0, c1, body, work_len, slot_len, with_w):
    """For every particle i of the cells [c0, c1): ``gather`` its neighbours, then
    ``body(d, i, cnt, n_in, cap, J, S, A, B, f, tabs, cond_limit, h, perm, grad, cond, flag,
    work, iwork)``, where ``work`` is a chunk scratch of ``work_len`` doubles for the
    method's sums (the body zeroes what it uses), followed by ``slot_len`` doubles per
    neighbour slot (``cap`` slots), and ``iwork`` 16 int64 (pivots).  Inlined into each method's
    chunk function."""
    d = len(shape)
    lo = np.empty(MAX_RUNS, dtype=np.int64)
    hi = np.empty(MAX_RUNS, dtype=np.int64)
    # a multiple of 4, with room to pad a particle's slots to one (methods.cells.rk._dot4)
    cap = (chunk_scratch(start, shape, c0, c1, lo, hi) + 3) // 4 * 4
    J = np.empty(cap, dtype=np.int64)
    S = np.empty(d * cap)
    A = np.empty(cap)
    B = np.empty(d * cap)
    R = np.empty(cap)
    Q = np.empty(cap)
    W = np.empty(cap)
    D = np.empty(cap)
    work = np.empty(max(work_len + slot_len * cap, 1))
    iwork = np.empty(16, dtype=np.int64)
    hd = 1.0
    for _ in range(d):
        hd *= h
    r2hi = radius * radius * (1.0 + 1e-14)
    for c in range(c0, c1):
        if start[c + 1] == start[c]:
            continue
        nr = stencil_runs(start, shape, c, lo, hi)
        for i in range(start[c], start[c + 1]):
            cnt, n_in = gather(d, x, vol, h, hd, sid, qscale, norm, radius, r2hi, i, lo, hi, nr,
                               cap, J, S, A, B, R, Q, W, D, with_w)
            body(d, i, cnt, n_in, cap, J, S, A, B, f, tabs, cond_limit, h, perm, grad, cond,
                 flag, work, iwork)


@jit(inline=True)
def run_cells(chunk, x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs,
              cond_limit, perm, grad, cond, flag):
    """The body of every cells routine: ``chunk(<the routine's arguments>, c0, c1)`` for
    each chunk of cells (``chunk_bounds``), one ``prange`` iteration each, the chunk
    called through its address."""
    bounds = chunk_bounds(start, int64(CELL_CHUNK))
    at = address_of(chunk, x, vol, f, h, sid, qscale, norm, radius, start, shape, order,
                    tabs, cond_limit, perm, grad, cond, flag, int64(0), int64(0))
    for q in prange(bounds.size - 1):
        call_native(at, x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs,
                    cond_limit, perm, grad, cond, flag, bounds[q], bounds[q + 1])
