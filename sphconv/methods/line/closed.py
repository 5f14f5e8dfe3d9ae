"""rk1 and rk2 on the line engine: the paper's closed-form corrected kernels W1 and W2.

Each routine has the shared signature of ``sphconv.methods.registry``.  Notation of
``sphconv.methods.line.engine`` (``s = (x_i - x_j) / h``, ``a = V_j W_j``,
``b = h V_j dW_j/dx_i``) and the one-pass sums

    M_k = sum a s^k,   D_k = sum b s^k,   F_k = sum f_j a s^k,   G_k = sum f_j b s^k,

from which ``T_k = h dM_k/dx_i = k M_{k-1} + D_k``.  "Gradient of the corrected
kernel" is the field-point derivative ``d/dx W~_j(x)`` at ``x = x_i`` with the moments
depending on x, the full chain rule (docs/conventions.md).

* ``rk1``  eqs 13-15, ``W1 = alpha (1 + beta s) W``: degree 1, needs 2 neighbours;
           cond is the 1-norm condition number of ``[[M0, M1], [M1, M2]]``;
* ``rk2``  eqs 16-19 with the errata of docs/conventions.md (eq. 17c uses beta'),
           ``W2 = alpha' (1 + beta' s + gamma' s^2) W``: degree 2, needs 3
           neighbours; cond is that of the 3x3 Hankel matrix of M0..M4 (adjugate).

A matrix whose determinant is not positive is flagged singular (cond = inf).  The
general moment-system solver (``methods.line.rkp``, rk1_solve and rk2_solve) computes the same
gradients along another round-off path; tests/test_methods.py holds the two together.

Why the accumulators are unrolled, one line per sum: the products are formed as
written (``a s`` then ``(a s) s``), which a generic loop over powers (``methods.line.rkp``
forms ``a (s s)``) would round differently; the committed results depend on these
exact operations, so the two closed forms keep their own, alike-looking code.
"""
from __future__ import annotations

import numpy as np
from numba import uint64

from sphconv._jit import jit
from sphconv.statuses import FLAG_OK
from sphconv.methods.line.engine import _CHUNK, _R, _ROW, _accumulate, _few, first_flag, _run_chunks

__all__ = ["rk1_routine", "rk2_routine"]


@jit(inline=True)
def _acc_rk1(acc, p, s, a, b, fj, fi):
    as_ = a * s
    bs = b * s
    acc[p] += a
    acc[p + _R[1]] += as_
    acc[p + _R[2]] += as_ * s
    acc[p + _R[3]] += b
    acc[p + _R[4]] += bs
    acc[p + _R[5]] += bs * s
    acc[p + _R[6]] += fj * a
    acc[p + _R[7]] += fj * as_
    acc[p + _R[8]] += fj * b
    acc[p + _R[9]] += fj * bs


@jit(wrappers=False)
def _rk1_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
               c0, c1):
    acc = _accumulate(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, 10 * _ROW, _acc_rk1,
                      True)
    for q in range(uint64(c1 - c0)):
        i = uint64(c0) + q
        # this method's own accumulator rows, in the order its _acc_ function writes them
        m0 = acc[q]
        m1 = acc[q + _R[1]]
        m2 = acc[q + _R[2]]
        d0 = acc[q + _R[3]]
        d1 = acc[q + _R[4]]
        d2 = acc[q + _R[5]]
        f0 = acc[q + _R[6]]
        f1 = acc[q + _R[7]]
        g0 = acc[q + _R[8]]
        g1 = acc[q + _R[9]]
        det = m0 * m2 - m1 * m1
        nrm = max(abs(m0) + abs(m1), abs(m1) + abs(m2))
        ci = nrm * nrm / det if det > 0.0 else np.inf
        fl = first_flag(_few(lo, hi, i, 2), not det > 0.0, ci > cond_limit)
        # T_k = h dM_k/dx = k M_{k-1} + D_k
        t0 = d0
        t1 = m0 + d1
        t2 = 2.0 * m1 + d2
        beta = -m1 / m2                      # eq. 14a in s
        alpha = 1.0 / (m0 + beta * m1)       # eq. 14b
        dbeta = -(t1 + beta * t2) / m2
        dalpha = -alpha * alpha * (t0 + dbeta * m1 + beta * t1)
        hg = (alpha * (g0 + beta * g1) + dalpha * (f0 + beta * f1)
              + alpha * dbeta * f1 + alpha * beta * f0)
        cond[i] = ci
        flag[i] = fl
        grad[i] = hg / h if fl == FLAG_OK else np.nan


@jit(parallel=True)
def rk1_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eqs 13-15, W1 = alpha (1 + beta s) W, differentiated with the full chain rule."""
    _run_chunks(_rk1_chunk, _CHUNK, x, vol, f, h, kid, qscale, norm, lo, hi, order,
                cond_limit, grad, cond, flag)


@jit(inline=True)
def _cond1_sym3(m0, m1, m2, m3, m4):
    """1-norm condition number of the Hankel matrix [[m0,m1,m2],[m1,m2,m3],[m2,m3,m4]].

    Returns ``(cond, det)``, cond = inf unless det > 0 (computed branch-free).
    """
    c00 = m2 * m4 - m3 * m3
    c01 = -(m1 * m4 - m3 * m2)
    c02 = m1 * m3 - m2 * m2
    c11 = m0 * m4 - m2 * m2
    c12 = -(m0 * m3 - m1 * m2)
    c22 = m0 * m2 - m1 * m1
    det = m0 * c00 + m1 * c01 + m2 * c02
    n_m = max(abs(m0) + abs(m1) + abs(m2), abs(m1) + abs(m2) + abs(m3),
              abs(m2) + abs(m3) + abs(m4))
    n_inv = max(abs(c00) + abs(c01) + abs(c02), abs(c01) + abs(c11) + abs(c12),
                abs(c02) + abs(c12) + abs(c22)) / det
    return (n_m * n_inv if det > 0.0 else np.inf), det


@jit(inline=True)
def _acc_rk2(acc, p, s, a, b, fj, fi):
    s2 = s * s
    a1 = a * s
    a2 = a * s2
    b1 = b * s
    b2 = b * s2
    acc[p] += a
    acc[p + _R[1]] += a1
    acc[p + _R[2]] += a2
    acc[p + _R[3]] += a2 * s
    acc[p + _R[4]] += a2 * s2
    acc[p + _R[5]] += b
    acc[p + _R[6]] += b1
    acc[p + _R[7]] += b2
    acc[p + _R[8]] += b2 * s
    acc[p + _R[9]] += b2 * s2
    acc[p + _R[10]] += fj * a
    acc[p + _R[11]] += fj * a1
    acc[p + _R[12]] += fj * a2
    acc[p + _R[13]] += fj * b
    acc[p + _R[14]] += fj * b1
    acc[p + _R[15]] += fj * b2


@jit(wrappers=False)
def _rk2_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
               c0, c1):
    acc = _accumulate(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, 16 * _ROW, _acc_rk2,
                      True)
    for q in range(uint64(c1 - c0)):
        i = uint64(c0) + q
        # this method's own accumulator rows, in the order its _acc_ function writes them
        m0 = acc[q]
        m1 = acc[q + _R[1]]
        m2 = acc[q + _R[2]]
        m3 = acc[q + _R[3]]
        m4 = acc[q + _R[4]]
        d0 = acc[q + _R[5]]
        d1 = acc[q + _R[6]]
        d2 = acc[q + _R[7]]
        d3 = acc[q + _R[8]]
        d4 = acc[q + _R[9]]
        f0 = acc[q + _R[10]]
        f1 = acc[q + _R[11]]
        f2 = acc[q + _R[12]]
        g0 = acc[q + _R[13]]
        g1 = acc[q + _R[14]]
        g2 = acc[q + _R[15]]
        ci, det = _cond1_sym3(m0, m1, m2, m3, m4)
        fl = first_flag(_few(lo, hi, i, 3), not det > 0.0, ci > cond_limit)
        t0 = d0
        t1 = m0 + d1
        t2 = 2.0 * m1 + d2
        t3 = 3.0 * m2 + d3
        t4 = 4.0 * m3 + d4
        # eq. 17a multiplied through by M2/M2: gamma' = (M2^2 - M1 M3) / (M3^2 - M2 M4)
        num = m2 * m2 - m1 * m3
        den = m3 * m3 - m2 * m4
        gam = num / den
        dnum = 2.0 * m2 * t2 - t1 * m3 - m1 * t3
        dden = 2.0 * m3 * t3 - t2 * m4 - m2 * t4
        dgam = (dnum * den - num * dden) / (den * den)
        beta = -(m1 + gam * m3) / m2                        # eq. 17b
        dbeta = -(t1 + dgam * m3 + gam * t3 + beta * t2) / m2
        alpha = 1.0 / (m0 + beta * m1 + gam * m2)           # eq. 17c with beta'
        dalpha = -alpha * alpha * (t0 + dbeta * m1 + beta * t1 + dgam * m2 + gam * t2)
        hg = (alpha * (g0 + beta * g1 + gam * g2)
              + dalpha * (f0 + beta * f1 + gam * f2)
              + alpha * (dbeta * f1 + dgam * f2)
              + alpha * (beta * f0 + 2.0 * gam * f1))
        cond[i] = ci
        flag[i] = fl
        grad[i] = hg / h if fl == FLAG_OK else np.nan


@jit(parallel=True)
def rk2_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eqs 16-19 with the errata (docs/conventions.md): W2 = alpha' (1 + beta' s + gamma' s^2) W."""
    _run_chunks(_rk2_chunk, _CHUNK, x, vol, f, h, kid, qscale, norm, lo, hi, order,
                cond_limit, grad, cond, flag)
