"""A vectorised NumPy implementation of rk2 (paper eqs 16-19), the speed reference.

It is written the way one would write the method in NumPy without Numba: no Python
loop over particles, one loop over the window offset k (``j = lo + k``), every step
a whole-array operation over all particles.  It performs the same floating-point
operations in the same order as ``sphconv.methods.line.closed.rk2_routine`` (per pair s, w and dw
as the routine computes them, terms summed in ascending j, masked slots adding an exact
zero), so its results are bit-identical to sphconv's, which is what
``tests/test_bench_smoke.py`` checks.  Only the cubic spline is implemented (the
paper's kernel).

It repeats the rk2 formulas on purpose, sharing no code with sphconv's: a reference
that imported sphconv's finish could not catch a mistake in it.

Memory: a few arrays of N floats per live temporary (no N x window matrix).
"""
from __future__ import annotations

import numpy as np

__all__ = ["rk2_numpy", "cubic_w", "cubic_dw"]


def cubic_w(q: np.ndarray) -> np.ndarray:
    """M4 cubic B-spline shape, the same expressions as sphconv.kernels.shapes._cubic_w."""
    t = 2.0 - q
    inner = 1.0 - 1.5 * q * q + 0.75 * q * q * q
    outer = 0.25 * t * t * t
    return np.where(q < 1.0, inner, np.where(q < 2.0, outer, 0.0))


def cubic_dw(q: np.ndarray) -> np.ndarray:
    """dw/dq of the cubic spline, as sphconv.kernels.shapes._cubic_dw."""
    t = 2.0 - q
    inner = -3.0 * q + 2.25 * q * q
    outer = -0.75 * t * t
    return np.where(q < 1.0, inner, np.where(q < 2.0, outer, 0.0))


def rk2_numpy(x, vol, f, h, lo, hi, qscale=1.0, norm=2.0 / 3.0, cond_limit=1e12):
    """Gradient of f by rk2 with the cubic spline; returns ``(grad, cond, flag)``.

    Arguments as in the shared kernel signature of ``sphconv.methods`` (``qscale`` and
    ``norm`` from ``Kernel.scaled``; the defaults are the cubic spline's natural ones).
    """
    x = np.asarray(x, dtype=np.float64)
    vol = np.asarray(vol, dtype=np.float64)
    f = np.asarray(f, dtype=np.float64)
    acc = _sums(x, vol, f, h, lo, hi, qscale, norm)
    return _finish(acc, lo, hi, h, cond_limit)


def _sums(x, vol, f, h, lo, hi, qscale, norm):
    """The 16 running sums (moments M, D and field sums F, G) of every particle, shape (16, n)."""
    n = x.size
    width = int((hi - lo).max()) if n else 0
    acc = np.zeros((16, n))
    m0, m1, m2, m3, m4, d0, d1, d2, d3, d4, f0, f1, f2, g0, g1, g2 = acc
    for k in range(width):
        j = lo + k
        inside = j < hi
        jc = np.minimum(j, n - 1)
        s = (x - x[jc]) / h
        q = np.abs(s) * qscale
        vh = vol[jc] / h * norm
        a = np.where(inside, vh * cubic_w(q), 0.0)
        d = vh * qscale * cubic_dw(q)
        b = np.where(inside, np.where(s > 0.0, d, -d), 0.0)
        fj = np.where(inside, f[jc], 0.0)
        s2 = s * s
        a1 = a * s
        a2 = a * s2
        b1 = b * s
        b2 = b * s2
        m0 += a
        m1 += a1
        m2 += a2
        m3 += a2 * s
        m4 += a2 * s2
        d0 += b
        d1 += b1
        d2 += b2
        d3 += b2 * s
        d4 += b2 * s2
        f0 += fj * a
        f1 += fj * a1
        f2 += fj * a2
        g0 += fj * b
        g1 += fj * b1
        g2 += fj * b2
    return acc


def _finish(acc, lo, hi, h, cond_limit):
    """Condition number, flag and gradient of every particle from its sums.

    A deliberate twin of the finish of ``sphconv.methods.line.closed.rk2_routine``: the
    same formulas, written again as whole-array NumPy so that this
    module stays an independent reference that shares no code with what it checks.
    """
    m0, m1, m2, m3, m4, d0, d1, d2, d3, d4, f0, f1, f2, g0, g1, g2 = acc
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # 1-norm condition number of the 3x3 Hankel moment matrix (methods.line.closed._cond1_sym3)
        c00 = m2 * m4 - m3 * m3
        c01 = -(m1 * m4 - m3 * m2)
        c02 = m1 * m3 - m2 * m2
        c11 = m0 * m4 - m2 * m2
        c12 = -(m0 * m3 - m1 * m2)
        c22 = m0 * m2 - m1 * m1
        det = m0 * c00 + m1 * c01 + m2 * c02
        n_m = np.maximum(np.maximum(np.abs(m0) + np.abs(m1) + np.abs(m2),
                                    np.abs(m1) + np.abs(m2) + np.abs(m3)),
                         np.abs(m2) + np.abs(m3) + np.abs(m4))
        n_inv = np.maximum(np.maximum(np.abs(c00) + np.abs(c01) + np.abs(c02),
                                      np.abs(c01) + np.abs(c11) + np.abs(c12)),
                           np.abs(c02) + np.abs(c12) + np.abs(c22)) / det
        cond = np.where(det > 0.0, n_m * n_inv, np.inf)
        flag = np.where(hi - lo < 3, 1, np.where(~(det > 0.0), 2,
                                                 np.where(cond > cond_limit, 3, 0)))
        t0 = d0
        t1 = m0 + d1
        t2 = 2.0 * m1 + d2
        t3 = 3.0 * m2 + d3
        t4 = 4.0 * m3 + d4
        num = m2 * m2 - m1 * m3
        den = m3 * m3 - m2 * m4
        gam = num / den
        dnum = 2.0 * m2 * t2 - t1 * m3 - m1 * t3
        dden = 2.0 * m3 * t3 - t2 * m4 - m2 * t4
        dgam = (dnum * den - num * dden) / (den * den)
        beta = -(m1 + gam * m3) / m2
        dbeta = -(t1 + dgam * m3 + gam * t3 + beta * t2) / m2
        alpha = 1.0 / (m0 + beta * m1 + gam * m2)
        dalpha = -alpha * alpha * (t0 + dbeta * m1 + beta * t1 + dgam * m2 + gam * t2)
        hg = (alpha * (g0 + beta * g1 + gam * g2)
              + dalpha * (f0 + beta * f1 + gam * f2)
              + alpha * (dbeta * f1 + dgam * f2)
              + alpha * (beta * f0 + 2.0 * gam * f1))
        grad = np.where(flag == 0, hg / h, np.nan)
    return grad, cond, flag.astype(np.int8)
