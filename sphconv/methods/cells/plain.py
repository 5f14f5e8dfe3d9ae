"""sph, sph_diff, kgc and cgck on the cells engine (d = 1, 2, 3), and the kernel sum.

Notation of ``sphconv.methods.cells.engine``: ``s = (x_i - x_j) / h``, ``a = V_j W_ij``,
``b_k = h V_j dW_ij/dx_i[k]``; sums run over the neighbours of particle i in the
engine's order; f has m components, each with the same neighbours and corrections.

* ``sph``       ``h grad_k = sum f_j b_k``;
* ``sph_diff``  ``h grad_k = sum (f_j - f_i) b_k``;
* ``kgc``       ``M_kl = -sum b_k s_l`` (= sum V_j dW/dx_i[k] (x_j - x_i)_l, continuum
                value I), ``h M grad = sum (f_j - f_i) b``; needs d + 1 neighbours;
* ``cgck``      the same d x d correction built from the Shepard kernel's exact
                gradient ``h V_j grad W~_j = (b_j - a_j gamma) / m0``, ``gamma =
                sum b / m0``, ``m0 = sum a``: ``M~ = (-sum b s^T + gamma (sum a s)^T) /
                m0``, ``h M~ grad = (sum f_j b - gamma sum f_j a) / m0`` (summing f_j,
                eq. 12 of the paper as in 1D); needs d + 1 neighbours.

In d = 1 these are the line engine's formulas (``sphconv.methods.line.plain``) up to the order of the
floating-point operations.  ``cond``: NaN for sph and sph_diff; for kgc
``max(cond_1(M), ||M^-1||_1)``, which in 1D is the line engine's ``1 / |A|`` (the
amplification of the correction; a well-conditioned but small M is caught too); for
cgck also ``1 / m0``.  A zero pivot of the partially pivoted LU (or ``m0 <= 0``) is
singular.
"""
from __future__ import annotations

import numpy as np

from sphconv._jit import jit
from sphconv.statuses import FLAG_OK
from sphconv.methods.cells.engine import run_cells, sweep_cells
from sphconv.methods.line.engine import first_flag
from sphconv.methods.small import inverse_norm1_lu, lu, lu_solve, norm1

__all__ = ["sph_nd", "sph_diff_nd", "kgc_nd", "cgck_nd", "kernel_sum_nd"]


@jit(inline=True)
def _plain_body(d, i, cnt, n_in, cap, J, S, A, B, f, tabs, cond_limit, h, perm, grad, cond, flag, work,
                diff):
    m = f.shape[1]
    o = perm[i]
    # d scalar sums (d is a compile-time constant: the dead ones vanish), so each pair
    # costs d independent adds rather than d passes over the neighbours
    for c in range(m):
        fi = f[i, c] if diff else 0.0
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        for t in range(cnt):
            fj = f[J[t], c] - fi
            g0 += fj * B[t]
            if d > 1:
                g1 += fj * B[cap + t]
            if d > 2:
                g2 += fj * B[2 * cap + t]
        grad[o, c, 0] = g0 / h
        if d > 1:
            grad[o, c, 1] = g1 / h
        if d > 2:
            grad[o, c, 2] = g2 / h
    cond[o] = np.nan
    flag[o] = FLAG_OK


@jit(inline=True)
def _sph_body(d, i, cnt, n_in, cap, J, S, A, B, f, tabs, cond_limit, h, perm, grad, cond, flag, work, iwork):
    _plain_body(d, i, cnt, n_in, cap, J, S, A, B, f, tabs, cond_limit, h, perm, grad, cond, flag, work,
                False)


@jit(inline=True)
def _sph_diff_body(d, i, cnt, n_in, cap, J, S, A, B, f, tabs, cond_limit, h, perm, grad, cond, flag,
                   work, iwork):
    _plain_body(d, i, cnt, n_in, cap, J, S, A, B, f, tabs, cond_limit, h, perm, grad, cond, flag, work,
                True)


@jit(inline=True)
def _corrected(i, n_in, h, M, G, m, d, work, piv, cond_limit, extra, bad, perm, grad, cond,
               flag):
    """Solve ``M grad_c = G_c / h`` (d x d, M in work[0:d*d] overwritten, G_c at
    work[G + c d]) and write grad, cond, flag of particle i (module docstring)."""
    mn = norm1(work[M:M + d * d], d)
    ok = lu(work[M:M + d * d], d, piv)
    inv = inverse_norm1_lu(work[M:M + d * d], piv, d, work[G + m * d:])
    ci = max(mn * inv, inv, extra) if ok else np.inf
    fl = first_flag(n_in < d + 1, (not ok) | bad, ci > cond_limit)
    o = perm[i]
    cond[o] = ci
    flag[o] = fl
    for c in range(m):
        if fl == FLAG_OK:
            lu_solve(work[M:M + d * d], piv, d, work, G + c * d)
        for k in range(d):
            grad[o, c, k] = work[G + c * d + k] / h if fl == FLAG_OK else np.nan


@jit(inline=True)
def _kgc_body(d, i, cnt, n_in, cap, J, S, A, B, f, tabs, cond_limit, h, perm, grad, cond, flag, work, iwork):
    m = f.shape[1]
    G = d * d
    for e in range(G + m * d):
        work[e] = 0.0
    for t in range(cnt):
        j = J[t]
        for k in range(d):
            bk = B[k * cap + t]
            for l in range(d):
                work[k * d + l] -= bk * S[l * cap + t]
            for c in range(m):
                work[G + c * d + k] += (f[j, c] - f[i, c]) * bk
    _corrected(i, n_in, h, 0, G, m, d, work, iwork, cond_limit, 0.0, False, perm, grad, cond, flag)


@jit(inline=True)
def _cgck_body(d, i, cnt, n_in, cap, J, S, A, B, f, tabs, cond_limit, h, perm, grad, cond, flag, work, iwork):
    m = f.shape[1]
    # work: M~ (d d) | G~ (m d) | solve scratch (d) | m1 (d) | d0 (d) | f0 (m)
    G = d * d
    M1 = G + m * d + d
    D0 = M1 + d
    F0 = D0 + d
    for e in range(F0 + m):
        work[e] = 0.0
    m0 = 0.0
    for t in range(cnt):
        j = J[t]
        a = A[t]
        m0 += a
        for l in range(d):
            work[M1 + l] += a * S[l * cap + t]
        for k in range(d):
            bk = B[k * cap + t]
            work[D0 + k] += bk
            for l in range(d):
                work[k * d + l] -= bk * S[l * cap + t]
            for c in range(m):
                work[G + c * d + k] += f[j, c] * bk
        for c in range(m):
            work[F0 + c] += f[j, c] * a
    for k in range(d):
        gam = work[D0 + k] / m0
        for l in range(d):
            work[k * d + l] = (work[k * d + l] + work[M1 + l] * gam) / m0
        for c in range(m):
            work[G + c * d + k] = (work[G + c * d + k] - work[F0 + c] * gam) / m0
    _corrected(i, n_in, h, 0, G, m, d, work, iwork, cond_limit, 1.0 / m0, not m0 > 0.0, perm, grad,
               cond, flag)


@jit(inline=True)
def _ksum_body(d, i, cnt, n_in, cap, J, S, A, B, f, tabs, cond_limit, h, perm, grad, cond, flag, work, iwork):
    t_sum = 0.0
    for t in range(cnt):
        t_sum += A[t]
    o = perm[i]
    cond[o] = t_sum
    flag[o] = FLAG_OK


# One chunk function and one routine per method: Numba caches only module-level
# functions, so they cannot come from a factory (see sphconv.methods.line.plain).
@jit(wrappers=False)
def _sph_chunk(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs, cond_limit,
               perm, grad, cond, flag, c0, c1):
    sweep_cells(x, vol, f, h, sid, qscale, norm, radius, start, shape, tabs, cond_limit, perm,
                grad, cond, flag, c0, c1, _sph_body, 0, 0, False)


@jit(parallel=True)
def sph_nd(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs, cond_limit,
           perm, grad, cond, flag):
    """grad = sum V_j f_j grad W_ij."""
    run_cells(_sph_chunk, x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs,
              cond_limit, perm, grad, cond, flag)


@jit(wrappers=False)
def _sph_diff_chunk(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs,
                    cond_limit, perm, grad, cond, flag, c0, c1):
    sweep_cells(x, vol, f, h, sid, qscale, norm, radius, start, shape, tabs, cond_limit, perm,
                grad, cond, flag, c0, c1, _sph_diff_body, 0, 0, False)


@jit(parallel=True)
def sph_diff_nd(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs, cond_limit,
                perm, grad, cond, flag):
    """grad = sum V_j (f_j - f_i) grad W_ij."""
    run_cells(_sph_diff_chunk, x, vol, f, h, sid, qscale, norm, radius, start, shape, order,
              tabs, cond_limit, perm, grad, cond, flag)


@jit(wrappers=False)
def _kgc_chunk(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs, cond_limit,
               perm, grad, cond, flag, c0, c1):
    d = len(shape)
    sweep_cells(x, vol, f, h, sid, qscale, norm, radius, start, shape, tabs, cond_limit, perm,
                grad, cond, flag, c0, c1, _kgc_body, d * d + f.shape[1] * d + d, 0, False)


@jit(parallel=True)
def kgc_nd(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs, cond_limit,
           perm, grad, cond, flag):
    """grad = M^-1 sum V_j (f_j - f_i) grad W_ij, M = sum V_j grad W_ij (x_j - x_i)^T."""
    run_cells(_kgc_chunk, x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs,
              cond_limit, perm, grad, cond, flag)


@jit(wrappers=False)
def _cgck_chunk(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs,
                cond_limit, perm, grad, cond, flag, c0, c1):
    d = len(shape)
    m = f.shape[1]
    sweep_cells(x, vol, f, h, sid, qscale, norm, radius, start, shape, tabs, cond_limit, perm,
                grad, cond, flag, c0, c1, _cgck_body, d * d + m * d + 3 * d + m, 0, True)


@jit(parallel=True)
def cgck_nd(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs, cond_limit,
            perm, grad, cond, flag):
    """The d x d correction of the Shepard kernel's gradient, summing f_j."""
    run_cells(_cgck_chunk, x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs,
              cond_limit, perm, grad, cond, flag)


@jit(wrappers=False)
def _ksum_chunk(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs, cond_limit,
                perm, grad, cond, flag, c0, c1):
    sweep_cells(x, vol, f, h, sid, qscale, norm, radius, start, shape, tabs, cond_limit, perm,
                grad, cond, flag, c0, c1, _ksum_body, 0, 0, True)


@jit(parallel=True)
def kernel_sum_nd(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs,
                  cond_limit, perm, grad, cond, flag):
    """``cond[i] = sum_j V_j W_ij`` (grad untouched): the Shepard sum, for volumes."""
    run_cells(_ksum_chunk, x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs,
              cond_limit, perm, grad, cond, flag)
