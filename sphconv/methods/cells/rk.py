"""The reproducing kernels rk_p and the implicit-gradient rk_p_ig on the cells engine.

Notation of ``sphconv.methods.cells.engine`` (``s = (x_i - x_j) / h``, ``a = V_j W_ij``,
``b_k = h V_j dW_ij/dx_i[k]``) and of ``sphconv.methods.basis``: the basis ``P(s)``
holds the monomials ``s^e`` of total degree <= p, graded then lexicographic (nb =
C(p + d, d) terms, term 0 the constant, term 1 + k the monomial ``s_k``).  One pass
over the neighbours accumulates the moments, for every exponent ``al`` of degree <= 2p:

    Mom[al] = sum a s^al,   Dm_k[al] = sum b_k s^al        (rk_p only)

and for every component c of f and every term e of the basis:

    F_c[e] = sum f_j a s^e,  G_ck[e] = sum f_j b_k s^e      (G: rk_p only)

``s^al`` is built per pair as ``pw[al] = pw[par[al]] * s[ax[al]]`` (the tables).

* ``rk_p`` (docs/conventions.md, 11.6): ``M_ab = Mom[e_a + e_b]``, ``c = M^-1 e_0``; differentiating
  ``W~_j(x) = c(x)^T P(s_j) W_j`` at the field point, with ``h dM_k = T_k``,
  ``(T_k)_ab = (e_a + e_b)_k Mom[e_a + e_b - u_k] + Dm_k[e_a + e_b]`` and ``y_c =
  M^-1 F_c``:

      h grad_k f_c = c . (Fk_c + G_ck) - c^T T_k y_c,   (Fk_c)_e = e_k F_c[e - u_k]

  the d-dimensional form of ``methods.line.rkp``'s formula (T symmetric); degree p, nb
  neighbours.
* ``rk_p_ig``: the weighted least-squares fit ``f_j ~ alpha^T P(t_j)``, ``t = -s``:
  ``M alpha = sum a P(t) f_j``; since ``P(-s) = D P(s)`` with ``D = diag((-1)^|e|)``,
  ``alpha = D M^-1 F_c`` and ``grad_k f_c = alpha[1 + k] / h = -(M^-1 F_c)[1 + k] / h``.
  Degree p, nb neighbours, no derivative of M.

One Cholesky factorisation of M per particle serves every component (and ``cond``,
the 1-norm condition number of M, from its inverse's columns).  A non-positive pivot
is singular (cond = inf).

Tables (``rk_tables(d, p)``, from ``sphconv.methods.basis``), a tuple of int64 arrays:
``par, ax`` (nm), ``pidx`` (nb nb: where M_ab is among the moments), ``tidx, tcoef``
(d nb nb: the first term of T_k), ``didx, dcoef`` (d nb: the derivative of term e).
"""
from __future__ import annotations

from functools import cache

import numpy as np
from numba import uint64

from sphconv._jit import jit
from sphconv.statuses import FLAG_OK
from sphconv.methods.basis import derivative_index, exponents, n_terms, pair_index, term_index
from sphconv.methods.cells.engine import run_cells, sweep_cells
from sphconv.methods.line.engine import first_flag
from sphconv.methods.small import chol_solve, cholesky, inverse_norm1_chol, norm1

__all__ = ["rk_nd", "rk_ig_nd", "rk_tables"]


@cache
def rk_tables(d: int, p: int) -> tuple:
    """The int64 tables of the module docstring for dimension d and order p."""
    exps = exponents(d, 2 * p)
    where = term_index(d, 2 * p)
    nm = exps.shape[0]
    nb = n_terms(d, p)
    par = np.zeros(nm, dtype=np.int64)
    ax = np.zeros(nm, dtype=np.int64)
    for al in range(1, nm):
        e = exps[al].copy()
        k = int(np.nonzero(e)[0][-1])  # the last axis with a power: s^al = s^(al-u_k) s_k
        e[k] -= 1
        par[al] = where[tuple(int(v) for v in e)]
        ax[al] = k
    pidx = pair_index(d, p).reshape(-1).astype(np.int64)
    tidx = np.zeros(d * nb * nb, dtype=np.int64)
    tcoef = np.zeros(d * nb * nb, dtype=np.int64)
    didx = np.zeros(d * nb, dtype=np.int64)
    dcoef = np.zeros(d * nb, dtype=np.int64)
    for k in range(d):
        coef, index = derivative_index(d, p, k)
        for a in range(nb):
            if coef[a]:
                didx[k * nb + a] = index[a]
                dcoef[k * nb + a] = coef[a]
            for b in range(nb):
                e = exps[a] + exps[b]
                if e[k] > 0:
                    low = e.copy()
                    low[k] -= 1
                    tidx[(k * nb + a) * nb + b] = where[tuple(int(v) for v in low)]
                    tcoef[(k * nb + a) * nb + b] = e[k]
    return tuple(np.ascontiguousarray(t) for t in (par, ax, pidx, tidx, tcoef, didx, dcoef))


@jit
def _dot4(u, uo, v, vo, n4):
    """``sum_t u[uo + t] v[vo + t]`` for t < n4 (a multiple of 4) in four interleaved
    partial sums, lane l over t = l mod 4, then ``(s0 + s1) + (s2 + s3)``: a fixed order
    (so results do not depend on threads or chunks) that the compiler can vectorise."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    a = uint64(uo)
    b = uint64(vo)
    # unsigned indices: no negative-index wraparound code, which stops vectorisation
    for t in range(uint64(0), uint64(n4), uint64(4)):
        s0 += u[a + t] * v[b + t]
        s1 += u[a + t + uint64(1)] * v[b + t + uint64(1)]
        s2 += u[a + t + uint64(2)] * v[b + t + uint64(2)]
        s3 += u[a + t + uint64(3)] * v[b + t + uint64(3)]
    return (s0 + s1) + (s2 + s3)


@jit(inline=True)
def _moments(cnt, cap, J, S, A, B, f, tabs, work, d, nm, nb, m, with_b):
    """Accumulate Mom, Dm, F, G (module docstring) into ``work``; return the offsets
    ``(MOM, DM, F, G, REST)`` of its parts.

    The slots are padded with zero weights to a multiple of 4 (``cap`` is one).  The
    powers ``s^al`` of every slot are built first, one exponent at a time over all slots
    (``P[al cap + t]``, in the slot area at the end of ``work``), and the products
    ``f_j a``, ``f_j b_k`` likewise (``Z``); every sum is then a dot product over the
    slots (``_dot4``)."""
    par = tabs[0]
    ax = tabs[1]
    MOM = 0
    DM = nm
    F = DM + (d * nm if with_b else 0)
    G = F + m * nb
    REST = G + (m * d * nb if with_b else 0)
    P = work.size - (nm + (1 + d) * m) * cap
    Z = P + nm * cap
    n4 = (cnt + 3) // 4 * 4
    for t in range(cnt, n4):
        A[t] = 0.0
        for k in range(d):
            S[k * cap + t] = 0.0
            B[k * cap + t] = 0.0
    for t in range(n4):
        work[P + t] = 1.0
    for al in range(1, nm):
        src = uint64(P + par[al] * cap)
        row = uint64(ax[al] * cap)
        dst = uint64(P + al * cap)
        for t in range(uint64(n4)):
            work[dst + t] = work[src + t] * S[row + t]
    for c in range(m):
        za = uint64(Z + c * (1 + d) * cap)
        for t in range(uint64(cnt)):
            work[za + t] = f[uint64(J[t]), c] * A[t]
        for t in range(uint64(cnt), uint64(n4)):
            work[za + t] = 0.0
        if with_b:
            for k in range(d):
                zb = za + uint64((1 + k) * cap)
                bk = uint64(k * cap)
                for t in range(uint64(cnt)):
                    work[zb + t] = f[uint64(J[t]), c] * B[bk + t]
                for t in range(uint64(cnt), uint64(n4)):
                    work[zb + t] = 0.0
    for al in range(nm):
        work[MOM + al] = _dot4(work, P + al * cap, A, 0, n4)
        if with_b:
            for k in range(d):
                work[DM + k * nm + al] = _dot4(work, P + al * cap, B, k * cap, n4)
    for c in range(m):
        za = Z + c * (1 + d) * cap
        for e in range(nb):
            work[F + c * nb + e] = _dot4(work, P + e * cap, work, za, n4)
            if with_b:
                for k in range(d):
                    work[G + (c * d + k) * nb + e] = _dot4(work, P + e * cap, work,
                                                           za + (1 + k) * cap, n4)
    return MOM, DM, F, G, REST


@jit(inline=True)
def _factor(i, n_in, work, tabs, MOM, MAT, COL, nb, cond_limit):
    """Factor M (into work[MAT:]); return ``(flag, cond)`` of particle i."""
    pidx = tabs[2]
    for e in range(nb * nb):
        work[MAT + e] = work[MOM + pidx[e]]
    mn = norm1(work[MAT:MAT + nb * nb], nb)
    ok = cholesky(work[MAT:MAT + nb * nb], nb)
    inv = inverse_norm1_chol(work[MAT:MAT + nb * nb], nb, work[COL:COL + nb])
    ci = mn * inv if ok else np.inf
    return first_flag(n_in < nb, not ok, ci > cond_limit), ci


@jit(inline=True)
def _rk_body(d, i, cnt, n_in, cap, J, S, A, B, f, tabs, cond_limit, h, perm, grad, cond, flag, work,
             iwork):
    m = f.shape[1]
    nm = tabs[0].size
    nb = tabs[5].size // d
    MOM, DM, F, G, REST = _moments(cnt, cap, J, S, A, B, f, tabs, work, d, nm, nb, m, True)
    MAT = REST
    CV = MAT + nb * nb
    Y = CV + nb
    COL = Y + nb
    fl, ci = _factor(i, n_in, work, tabs, MOM, MAT, COL, nb, cond_limit)
    o = perm[i]
    cond[o] = ci
    flag[o] = fl
    if fl != FLAG_OK:
        for c in range(m):
            for k in range(d):
                grad[o, c, k] = np.nan
        return
    for e in range(nb):
        work[CV + e] = 1.0 if e == 0 else 0.0
    chol_solve(work[MAT:MAT + nb * nb], nb, work, CV)
    pidx, tidx, tcoef, didx, dcoef = tabs[2], tabs[3], tabs[4], tabs[5], tabs[6]
    for c in range(m):
        for e in range(nb):
            work[Y + e] = work[F + c * nb + e]
        chol_solve(work[MAT:MAT + nb * nb], nb, work, Y)
        for k in range(d):
            g = 0.0
            for a in range(nb):
                q = k * nb + a
                g += work[CV + a] * (dcoef[q] * work[F + c * nb + didx[q]]
                                     + work[G + (c * d + k) * nb + a])
            for a in range(nb):
                ca = work[CV + a]
                for b in range(nb):
                    q = (k * nb + a) * nb + b
                    tk = tcoef[q] * work[MOM + tidx[q]] + work[DM + k * nm + pidx[a * nb + b]]
                    g -= ca * tk * work[Y + b]
            grad[o, c, k] = g / h


@jit(inline=True)
def _ig_body(d, i, cnt, n_in, cap, J, S, A, B, f, tabs, cond_limit, h, perm, grad, cond, flag, work,
             iwork):
    m = f.shape[1]
    nm = tabs[0].size
    nb = tabs[5].size // d
    MOM, DM, F, G, REST = _moments(cnt, cap, J, S, A, B, f, tabs, work, d, nm, nb, m, False)
    MAT = REST
    Y = MAT + nb * nb
    COL = Y + nb
    fl, ci = _factor(i, n_in, work, tabs, MOM, MAT, COL, nb, cond_limit)
    o = perm[i]
    cond[o] = ci
    flag[o] = fl
    for c in range(m):
        if fl == FLAG_OK:
            for e in range(nb):
                work[Y + e] = work[F + c * nb + e]
            chol_solve(work[MAT:MAT + nb * nb], nb, work, Y)
        for k in range(d):
            grad[o, c, k] = -work[Y + 1 + k] / h if fl == FLAG_OK else np.nan


@jit(inline=True)
def _sweep_moments(x, vol, f, h, sid, qscale, norm, radius, start, shape, tabs, cond_limit,
                   perm, grad, cond, flag, c0, c1, body):
    """``sweep_cells`` with the scratch of the moment methods: per particle the sums
    (Mom, Dm, F, G), the matrix and three vectors of nb, then per slot its nm powers and
    (1 + d) m products (the layout ``_moments`` and the bodies index)."""
    d = len(shape)
    nm = tabs[0].size
    nb = tabs[5].size // d
    need = nm * (2 + d) + f.shape[1] * nb * (1 + d) + nb * nb + 3 * nb
    sweep_cells(x, vol, f, h, sid, qscale, norm, radius, start, shape, tabs,
                cond_limit, perm, grad, cond, flag, c0, c1, body, need,
                nm + (1 + d) * f.shape[1], True)


@jit(wrappers=False)
def _rk_chunk(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs, cond_limit,
              perm, grad, cond, flag, c0, c1):
    _sweep_moments(x, vol, f, h, sid, qscale, norm, radius, start, shape, tabs, cond_limit,
                   perm, grad, cond, flag, c0, c1, _rk_body)


@jit(parallel=True)
def rk_nd(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs, cond_limit,
          perm, grad, cond, flag):
    """The reproducing kernel of order p (``order``, with ``tabs = rk_tables(d, p)``), its
    full field-point derivative."""
    run_cells(_rk_chunk, x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs,
              cond_limit, perm, grad, cond, flag)


@jit(wrappers=False)
def _ig_chunk(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs, cond_limit,
              perm, grad, cond, flag, c0, c1):
    _sweep_moments(x, vol, f, h, sid, qscale, norm, radius, start, shape, tabs, cond_limit,
                   perm, grad, cond, flag, c0, c1, _ig_body)


@jit(parallel=True)
def rk_ig_nd(x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs, cond_limit,
             perm, grad, cond, flag):
    """The implicit gradient of order p (moving least squares, ``tabs = rk_tables(d, p)``)."""
    run_cells(_ig_chunk, x, vol, f, h, sid, qscale, norm, radius, start, shape, order, tabs,
              cond_limit, perm, grad, cond, flag)
