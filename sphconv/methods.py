"""Gradient methods: one jitted kernel each behind one shared signature, and a registry.

Shared signature (all arguments plain arrays, numbers or jitted functions)::

    kernel(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit,
           grad, cond, flag)

* ``x, vol, f``   float64 positions (sorted), volumes and field values;
* ``h``           smoothing length; ``kid, qscale, norm`` the kernel's registry index
                  and the two numbers of ``Kernel.scaled`` (kernels.py);
* ``lo, hi``      the neighbour window of each particle (neighbours.py);
* ``order``       the polynomial order p of the reproducing-kernel family (others ignore it);
* ``cond_limit``  a particle whose scaled condition number exceeds it is flagged;
* outputs ``grad`` (float64), ``cond`` (float64) and ``flag`` (int8), one per particle.

Notation: for neighbour j of particle i, ``s = (x_i - x_j) / h`` (the scaled offset),
``a_j = V_j W_j`` and ``b_j = h V_j dW_j/dx_i``.  Every method accumulates, in one
pass over the window, the moments ``M_k = sum a s^k``, ``D_k = sum b s^k`` and the
field sums ``F_k = sum f a s^k``, ``G_k = sum f b s^k`` it needs, then assembles
the gradient from them.  All moment matrices are built in s, so they are O(1)
whatever dx and eta are.

Flags: 0 ok, 1 fewer neighbours than the method needs, 2 singular (zero or
non-positive pivot), 3 ill-conditioned (``cond > cond_limit``).  A flagged
particle's gradient is NaN, never a silent finite value.

``cond`` is the 1-norm condition number of the moment matrix in s for the
reproducing kernels; for kgc and cgck, whose "matrix" is the 1x1 normalisation
A_i (continuum value 1 inside, 1/2 at an end), it is ``1 / |A_i|``, the
amplification the correction applies.  Methods that invert nothing report NaN.

To add a method: write its jitted kernel with the shared signature and add one
``Method`` entry to ``METHODS``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .kernels import shape_dw, shape_w

__all__ = ["Method", "METHODS", "get_method", "FLAG_NAMES", "MAX_ORDER"]

FLAG_OK, FLAG_FEW, FLAG_SINGULAR, FLAG_ILLCOND = 0, 1, 2, 3
FLAG_NAMES = {0: "ok", 1: "too_few_neighbours", 2: "singular", 3: "ill_conditioned"}
MAX_ORDER = 6
_CHUNK = 256


@njit
def _pair(x, vol, h, kid, qscale, norm, i, j):
    """Scaled offset s and the weights a = V W, b = h V dW/dx_i of the pair (i, j)."""
    s = (x[i] - x[j]) / h
    q = abs(s) * qscale
    vh = vol[j] / h * norm
    a = vh * shape_w(kid, q)
    d = vh * qscale * shape_dw(kid, q)
    b = d if s > 0.0 else -d
    return s, a, b


@njit
def _few(lo, hi, i, need):
    return hi[i] - lo[i] < need


# ---------------------------------------------------------------- baselines


@njit(parallel=True, cache=True)
def sph_kernel(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    for i in prange(x.size):
        g0 = 0.0
        for j in range(lo[i], hi[i]):
            s, a, b = _pair(x, vol, h, kid, qscale, norm, i, j)
            g0 += f[j] * b
        grad[i] = g0 / h
        cond[i] = np.nan
        flag[i] = FLAG_OK


@njit(parallel=True, cache=True)
def sph_diff_kernel(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    for i in prange(x.size):
        g0 = 0.0
        fi = f[i]
        for j in range(lo[i], hi[i]):
            s, a, b = _pair(x, vol, h, kid, qscale, norm, i, j)
            g0 += (f[j] - fi) * b
        grad[i] = g0 / h
        cond[i] = np.nan
        flag[i] = FLAG_OK


# ---------------------------------------------------- scalar first-order fixes


@njit(parallel=True, cache=True)
def kgc_kernel(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eqs 4-6: L_i = (sum V (x_j - x_i) dW)^-1, grad = L sum V (f_j - f_i) dW."""
    for i in prange(x.size):
        d1 = 0.0
        g0 = 0.0
        fi = f[i]
        for j in range(lo[i], hi[i]):
            s, a, b = _pair(x, vol, h, kid, qscale, norm, i, j)
            d1 += s * b
            g0 += (f[j] - fi) * b
        big_a = -d1  # sum V (x_j - x_i) dW/dx_i, continuum value 1
        c = 1.0 / abs(big_a) if big_a != 0.0 else np.inf
        cond[i] = c
        if _few(lo, hi, i, 2):
            flag[i] = FLAG_FEW
        elif big_a == 0.0:
            flag[i] = FLAG_SINGULAR
        elif c > cond_limit:
            flag[i] = FLAG_ILLCOND
        else:
            flag[i] = FLAG_OK
        grad[i] = g0 / (big_a * h) if flag[i] == FLAG_OK else np.nan


@njit(parallel=True, cache=True)
def cgck_kernel(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eqs 7-12: L-corrected gradient of the Shepard kernel, summing f_j (eq. 12)."""
    for i in prange(x.size):
        m0 = 0.0
        m1 = 0.0
        d0 = 0.0
        d1 = 0.0
        f0 = 0.0
        g0 = 0.0
        for j in range(lo[i], hi[i]):
            s, a, b = _pair(x, vol, h, kid, qscale, norm, i, j)
            fj = f[j]
            m0 += a
            m1 += a * s
            d0 += b
            d1 += b * s
            f0 += fj * a
            g0 += fj * b
        # h V_j grad W0_j = (b_j - a_j gamma) / m0 with gamma = d0 / m0 (eqs 8-9)
        gam = d0 / m0
        big_a = (-d1 + m1 * gam) / m0  # eq. 11, sum V (x_j - x_i) grad W0_j
        c = 1.0 / abs(big_a) if big_a != 0.0 else np.inf
        c = max(c, 1.0 / m0)
        cond[i] = c
        if _few(lo, hi, i, 2):
            flag[i] = FLAG_FEW
        elif big_a == 0.0 or not m0 > 0.0:
            flag[i] = FLAG_SINGULAR
        elif c > cond_limit:
            flag[i] = FLAG_ILLCOND
        else:
            flag[i] = FLAG_OK
        if flag[i] == FLAG_OK:
            grad[i] = (g0 - f0 * gam) / (m0 * big_a * h)
        else:
            grad[i] = np.nan


# ------------------------------------------- reproducing kernels, closed forms


@njit(parallel=True, cache=True)
def rk1_kernel(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eqs 13-15, W1 = alpha (1 + beta s) W, differentiated with the full chain rule."""
    for i in prange(x.size):
        m0 = 0.0
        m1 = 0.0
        m2 = 0.0
        d0 = 0.0
        d1 = 0.0
        d2 = 0.0
        f0 = 0.0
        f1 = 0.0
        g0 = 0.0
        g1 = 0.0
        for j in range(lo[i], hi[i]):
            s, a, b = _pair(x, vol, h, kid, qscale, norm, i, j)
            fj = f[j]
            as_ = a * s
            bs = b * s
            m0 += a
            m1 += as_
            m2 += as_ * s
            d0 += b
            d1 += bs
            d2 += bs * s
            f0 += fj * a
            f1 += fj * as_
            g0 += fj * b
            g1 += fj * bs
        det = m0 * m2 - m1 * m1
        nrm = max(abs(m0) + abs(m1), abs(m1) + abs(m2))
        c = nrm * nrm / det if det > 0.0 else np.inf
        cond[i] = c
        if _few(lo, hi, i, 2):
            flag[i] = FLAG_FEW
        elif not det > 0.0:
            flag[i] = FLAG_SINGULAR
        elif c > cond_limit:
            flag[i] = FLAG_ILLCOND
        else:
            flag[i] = FLAG_OK
        if flag[i] != FLAG_OK:
            grad[i] = np.nan
            continue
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
        grad[i] = hg / h


@njit
def _cond1_sym3(m0, m1, m2, m3, m4):
    """1-norm condition number of the Hankel matrix [[m0,m1,m2],[m1,m2,m3],[m2,m3,m4]]."""
    c00 = m2 * m4 - m3 * m3
    c01 = -(m1 * m4 - m3 * m2)
    c02 = m1 * m3 - m2 * m2
    c11 = m0 * m4 - m2 * m2
    c12 = -(m0 * m3 - m1 * m2)
    c22 = m0 * m2 - m1 * m1
    det = m0 * c00 + m1 * c01 + m2 * c02
    if not det > 0.0:
        return np.inf, det
    n_m = max(abs(m0) + abs(m1) + abs(m2), abs(m1) + abs(m2) + abs(m3),
              abs(m2) + abs(m3) + abs(m4))
    n_inv = max(abs(c00) + abs(c01) + abs(c02), abs(c01) + abs(c11) + abs(c12),
                abs(c02) + abs(c12) + abs(c22)) / det
    return n_m * n_inv, det


@njit(parallel=True, cache=True)
def rk2_kernel(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eqs 16-19 with the errata of NOTES.md: W2 = alpha' (1 + beta' s + gamma' s^2) W."""
    for i in prange(x.size):
        m0 = 0.0
        m1 = 0.0
        m2 = 0.0
        m3 = 0.0
        m4 = 0.0
        d0 = 0.0
        d1 = 0.0
        d2 = 0.0
        d3 = 0.0
        d4 = 0.0
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        for j in range(lo[i], hi[i]):
            s, a, b = _pair(x, vol, h, kid, qscale, norm, i, j)
            fj = f[j]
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
        c, det = _cond1_sym3(m0, m1, m2, m3, m4)
        cond[i] = c
        if _few(lo, hi, i, 3):
            flag[i] = FLAG_FEW
        elif not det > 0.0:
            flag[i] = FLAG_SINGULAR
        elif c > cond_limit:
            flag[i] = FLAG_ILLCOND
        else:
            flag[i] = FLAG_OK
        if flag[i] != FLAG_OK:
            grad[i] = np.nan
            continue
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
        grad[i] = hg / h


# ------------------------------------- reproducing kernels of any order p, solved


@njit
def _cholesky_inverse(mat, lower, inv, n):
    """Invert the SPD n x n ``mat`` into ``inv`` via Cholesky; False if a pivot <= 0."""
    for k in range(n):
        acc = mat[k, k]
        for m in range(k):
            acc -= lower[k, m] * lower[k, m]
        if not acc > 0.0:
            return False
        lkk = np.sqrt(acc)
        lower[k, k] = lkk
        for r in range(k + 1, n):
            acc2 = mat[r, k]
            for m in range(k):
                acc2 -= lower[r, m] * lower[k, m]
            lower[r, k] = acc2 / lkk
    # inv = L^-T L^-1, column by column: solve L y = e_c, then L^T z = y.
    for col in range(n):
        for r in range(n):
            acc = 1.0 if r == col else 0.0
            for m in range(r):
                acc -= lower[r, m] * inv[m, col]
            inv[r, col] = acc / lower[r, r]
        for r in range(n - 1, -1, -1):
            acc = inv[r, col]
            for m in range(r + 1, n):
                acc -= lower[m, r] * inv[m, col]
            inv[r, col] = acc / lower[r, r]
    return True


@njit(parallel=True, cache=True)
def rkp_kernel(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Reproducing kernel of order p: W~ = W sum_k c_k s^k with sum V s^m W~ = delta_m0.

    c = M^-1 e0 and h dc/dx = -M^-1 T c, with M_mk = M_{m+k}, T_mk = (m+k) M_{m+k-1}
    + D_{m+k}; then h grad = sum_k c_k (G_k + k F_{k-1}) + (h dc_k) F_k.
    """
    n = x.size
    p = order
    nb = p + 1
    nchunks = (n + _CHUNK - 1) // _CHUNK
    for chunk in prange(nchunks):
        mom = np.empty(2 * p + 1)
        dmom = np.empty(2 * p + 1)
        fm = np.empty(nb)
        gm = np.empty(nb)
        mat = np.empty((nb, nb))
        lower = np.zeros((nb, nb))
        inv = np.empty((nb, nb))
        tc = np.empty(nb)
        for i in range(chunk * _CHUNK, min(n, (chunk + 1) * _CHUNK)):
            mom[:] = 0.0
            dmom[:] = 0.0
            fm[:] = 0.0
            gm[:] = 0.0
            for j in range(lo[i], hi[i]):
                s, a, b = _pair(x, vol, h, kid, qscale, norm, i, j)
                fj = f[j]
                pw = 1.0
                for k in range(2 * p + 1):
                    mom[k] += a * pw
                    dmom[k] += b * pw
                    if k < nb:
                        fm[k] += fj * a * pw
                        gm[k] += fj * b * pw
                    pw *= s
            nrm = 0.0
            for r in range(nb):
                rowsum = 0.0
                for c in range(nb):
                    mat[r, c] = mom[r + c]
                    rowsum += abs(mom[r + c])
                nrm = max(nrm, rowsum)
            ok = _cholesky_inverse(mat, lower, inv, nb)
            if ok:
                ninv = 0.0
                for r in range(nb):
                    rowsum = 0.0
                    for c in range(nb):
                        rowsum += abs(inv[r, c])
                    ninv = max(ninv, rowsum)
                cond[i] = nrm * ninv
            else:
                cond[i] = np.inf
            if _few(lo, hi, i, nb):
                flag[i] = FLAG_FEW
            elif not ok:
                flag[i] = FLAG_SINGULAR
            elif cond[i] > cond_limit:
                flag[i] = FLAG_ILLCOND
            else:
                flag[i] = FLAG_OK
            if flag[i] != FLAG_OK:
                grad[i] = np.nan
                continue
            # c = inv[:, 0]; tc = T c
            for r in range(nb):
                acc = 0.0
                for c in range(nb):
                    k = r + c
                    t = dmom[k] + (k * mom[k - 1] if k > 0 else 0.0)
                    acc += t * inv[c, 0]
                tc[r] = acc
            hg = 0.0
            for k in range(nb):
                ck = inv[k, 0]
                dck = 0.0
                for c in range(nb):
                    dck -= inv[k, c] * tc[c]
                hg += ck * gm[k] + dck * fm[k]
                if k > 0:
                    hg += ck * k * fm[k - 1]
            grad[i] = hg / h


# ------------------------------------------------------------------ registry


@dataclass(frozen=True)
class Method:
    """A registered gradient method.

    ``degree`` is the highest polynomial degree whose gradient it reproduces exactly
    at every particle (-1: not even constants); ``min_neighbours`` the fewest
    neighbours (self included) for which its system can be non-singular.
    """

    name: str
    kernel: object
    equation: str
    degree: int
    min_neighbours: int
    order: int
    description: str
    form: str  # "plain", "closed" (paper's formulas) or "solve" (moment system)


def _rk_solved(p: int) -> Method:
    return Method(
        f"rk{p}" if p not in (1, 2) else f"rk{p}_solve", rkp_kernel,
        "NOTES.md: sum_j V_j r^k W~_j = delta_k0, k <= p", p, p + 1, p,
        f"reproducing kernel of order {p}, from the (p+1)x(p+1) moment system", "solve")


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("sph", sph_kernel, "eq. 3b", -1, 1, 0, "plain SPH gradient, no correction", "plain"),
        Method("sph_diff", sph_diff_kernel, "eq. 6 with L = 1", 0, 1, 0,
               "difference form sum V (f_j - f_i) grad W", "plain"),
        Method("kgc", kgc_kernel, "eqs. 4-6", 1, 2, 0,
               "corrected kernel gradient L grad W, difference form", "closed"),
        Method("cgck", cgck_kernel, "eqs. 7-12", 1, 2, 0,
               "corrected gradient of the Shepard-corrected kernel (Bonet and Lok)", "closed"),
        Method("rk1", rk1_kernel, "eqs. 13-15", 1, 2, 1,
               "gradient of the first-order corrected kernel W1 (paper's closed form)", "closed"),
        Method("rk2", rk2_kernel, "eqs. 16-19 (errata applied)", 2, 3, 2,
               "gradient of the second-order corrected kernel W2 (paper's closed form)", "closed"),
        *(_rk_solved(p) for p in range(MAX_ORDER + 1)),
    )
}


def get_method(name: str) -> Method:
    """Look a method up by name; ValueError names the allowed ones."""
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        from .util import did_you_mean

        raise ValueError(
            f"unknown method {name!r}{did_you_mean(name, METHODS)}; "
            f"allowed: {', '.join(METHODS)}"
        ) from None
