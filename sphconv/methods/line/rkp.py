"""The reproducing kernels of any order p on the line engine (rk0, rk1_solve, ... rk6).

The routine has the shared signature of ``sphconv.methods.registry``; ``order`` is p.
Notation of ``sphconv.methods.line.engine`` and ``sphconv.methods.line.closed``: ``s = (x_i - x_j) / h``,
``a = V_j W_j``, ``b = h V_j dW_j/dx_i`` and the one-pass sums ``M_k = sum a s^k``,
``D_k = sum b s^k`` (k <= 2p), ``F_k = sum f_j a s^k``, ``G_k = sum f_j b s^k``
(k <= p).

The corrected kernel is ``W~_j = W_j sum_k c_k s^k`` with the moment conditions
``sum_j V_j s^m W~_j = delta_m0`` for m <= p (docs/conventions.md), i.e.
``M c = e0`` with the (p+1) x (p+1) Hankel matrix ``M_mk = M_{m+k}`` (term k of the
basis is s^k: the 1D table of ``sphconv.methods.basis``).  Differentiating at the
field point, ``h dc/dx = -M^-1 T c`` with ``T_mk = (m+k) M_{m+k-1} + D_{m+k}``, and

    h grad = sum_k c_k (G_k + k F_{k-1}) + (h dc_k) F_k
           = c.(G + k F_{k-1}) - c.(T M^-1 F)         (T and M symmetric).

Everything uses one Cholesky factorisation of M (``sphconv.methods.linalg``), run for
a whole chunk at once: the inverse (for ``cond``, the 1-norm condition number of M),
whose column 0 is c (the same operations as a solve with e0), and one more solve for
``M^-1 F``.  A non-positive pivot is flagged singular (cond = inf).  Order p
reproduces degree p and needs p + 1 neighbours.

Accumulator rows of a chunk (stride ``_ROW``): M_k at k, D_k at nm + k, F_k at
2 nm + k, G_k at 2 nm + nb + k, with nm = 2p + 1 and nb = p + 1.
"""
from __future__ import annotations

import numpy as np
from numba import int64, prange, uint64

from sphconv._jit import address_of, call_native, jit
from sphconv.statuses import FLAG_OK
from sphconv.methods.line.engine import _CHUNK, _R, _ROW, _ROWU, _chunk, _few, first_flag, _sweep_chunk
from sphconv.methods.linalg import cholesky, dense_index, inverse, norm1, solve

__all__ = ["rkp_routine"]


@jit(inline=True)
def _acc_stage(acc, p, s, a, b, fj, fi):
    """Stage the slot values in ``acc[1]`` (rows s, a, b, f a, f b, s^0); ``_flush``
    adds their powers into the moment rows ``acc[0]``."""
    tmp = acc[1]
    tmp[p] = s
    tmp[p + _R[1]] = a
    tmp[p + _R[2]] = b
    tmp[p + _R[3]] = fj * a
    tmp[p + _R[4]] = fj * b
    tmp[p + _R[5]] = 1.0


@jit(inline=True)
def _flush(acc, poff, cnt, order):
    """Add the staged slots [poff, poff + cnt) times s^k to M_k, D_k (k <= 2p) and to
    F_k, G_k (k <= p): one vectorised loop per power."""
    mom, tmp = acc
    nm = 2 * order + 1
    nb = order + 1
    ts = tmp[poff:]
    ta = tmp[_R[1] + poff:]
    tb = tmp[_R[2] + poff:]
    tfa = tmp[_R[3] + poff:]
    tfb = tmp[_R[4] + poff:]
    pw = tmp[_R[5] + poff:]
    for k in range(nm):
        rm = uint64(k) * _ROWU + poff
        rd = uint64(nm + k) * _ROWU + poff
        for t in range(cnt):
            mom[rm + t] += ta[t] * pw[t]
            mom[rd + t] += tb[t] * pw[t]
        if k < nb:
            rf = uint64(2 * nm + k) * _ROWU + poff
            rg = uint64(2 * nm + nb + k) * _ROWU + poff
            for t in range(cnt):
                mom[rf + t] += tfa[t] * pw[t]
                mom[rg + t] += tfb[t] * pw[t]
        for t in range(cnt):
            pw[t] *= ts[t]


@jit(inline=True)
def _hankel_index(nb, base):
    """``index`` (linalg) of the Hankel matrix ``M_rc = M_{r+c}``, M_k in row base + k."""
    idx = np.empty(nb * nb, dtype=np.uint64)
    for r in range(nb):
        for c in range(nb):
            idx[r * nb + c] = base + r + c
    return idx


@jit(inline=True)
def _hgrad(acc, nm, nb, cnt, V, dv, hg, t1):
    """``hg = c.(G + k F_{k-1}) - c.(T d)``, ``T_rc = (r+c) M_{r+c-1} + D_{r+c}``, for
    c = M^-1 e0, column 0 of the inverse ``V`` (entry r in row r nb), and d = M^-1 F in
    ``dv`` (rows r)."""
    unb = uint64(nb)
    rm = uint64(0)
    rd = uint64(nm)
    rf = uint64(2 * nm)
    rg = uint64(2 * nm + nb)
    for q in range(cnt):
        hg[q] = 0.0
    for r in range(unb):
        for q in range(cnt):
            t1[q] = 0.0
        for c in range(unb):
            k = r + c
            rk = (rd + k) * _ROWU
            dc = c * _ROWU
            if k > 0:
                fk = float(k)
                rk1 = (rm + k - uint64(1)) * _ROWU
                for q in range(cnt):
                    t = acc[rk + q] + fk * acc[rk1 + q]
                    t1[q] += t * dv[dc + q]
            else:
                for q in range(cnt):
                    t = acc[rk + q] + 0.0
                    t1[q] += t * dv[dc + q]
        cr = r * unb * _ROWU
        gr = (rg + r) * _ROWU
        for q in range(cnt):
            hg[q] += V[cr + q] * (acc[gr + q] - t1[q])
        if r > 0:
            fr = float(r)
            f1 = (rf + r - uint64(1)) * _ROWU
            for q in range(cnt):
                hg[q] += V[cr + q] * fr * acc[f1 + q]


@jit(wrappers=False)
def _rkp_finish(acc, nm, nb, c0, c1, lo, hi, h, cond_limit, grad, cond, flag):
    """Solve the moment systems of the chunk [c0, c1) from its accumulator rows and
    write grad, cond and flag (a particle with a non-positive pivot is carried along
    with NaNs and flagged singular)."""
    cnt = uint64(c1 - c0)
    L = np.zeros(nb * nb * _ROW)  # Cholesky factor, entry (r, c) in row r nb + c
    V = np.empty(nb * nb * _ROW)  # inverse: the condition number, and c = M^-1 e0
    dv = np.empty(nb * _ROW)      # d = M^-1 F
    w = np.empty(5 * _ROW)
    t1 = w[:_ROW]
    t2 = w[_ROW:2 * _ROW]
    nrm = w[2 * _ROW:3 * _ROW]
    ninv = w[3 * _ROW:4 * _ROW]
    hg = w[4 * _ROW:5 * _ROW]
    ok = np.ones(_ROW, dtype=np.bool_)
    mindex = _hankel_index(nb, 0)
    norm1(acc, mindex, nb, cnt, _ROW, nrm, t1)
    cholesky(acc, mindex, nb, cnt, _ROW, L, ok, t1, t2)
    inverse(L, nb, cnt, _ROW, V, t1)
    norm1(V, dense_index(nb), nb, cnt, _ROW, ninv, t1)
    zero, one = int64(0), int64(1)  # not literals: one compiled solve for every call
    solve(L, nb, cnt, _ROW, acc, int64(2 * nm), -one, dv, zero, one, t1)  # d = M^-1 F
    _hgrad(acc, nm, nb, cnt, V, dv, hg, t1)
    for q in range(cnt):
        i = uint64(c0) + q
        ci = nrm[q] * ninv[q] if ok[q] else np.inf
        fl = first_flag(_few(lo, hi, i, nb), not ok[q], ci > cond_limit)
        cond[i] = ci
        flag[i] = fl
        grad[i] = hg[q] / h if fl == FLAG_OK else np.nan


@jit(wrappers=False)
def _rkp_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
               c0, c1, finish):
    nb = order + 1
    nm = 2 * order + 1
    acc = np.zeros((2 * nm + 2 * nb) * _ROW)
    tmp = np.empty(6 * _ROW)  # the staged slot values, one row each
    _sweep_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, (acc, tmp), _acc_stage,
                 _flush, order, True)
    call_native(finish, acc, nm, nb, c0, c1, lo, hi, h, cond_limit, grad, cond, flag)


@jit(parallel=True)
def rkp_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Reproducing kernel of order p = ``order`` from the (p+1)x(p+1) moment system.

    Why not ``line._run_chunks``: the chunk calls its finish (the solver) through an
    address taken here, so the solver is compiled in two places instead of three (about
    0.5 s of a cold compile); otherwise the same loop.
    """
    n = x.size
    # x stands for the accumulator array: address_of reads only the argument types
    finish = address_of(_rkp_finish, x, order, order, int64(0), int64(0), lo, hi, h,
                        cond_limit, grad, cond, flag)
    chunk = address_of(_rkp_chunk, x, vol, f, h, kid, qscale, norm, lo, hi, order,
                       cond_limit, grad, cond, flag, int64(0), int64(0), finish)
    for c in prange((n + _CHUNK - 1) // _CHUNK):
        c0, c1 = _chunk(n, c, _CHUNK)
        call_native(chunk, x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad,
                    cond, flag, c0, c1, finish)
