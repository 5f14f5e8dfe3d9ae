"""Dense linear algebra for one small system at a time (n <= 84): what the cells engine
solves per particle.

Matrices are flat float64 arrays, row-major (entry (r, c) at ``r * n + c``), overwritten
in place.  Every function is the textbook algorithm in a fixed order of operations
(plain IEEE, fastmath off), so a result depends only on its inputs:

* ``lu`` / ``lu_solve``: Gaussian elimination with partial pivoting (the first largest
  pivot in absolute value) for the non-symmetric d x d corrections of kgc and cgck;
* ``cholesky`` / ``chol_solve``: the lower factor of a symmetric positive definite
  moment matrix (the reproducing kernels), ``L L^T = A`` in the lower triangle;
* ``norm1``: the 1-norm, the largest absolute column sum.

A factorisation returns False on a pivot that is zero (``lu``) or not positive
(``cholesky``: NaN included); the caller flags the particle singular.  Nothing else
branches on values.
"""
from __future__ import annotations

from sphconv._jit import jit

__all__ = ["lu", "lu_solve", "cholesky", "chol_solve", "norm1", "inverse_norm1_lu",
           "inverse_norm1_chol"]


@jit(inline=True)
def norm1(A, n):
    """``max_c sum_r |A[r, c]|``."""
    best = 0.0
    for c in range(n):
        t = 0.0
        for r in range(n):
            t += abs(A[r * n + c])
        best = max(best, t)
    return best


@jit(inline=True)
def lu(A, n, piv):
    """In-place LU with partial pivoting: ``P A = L U`` (unit L below the diagonal, U on
    and above it), ``piv[k]`` the row swapped into row k.  False if a pivot is zero."""
    ok = True
    for k in range(n):
        p = k
        big = abs(A[k * n + k])
        for r in range(k + 1, n):
            v = abs(A[r * n + k])
            if v > big:
                big = v
                p = r
        piv[k] = p
        if p != k:
            for c in range(n):
                t = A[k * n + c]
                A[k * n + c] = A[p * n + c]
                A[p * n + c] = t
        pv = A[k * n + k]
        if not pv != 0.0:  # zero or NaN
            ok = False
            continue
        for r in range(k + 1, n):
            m = A[r * n + k] / pv
            A[r * n + k] = m
            for c in range(k + 1, n):
                A[r * n + c] -= m * A[k * n + c]
    return ok


@jit(inline=True)
def lu_solve(A, piv, n, b, off):
    """Solve ``A x = b`` in place in ``b[off:off + n]`` with the factors of ``lu``."""
    for k in range(n):
        p = piv[k]
        if p != k:
            t = b[off + k]
            b[off + k] = b[off + p]
            b[off + p] = t
    for r in range(n):
        t = b[off + r]
        for c in range(r):
            t -= A[r * n + c] * b[off + c]
        b[off + r] = t
    for r in range(n - 1, -1, -1):
        t = b[off + r]
        for c in range(r + 1, n):
            t -= A[r * n + c] * b[off + c]
        b[off + r] = t / A[r * n + r]


@jit(inline=True)
def cholesky(A, n):
    """In-place lower Cholesky factor (left-looking); False if a pivot is not > 0."""
    ok = True
    for k in range(n):
        t = A[k * n + k]
        for m in range(k):
            t -= A[k * n + m] * A[k * n + m]
        if not t > 0.0:
            ok = False
        lkk = t ** 0.5
        A[k * n + k] = lkk
        for r in range(k + 1, n):
            u = A[r * n + k]
            for m in range(k):
                u -= A[r * n + m] * A[k * n + m]
            A[r * n + k] = u / lkk
    return ok


@jit(inline=True)
def chol_solve(L, n, b, off):
    """Solve ``(L L^T) x = b`` in place in ``b[off:off + n]``."""
    for r in range(n):
        t = b[off + r]
        for m in range(r):
            t -= L[r * n + m] * b[off + m]
        b[off + r] = t / L[r * n + r]
    for r in range(n - 1, -1, -1):
        t = b[off + r]
        for m in range(r + 1, n):
            t -= L[m * n + r] * b[off + m]
        b[off + r] = t / L[r * n + r]


@jit(inline=True)
def inverse_norm1_lu(A, piv, n, col):
    """``||A^-1||_1`` from the factors of ``lu`` (n solves with unit vectors in ``col``,
    scratch of n doubles)."""
    best = 0.0
    for c in range(n):
        for r in range(n):
            col[r] = 1.0 if r == c else 0.0
        lu_solve(A, piv, n, col, 0)
        t = 0.0
        for r in range(n):
            t += abs(col[r])
        best = max(best, t)
    return best


@jit(inline=True)
def inverse_norm1_chol(L, n, col):
    """``||A^-1||_1`` from the factor of ``cholesky`` (scratch ``col`` of n doubles)."""
    best = 0.0
    for c in range(n):
        for r in range(n):
            col[r] = 1.0 if r == c else 0.0
        chol_solve(L, n, col, 0)
        t = 0.0
        for r in range(n):
            t += abs(col[r])
        best = max(best, t)
    return best
