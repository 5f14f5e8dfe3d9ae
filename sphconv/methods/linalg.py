"""Batched small symmetric positive definite solves, one system per chunk row position.

Layout ("chunk rows")
---------------------
A chunk of ``cnt`` particles keeps each scalar quantity as a *row* of ``ld >= cnt``
doubles: particle q of the chunk owns position q of every row, and row number k starts
at ``k * ld`` in a flat float64 array.  A batch of n x n matrices is then a set of
rows, one per entry:

* a matrix read by ``norm1`` or ``cholesky`` has entry (r, c) in row ``index[r n + c]``
  of its array (``index``: uint64, n * n values), so a caller can point entries at
  shared rows, e.g. the Hankel moment matrix ``M_rc = M_{r+c}`` of the line engine,
  without copying;
* a factor L or an inverse V is dense: entry (r, c) in row ``r n + c``;
* a vector x has entry r in row ``base + r * stride`` (``stride = 1`` for a vector of
  its own, ``stride = n`` for column ``base`` of a dense matrix).

Every function loops over q innermost, so the loops over the batch vectorise and the
dependent divisions of different particles overlap.  Nothing branches on a value: a
particle whose factorisation meets a non-positive pivot gets ``ok[q] = False`` and is
carried along with NaNs or infinities (``error_model="numpy"``), for the caller to
flag.  Arithmetic is plain IEEE (fastmath off), every entry computed with the same
operations in the same order as the textbook per-particle algorithm (left-looking
Cholesky, forward then backward substitution), so results do not depend on ``cnt``,
on ``ld`` or on the thread count; tests/reference.py has the per-particle twin that
tests/test_linalg.py compares against bit for bit.

Scratch: ``t1``, ``t2`` are rows (at least ``cnt`` doubles each) the functions
overwrite.

Calling from jitted code: pass integer arguments as variables or ``int64(...)``, not as
bare constants.  Numba compiles one specialisation of a callee per distinct integer
literal, so ``forward(..., 0, ...)`` and ``forward(..., -1, ...)`` would compile it
twice; ``methods.line.rkp._rkp_finish`` shows the pattern.  ``solve`` and ``inverse`` are
inlined into their callers (``jit(inline=True)``: they only call ``forward`` and
``backward``), which spares their callers two more compiled copies of those two
(about 0.5 s of a cold compile of rk_p).
"""
from __future__ import annotations

import numpy as np
from numba import int64, uint64

from sphconv._jit import jit

__all__ = ["dense_index", "norm1", "cholesky", "forward", "backward", "solve", "inverse"]


@jit(inline=True)
def dense_index(n):
    """The ``index`` of a dense n x n matrix: entry (r, c) in row r n + c."""
    idx = np.empty(n * n, dtype=np.uint64)
    for k in range(n * n):
        idx[k] = k
    return idx


@jit
def norm1(A, index, n, cnt, ld, out, t1):
    """``out[q] = max_r sum_c |A_rc|``, the largest absolute row sum (the 1-norm of a
    symmetric matrix; for a computed inverse, rows are summed as they are stored)."""
    un = uint64(n)
    uld = uint64(ld)
    for q in range(cnt):
        out[q] = 0.0
    for r in range(un):
        for q in range(cnt):
            t1[q] = 0.0
        for c in range(un):
            e = index[r * un + c] * uld
            for q in range(cnt):
                t1[q] += abs(A[e + q])
        for q in range(cnt):
            out[q] = max(out[q], t1[q])


@jit
def cholesky(A, index, n, cnt, ld, L, ok, t1, t2):
    """Lower factor ``L L^T = A`` (L dense, its upper part untouched); ``ok[q]`` is
    and-ed with "every pivot of particle q is > 0" (NaN or inf entries follow a failed
    pivot)."""
    un = uint64(n)
    uld = uint64(ld)
    for k in range(un):
        akk = index[k * un + k] * uld
        for q in range(cnt):
            t1[q] = A[akk + q]
        for m in range(k):
            lkm = (k * un + m) * uld
            for q in range(cnt):
                t1[q] -= L[lkm + q] * L[lkm + q]
        lkk = (k * un + k) * uld
        for q in range(cnt):
            ok[q] = ok[q] & (t1[q] > 0.0)
            L[lkk + q] = np.sqrt(t1[q])
        for r in range(k + 1, un):
            ark = index[r * un + k] * uld
            for q in range(cnt):
                t2[q] = A[ark + q]
            for m in range(k):
                lrm = (r * un + m) * uld
                lkm = (k * un + m) * uld
                for q in range(cnt):
                    t2[q] -= L[lrm + q] * L[lkm + q]
            lrk = (r * un + k) * uld
            for q in range(cnt):
                L[lrk + q] = t2[q] / L[lkk + q]


@jit
def forward(L, n, cnt, ld, B, bbase, unit, X, xbase, xstride, t1):
    """Solve ``L y = rhs`` into X (entry r in row ``xbase + r xstride``).

    ``rhs`` is the unit vector ``e_unit`` if ``unit >= 0``, else entry r is row
    ``bbase + r`` of B.
    """
    un = uint64(n)
    uld = uint64(ld)
    for r in range(un):
        if unit >= 0:
            e = 1.0 if r == unit else 0.0
            for q in range(cnt):
                t1[q] = e
        else:
            br = (uint64(bbase) + r) * uld
            for q in range(cnt):
                t1[q] = B[br + q]
        for m in range(r):
            lrm = (r * un + m) * uld
            xm = (uint64(xbase) + m * uint64(xstride)) * uld
            for q in range(cnt):
                t1[q] -= L[lrm + q] * X[xm + q]
        lrr = (r * un + r) * uld
        xr = (uint64(xbase) + r * uint64(xstride)) * uld
        for q in range(cnt):
            X[xr + q] = t1[q] / L[lrr + q]


@jit
def backward(L, n, cnt, ld, X, xbase, xstride, t1):
    """Solve ``L^T z = y`` in place in X (layout of ``forward``)."""
    un = uint64(n)
    uld = uint64(ld)
    for r in range(un - uint64(1), -1, -1):
        xr = (uint64(xbase) + r * uint64(xstride)) * uld
        for q in range(cnt):
            t1[q] = X[xr + q]
        for m in range(r + 1, un):
            lmr = (m * un + r) * uld
            xm = (uint64(xbase) + m * uint64(xstride)) * uld
            for q in range(cnt):
                t1[q] -= L[lmr + q] * X[xm + q]
        lrr = (r * un + r) * uld
        for q in range(cnt):
            X[xr + q] = t1[q] / L[lrr + q]


@jit(inline=True)
def solve(L, n, cnt, ld, B, bbase, unit, X, xbase, xstride, t1):
    """Solve ``(L L^T) x = rhs`` into X: ``forward`` then ``backward``."""
    forward(L, n, cnt, ld, B, bbase, unit, X, xbase, xstride, t1)
    backward(L, n, cnt, ld, X, xbase, xstride, t1)


@jit(inline=True)
def inverse(L, n, cnt, ld, V, t1):
    """``V = (L L^T)^-1`` (dense), column by column: ``solve`` with e_col."""
    for col in range(int64(n)):
        solve(L, n, cnt, ld, V, int64(0), col, V, col, int64(n), t1)
