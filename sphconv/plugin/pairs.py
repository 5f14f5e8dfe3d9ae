"""The neighbour map of a plugin method: every pair within the support, per particle.

``build_pairs(prepared)`` turns a ``Prepared`` of the cells engine (particles in cell order, their cell
list) into a ``Pairs``: for particle i (cell order) its neighbours ``j[k]`` for
``start[i] <= k < start[i + 1]``, self included, in the order the built-in methods visit
them (``sphconv.methods.cells.engine.gather``: the stencil's runs of cells in order, each run in
increasing j), with the same numbers the built-in methods sum:

    s[k, :]   (x_i - x_j) / h, the scaled offset (0 for the self pair)
    w[k]      V_j W_ij
    gw[k, :]  h V_j grad_i W_ij      (0 for the self pair)

so ``sum_k w[k] f_j`` is the SPH interpolant of f at i and ``sum_k gw[k] (f_j - f_i) / h``
its difference-form gradient; moments in s are O(1) whatever dx and eta are (rule 2 of
the method contract, ``sphconv.methods.registry``).  Memory: ``8 (2 d + 2)`` bytes per
pair plus the start array, built in one parallel pass (the counts come from the cell
list's ``n_neighbours``, computed once per prepared particles).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import int64, prange

from sphconv._jit import jit
from sphconv.methods.cells.engine import CELL_CHUNK, MAX_RUNS, chunk_bounds, chunk_scratch, gather
from sphconv.neighbours.cells import stencil_runs

__all__ = ["Pairs", "build_pairs", "pair_bytes", "pair_list_bytes"]


class Pairs(NamedTuple):
    """The pairs of every particle (module docstring); arrays, C-contiguous."""

    #: int64 (n + 1,): particle i's pairs are ``start[i] <= k < start[i + 1]``.
    start: np.ndarray
    #: int64 (P,): the neighbour j of pair k (cell order, like ``Context.x``).
    j: np.ndarray
    #: float64 (P, d): ``(x_i - x_j) / h``.
    s: np.ndarray
    #: float64 (P,): ``V_j W_ij``.
    w: np.ndarray
    #: float64 (P, d): ``h V_j grad_i W_ij``.
    gw: np.ndarray

    @property
    def counts(self) -> np.ndarray:
        """int64 (n,): each particle's neighbours, self included."""
        return np.diff(self.start)


def pair_bytes(d: int) -> int:
    """Bytes per pair of a ``Pairs`` in d dimensions."""
    return 8 * (2 * d + 2)


def pair_list_bytes(n: int, d: int, support: float) -> int:
    """Estimated bytes of the ``Pairs`` of ``n`` lattice particles whose support radius is
    ``support`` spacings (``kappa eta``): the ball's volume in spacings per particle
    (2 s, pi s^2, 4/3 pi s^3), times :func:`pair_bytes`, plus the start array."""
    s = float(support)
    per = {1: 2.0 * s, 2: math.pi * s * s, 3: 4.0 / 3.0 * math.pi * s * s * s}[d]
    return int(n) * (int(math.ceil(per)) * pair_bytes(d) + 8)


@jit(parallel=True)
def _fill(x, vol, h, sid, qscale, norm, radius, start, shape, offsets, jo, so, wo, go,
          short):
    """Fill the pairs of every particle from ``gather``, one chunk of cells per ``prange``
    iteration (its scratch as in ``sweep_cells``); ``short[i] = 1`` where the members
    found do not fill particle i's slots exactly (the count and the gather disagreed)."""
    d = len(shape)
    bounds = chunk_bounds(start, int64(CELL_CHUNK))
    hd = 1.0
    for _ in range(d):
        hd *= h
    r2hi = radius * radius * (1.0 + 1e-14)
    for q in prange(bounds.size - 1):
        c0 = bounds[q]
        c1 = bounds[q + 1]
        lo = np.empty(MAX_RUNS, dtype=np.int64)
        hi = np.empty(MAX_RUNS, dtype=np.int64)
        cap = (chunk_scratch(start, shape, c0, c1, lo, hi) + 3) // 4 * 4
        J = np.empty(cap, dtype=np.int64)
        S = np.empty(d * cap)
        A = np.empty(cap)
        B = np.empty(d * cap)
        R = np.empty(cap)
        Q = np.empty(cap)
        W = np.empty(cap)
        D = np.empty(cap)
        for c in range(c0, c1):
            if start[c + 1] == start[c]:
                continue
            nr = stencil_runs(start, shape, c, lo, hi)
            for i in range(start[c], start[c + 1]):
                cnt, n_in = gather(d, x, vol, h, hd, sid, qscale, norm, radius, r2hi, i, lo,
                                   hi, nr, cap, J, S, A, B, R, Q, W, D, True)
                k = offsets[i]
                end = offsets[i + 1]
                for t in range(cnt):
                    if Q[t] < np.inf and k < end:  # inside the support
                        jo[k] = J[t]
                        wo[k] = A[t]
                        for a in range(d):
                            so[k, a] = S[a * cap + t]
                            go[k, a] = B[a * cap + t]
                        k += 1
                short[i] = 0 if k == end and n_in == end - offsets[i] else 1


def build_pairs(prepared) -> Pairs:
    """The ``Pairs`` of a ``sphconv.api.Prepared`` on the cells engine (module docstring)."""
    cl = prepared.neighbours
    n, d = prepared.n, prepared.dim
    counts = np.asarray(cl.n_neighbours)[cl.order]  # cell order
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    p = int(start[-1])
    j = np.empty(p, dtype=np.int64)
    s = np.empty((p, d))
    w = np.empty(p)
    gw = np.empty((p, d))
    if n:
        short = np.zeros(n, dtype=np.int8)
        _fill(prepared.x, prepared.volume, prepared.h, prepared.kernel.index, prepared.qscale,
              prepared.norm, prepared.radius, cl.start, cl.shape, start, j, s, w, gw, short)
        if short.any():  # the cell list's count and the gather's rule must agree
            i = int(np.argmax(short))
            raise RuntimeError(f"pair map: particle {i} (cell order) has another number of "
                               f"neighbours in the gather than in the cell list's count "
                               f"({int(counts[i])}); a bug in sphconv, please report it")
    return Pairs(start, j, s, w, gw)
