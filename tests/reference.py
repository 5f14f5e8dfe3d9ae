"""Slow, obviously-correct twins of sphconv's numerical core, for the tests only.

Written from the paper and docs/conventions.md, not from
sphconv/methods/: one particle at a time, plain Python / NumPy / mpmath, brute-force
neighbours, ``r = x_i - x_j`` in physical units (no scaled offsets, no one-pass moment
sums, no hand-written inverses).  Everything is generic over the number type, so the
same code runs in float64, in complex arithmetic (complex step) and in mpmath at 50
digits.

Nothing here imports sphconv.methods or sphconv.neighbours; the only link to
sphconv is the kernel *name*.

Contents
--------
* kernel shapes ``shape(name, q)``, ``shape_d(name, q)``, their breakpoints and
  normalisations, written from the textbook definitions (truncated-power form for the
  B-splines, product rule for the Wendland derivatives);
* ``kernel_w`` / ``kernel_dw``: W(r, h) and dW/dx_i with the kappa override convention
  of docs/conventions.md and kernels.py (the shape stretched to support kappa h, still
  of unit integral);
* ``brute_neighbours``: all j with abs(x_i - x_j) < R, self included;
* the methods: eq. 3b (sph), eq. 6 with L = 1 (sph_diff), eqs 4-6 (kgc), eqs 7-12
  (cgck), and the reproducing kernel of order p from the moment conditions of
  docs/conventions.md, sum_j V_j r_j^k W~_j(x) = delta_k0, solved with a dense solver;
* the paper's closed-form corrected kernels W1 (eqs 13-14) and W2 (eqs 16-18 with the
  errata of docs/conventions.md) as *values* W~_j(x), for the complex-step check;
* ``roundoff_bound``: the per-particle round-off scale the tests use;
* ``cholesky_lower``, ``chol_solve``, ``chol_inverse``, ``max_row_sum``: one small
  matrix at a time in plain Python floats, the twins that sphconv.methods.linalg's
  batched solves must match bit for bit (tests/test_linalg.py).
"""
from __future__ import annotations

import cmath
import math

import mpmath
import numpy as np

EPS = float(np.finfo(np.float64).eps)


# ----------------------------------------------------------------- number helpers


def _is_mp(v) -> bool:
    return isinstance(v, (mpmath.mpf, mpmath.mpc))


def _exp(z):
    if _is_mp(z):
        return mpmath.exp(z)
    if isinstance(z, complex):
        return cmath.exp(z)
    return math.exp(z)


def _re(z):
    """Real part (pieces of a piecewise kernel are chosen from it)."""
    return z.real


def _pos(t):
    """Truncated power base (t)_+ chosen from the real part; analytic inside a piece."""
    return t if _re(t) > 0 else 0 * t


# ----------------------------------------------------------------- kernel shapes
#
# Each entry: (w, dw/dq, kappa, sigma_float, sigma_exact, breakpoints).
# B-splines in truncated-power form: M4 = [(2-q)_+^3 - 4 (1-q)_+^3] / 4,
# M6 = (3-q)_+^5 - 6 (2-q)_+^5 + 15 (1-q)_+^5.  Wendland (d = 1) in s = q/2:
# C2 (1-s)^3 (1+3s), C4 (1-s)^5 (1+5s+8s^2), C6 (1-s)^7 (1+7s+19s^2+21s^3).
# Normalisations sigma = 1 / int_{-kappa}^{kappa} w(|q|) dq, by Beta integrals
# (int_0^1 s^a (1-s)^b ds = a! b! / (a+b+1)!), e.g. C2: 2 * 2 * (1/4 + 3/20) = 8/5.


def _m4(q):
    return (_pos(2 - q) ** 3 - 4 * _pos(1 - q) ** 3) / 4


def _m4_d(q):
    return -3 * (_pos(2 - q) ** 2 - 4 * _pos(1 - q) ** 2) / 4


def _m6(q):
    return _pos(3 - q) ** 5 - 6 * _pos(2 - q) ** 5 + 15 * _pos(1 - q) ** 5


def _m6_d(q):
    return -5 * (_pos(3 - q) ** 4 - 6 * _pos(2 - q) ** 4 + 15 * _pos(1 - q) ** 4)


def _wendland(n, poly, dpoly):
    """(1 - s)^n P(s) on s = q/2 < 1, and its q-derivative by the product rule."""

    def w(q):
        if _re(q) >= 2:
            return 0 * q
        s = q / 2
        return (1 - s) ** n * poly(s)

    def dw(q):
        if _re(q) >= 2:
            return 0 * q
        s = q / 2
        # d/dq = (1/2) d/ds
        return ((1 - s) ** n * dpoly(s) - n * (1 - s) ** (n - 1) * poly(s)) / 2

    return w, dw


_c2 = _wendland(3, lambda s: 1 + 3 * s, lambda s: 3 + 0 * s)
_c4 = _wendland(5, lambda s: 1 + 5 * s + 8 * s * s, lambda s: 5 + 16 * s)
_c6 = _wendland(7, lambda s: 1 + 7 * s + 19 * s * s + 21 * s ** 3,
                lambda s: 7 + 38 * s + 63 * s * s)


def _gauss(q):
    if _re(q) >= 3:
        return 0 * q
    return _exp(-q * q) - _exp(-9 + 0 * q)


def _gauss_d(q):
    if _re(q) >= 3:
        return 0 * q
    return -2 * q * _exp(-q * q)


def _gauss_sigma_exact():
    return 1 / (mpmath.sqrt(mpmath.pi) * mpmath.erf(3) - 6 * mpmath.exp(-9))


KERNEL_TABLE = {
    "cubic_spline": (_m4, _m4_d, 2, lambda: mpmath.mpf(2) / 3, (1.0, 2.0)),
    "quintic_spline": (_m6, _m6_d, 3, lambda: mpmath.mpf(1) / 120, (1.0, 2.0, 3.0)),
    "wendland_c2": (_c2[0], _c2[1], 2, lambda: mpmath.mpf(5) / 8, (2.0,)),
    "wendland_c4": (_c4[0], _c4[1], 2, lambda: mpmath.mpf(3) / 4, (2.0,)),
    "wendland_c6": (_c6[0], _c6[1], 2, lambda: mpmath.mpf(55) / 64, (2.0,)),
    "gaussian": (_gauss, _gauss_d, 3, _gauss_sigma_exact, (3.0,)),
}
# Which kernels are polynomial on each piece (Gauss-Legendre is then exact).
POLYNOMIAL_KERNELS = ("cubic_spline", "quintic_spline", "wendland_c2", "wendland_c4",
                      "wendland_c6")


def shape(name, q):
    """w(q) for q >= 0 (float, complex, mpf or mpc); zero for Re q >= kappa."""
    w, _, kappa, _, _ = KERNEL_TABLE[name]
    if _re(q) >= kappa:
        return 0 * q
    return w(q)


def shape_d(name, q):
    """dw/dq; zero for Re q >= kappa."""
    _, dw, kappa, _, _ = KERNEL_TABLE[name]
    if _re(q) >= kappa:
        return 0 * q
    return dw(q)


def natural_kappa(name):
    return KERNEL_TABLE[name][2]


def breakpoints(name):
    """Interior breakpoints and the support end, in q, of the natural kernel."""
    return KERNEL_TABLE[name][4]


def sigma(name, exact=False):
    s = KERNEL_TABLE[name][3]()
    return s if exact else float(s)


def _stretch(name, kappa, exact):
    """(s, norm) of the stretched kernel: W = norm / h * w(s |r| / h), s = kappa0 / kappa."""
    k0 = natural_kappa(name)
    if kappa is None:
        s = mpmath.mpf(1) if exact else 1.0
    else:
        s = (mpmath.mpf(k0) / mpmath.mpf(kappa)) if exact else k0 / float(kappa)
    return s, sigma(name, exact) * s


def _sign(r):
    return 1 if _re(r) >= 0 else -1


def kernel_w(name, r, h, kappa=None, exact=False):
    """W(r, h): |r| is written sign(Re r) * r so that it stays analytic for complex r."""
    s, norm = _stretch(name, kappa, exact)
    return norm / h * shape(name, _sign(r) * r * s / h)


def kernel_dw(name, r, h, kappa=None, exact=False):
    """dW/dr, r = x_i - x_j (so this is the gradient with respect to x_i)."""
    s, norm = _stretch(name, kappa, exact)
    sg = _sign(r)
    return norm * s / (h * h) * shape_d(name, sg * r * s / h) * sg


# ----------------------------------------------------------------- neighbours


def brute_neighbours(x, radius):
    """Index arrays of all j with abs(x[i] - x[j]) < radius (self included)."""
    x = np.asarray(x, dtype=np.float64)
    return [np.flatnonzero(np.abs(x[i] - x) < radius) for i in range(x.size)]


def support_radius(name, h, kappa=None):
    return (natural_kappa(name) if kappa is None else float(kappa)) * h


# ----------------------------------------------------------------- dense solver


def _solve(a, b):
    """Solve a y = b for a list-of-lists a; numpy for float/complex, mpmath for mp."""
    if any(_is_mp(v) for row in a for v in row):
        return list(mpmath.lu_solve(mpmath.matrix(a), mpmath.matrix(b)))
    return list(np.linalg.solve(np.array(a), np.array(b)))


# ----------------------------------------------------------------- methods


class _Particles:
    """Positions, volumes, field and h in the requested arithmetic.

    Every float64 input converts exactly to mpf.  ``f`` may also be a callable, then
    evaluated at the converted positions in the working arithmetic (so a polynomial
    field is exact in mpmath rather than rounded to float64 first).
    """

    def __init__(self, x, vol, f, h, exact):
        self.exact = exact
        x = np.asarray(x, dtype=np.float64)
        self.xf = x
        conv = mpmath.mpf if exact else float
        self.x = [conv(float(v)) for v in x]
        self.v = [conv(float(v)) for v in vol]
        self.f = [f(v) for v in self.x] if callable(f) else [conv(float(v)) for v in f]
        self.h = conv(float(h))


def _nan(exact):
    return mpmath.nan if exact else float("nan")


def sph_at(P, i, nb, kname, kappa):
    """Eq. 3b: sum_j V_j f_j dW_j(x_i)."""
    return sum(P.v[j] * P.f[j] * kernel_dw(kname, P.x[i] - P.x[j], P.h, kappa, P.exact)
               for j in nb)


def sph_diff_at(P, i, nb, kname, kappa):
    """Eq. 6 with L = 1: sum_j V_j (f_j - f_i) dW_j(x_i)."""
    return sum(P.v[j] * (P.f[j] - P.f[i])
               * kernel_dw(kname, P.x[i] - P.x[j], P.h, kappa, P.exact) for j in nb)


def kgc_at(P, i, nb, kname, kappa):
    """Eqs 4-6: L_i = (sum V (x_j - x_i) dW)^-1, grad = L_i sum V (f_j - f_i) dW."""
    dws = {j: kernel_dw(kname, P.x[i] - P.x[j], P.h, kappa, P.exact) for j in nb}
    l_inv = sum(P.v[j] * (P.x[j] - P.x[i]) * dws[j] for j in nb)
    return sum(P.v[j] * (P.f[j] - P.f[i]) * dws[j] for j in nb) / l_inv, l_inv


def cgck_at(P, i, nb, kname, kappa):
    """Eqs 7-12, literally: Shepard kernel (7), its gradient (8-9), L (11), sum (12)."""
    w = {j: kernel_w(kname, P.x[i] - P.x[j], P.h, kappa, P.exact) for j in nb}
    dw = {j: kernel_dw(kname, P.x[i] - P.x[j], P.h, kappa, P.exact) for j in nb}
    m0 = sum(P.v[j] * w[j] for j in nb)                       # denominator of (7)
    gamma = sum(P.v[j] * dw[j] for j in nb) / m0              # (9)
    grad_w0 = {j: (dw[j] - w[j] * gamma) / m0 for j in nb}    # (8)
    l_inv = sum(P.v[j] * (P.x[j] - P.x[i]) * grad_w0[j] for j in nb)   # (11)
    grad = sum(P.v[j] * P.f[j] * grad_w0[j] for j in nb) / l_inv       # (10), (12)
    return grad, l_inv, m0


def rk_moments(P, X, nb, p, kname, kappa, drop_shift=False):
    """Moment system of the order-p reproducing kernel at the field point X.

    W~_j(X) = W_j(X) sum_k c_k(X) t_j^k, t_j = (X - x_j) / h (scaling r by h does not
    change W~, it only keeps the matrix O(1)), with sum_j V_j t_j^m W~_j = delta_m0, i.e.
    M c = e0, M_mk = sum_j V_j t_j^(m+k) W_j.  Returns M, dM/dX, F, dF/dX with
    F_k = sum_j V_j f_j t_j^k W_j.  Derivatives by the product rule, t' = 1/h:
    d/dX [t^n W] = n t^(n-1) W / h + t^n W'.  ``drop_shift=True`` leaves the first term
    out of dM/dX (the mistake docs/conventions.md warns about), for negative controls
    only.
    """
    h = P.h
    n = p + 1
    zero = 0 * X
    mom = [zero] * (2 * p + 1)
    dmom = [zero] * (2 * p + 1)
    fm = [zero] * n
    dfm = [zero] * n
    for j in nb:
        r = X - P.x[j]
        t = r / h
        wj = kernel_w(kname, r, h, kappa, P.exact)
        dwj = kernel_dw(kname, r, h, kappa, P.exact)
        for k in range(2 * p + 1):
            tk = t ** k
            dtk = k * t ** (k - 1) / h if k > 0 else zero
            mom[k] = mom[k] + P.v[j] * tk * wj
            dmom[k] = dmom[k] + P.v[j] * ((0 * dtk if drop_shift else dtk) * wj + tk * dwj)
            if k < n:
                fm[k] = fm[k] + P.v[j] * P.f[j] * tk * wj
                dfm[k] = dfm[k] + P.v[j] * P.f[j] * (dtk * wj + tk * dwj)
    mat = [[mom[a + b] for b in range(n)] for a in range(n)]
    dmat = [[dmom[a + b] for b in range(n)] for a in range(n)]
    return mat, dmat, fm, dfm


def rk_value_and_gradient(P, X, nb, p, kname, kappa, drop_shift=False):
    """u(X) = sum_j V_j f_j W~_j(X) and du/dX for the order-p reproducing kernel.

    With c = M^-1 e0 and d = M^-1 F (M symmetric): u = c . F = d_0 and, differentiating
    M c = e0 and M d = F, du/dX = c . (F' - M' d).
    """
    mat, dmat, fm, dfm = rk_moments(P, X, nb, p, kname, kappa, drop_shift)
    n = p + 1
    one = 1 + 0 * X
    e0 = [one] + [0 * X] * (n - 1)
    c = _solve(mat, e0)
    d = _solve(mat, fm)
    u = sum(c[k] * fm[k] for k in range(n))
    du = sum(c[a] * (dfm[a] - sum(dmat[a][b] * d[b] for b in range(n))) for a in range(n))
    return u, du, mat


def ig_gradient(P, i, nb, p, kname, kappa):
    """The implicit gradient of order p (moving least squares, docs/conventions.md, 11.6) at particle i:
    fit f_j ~ sum_k a_k t_j^k with t_j = (x_j - x_i) / h, weighted by V_j W_ij, i.e.
    M a = sum_j V_j W_ij t_j^k f_j with M_kl = sum_j V_j W_ij t_j^(k+l); the gradient is
    a_1 / h.  Returns ``(grad, M)``."""
    t = {j: (P.x[j] - P.x[i]) / P.h for j in nb}
    w = {j: kernel_w(kname, P.x[i] - P.x[j], P.h, kappa, P.exact) for j in nb}
    n = p + 1
    mat = [[sum(P.v[j] * w[j] * t[j] ** (a + b) for j in nb) for b in range(n)]
           for a in range(n)]
    rhs = [sum(P.v[j] * w[j] * t[j] ** a * P.f[j] for j in nb) for a in range(n)]
    return _solve(mat, rhs)[1] / P.h, mat


def rk_value(P, X, nb, p, kname, kappa):
    return rk_value_and_gradient(P, X, nb, p, kname, kappa)[0]


def paper_w1_value(P, X, nb, kname, kappa):
    """u(X) = sum_j V_j f_j W1_j(X), eqs 13-14 in r = X - x_j (physical units)."""
    r = {j: X - P.x[j] for j in nb}
    w = {j: kernel_w(kname, r[j], P.h, kappa, P.exact) for j in nb}
    m = [sum(P.v[j] * r[j] ** k * w[j] for j in nb) for k in range(3)]
    beta = (1 / m[2]) * sum(P.v[j] * (-r[j]) * w[j] for j in nb)       # (14a)
    alpha = 1 / sum(P.v[j] * w[j] * (1 + beta * r[j]) for j in nb)     # (14b)
    return sum(P.v[j] * P.f[j] * alpha * (1 + beta * r[j]) * w[j] for j in nb)  # (13)


def paper_w2_value(P, X, nb, kname, kappa):
    """u(X) = sum_j V_j f_j W2_j(X), eqs 16-18 with M4 defined and beta' in 17c."""
    r = {j: X - P.x[j] for j in nb}
    w = {j: kernel_w(kname, r[j], P.h, kappa, P.exact) for j in nb}
    m0, m1, m2, m3, m4 = (sum(P.v[j] * r[j] ** k * w[j] for j in nb) for k in range(5))
    gam = (m2 - m1 * m3 / m2) / (m3 * m3 / m2 - m4)      # (17a)
    beta = -(m1 + gam * m3) / m2                           # (17b)
    alpha = 1 / (m0 + beta * m1 + gam * m2)               # (17c), beta' (errata)
    return sum(P.v[j] * P.f[j] * alpha * (1 + beta * r[j] + gam * r[j] ** 2) * w[j]
               for j in nb)                                # (18)


# Fewest neighbours (self included) with which each system can be non-singular:
# kgc/cgck need one other particle for L; order p needs p + 1 distinct points.
def _min_neighbours(method):
    if method in ("sph", "sph_diff"):
        return 1
    if method in ("kgc", "cgck"):
        return 2
    return rk_order(method) + 1


def rk_order(method):
    """Order p of a reproducing-kernel method name (rk1, rk2_solve, rk4, ...)."""
    if not method.startswith("rk"):
        raise KeyError(method)
    return int(method[2:].split("_")[0])


REFERENCE_METHODS = ("sph", "sph_diff", "kgc", "cgck", "rk1", "rk2", "rk0", "rk1_solve",
                     "rk2_solve", "rk3", "rk4", "rk5", "rk6", "rk1_ig", "rk2_ig")


def reference_gradient(method, x, vol, f, h, kernel="cubic_spline", kappa=None,
                       exact=False):
    """Per-particle gradient and condition number of ``method``, slowly.

    ``f`` is an array of values or a callable (see ``_Particles``).
    Returns ``(grad, cond, n_neighbours)``: lists (mpf if ``exact``), grad NaN where
    there are fewer neighbours than the method needs.  ``cond`` is the 1-norm condition
    number of the moment matrix in t = r/h for the reproducing kernels (and the implicit
    gradients rk1_ig, rk2_ig), 1/|A| for kgc
    (A = 1/L), max(1/|A|, 1/M0) for cgck, NaN for sph and sph_diff (as documented in
    sphconv.methods).
    """
    P = _Particles(x, vol, f, h, exact)
    nbs = brute_neighbours(P.xf, support_radius(kernel, float(h), kappa))
    need = _min_neighbours(method)
    grads, conds = [], []
    for i, nb in enumerate(nbs):
        nb = [int(j) for j in nb]
        cond = float("nan")
        if len(nb) < need:
            grads.append(_nan(exact))
            conds.append(cond)
            continue
        if method == "sph":
            g = sph_at(P, i, nb, kernel, kappa)
        elif method == "sph_diff":
            g = sph_diff_at(P, i, nb, kernel, kappa)
        elif method == "kgc":
            g, a = kgc_at(P, i, nb, kernel, kappa)
            cond = 1 / abs(float(a))
        elif method == "cgck":
            g, a, m0 = cgck_at(P, i, nb, kernel, kappa)
            cond = max(1 / abs(float(a)), 1 / float(m0))
        else:
            try:
                if method.endswith("_ig"):
                    g, mat = ig_gradient(P, i, nb, rk_order(method), kernel, kappa)
                else:
                    _, g, mat = rk_value_and_gradient(P, P.x[i], nb, rk_order(method),
                                                      kernel, kappa)
            except (np.linalg.LinAlgError, ZeroDivisionError):
                grads.append(_nan(exact))
                conds.append(float("inf"))
                continue
            cond = float(np.linalg.cond(np.array(mat, dtype=np.float64), 1))
        grads.append(g)
        conds.append(cond)
    return grads, conds, [len(nb) for nb in nbs]


# ----------------------------------------------------------------- test helpers


def roundoff_bound(x, f, h, n_neighbours, cond, radius):
    """Per-particle round-off scale  n_i * max(cond_i, 1) * eps * max_{j in N(i)} |f_j| / h.

    Why this shape: the corrected gradient is (1/h) times a sum over the n_i neighbours
    of f_j times O(1) weights, so plain summation contributes about n_i * eps *
    max|f_j| / h (Higham's bound for a length-n dot product), and the correction
    amplifies perturbations of its small linear system by at most its condition number
    (cond_i; NaN for methods that invert nothing, counted as 1).  The tests multiply
    this by a modest factor measured on their own cases.
    """
    x = np.asarray(x, dtype=np.float64)
    f = np.asarray(f, dtype=np.float64)
    nbs = brute_neighbours(x, radius)
    fmax = np.array([np.max(np.abs(f[nb])) for nb in nbs])
    c = np.where(np.isnan(cond), 1.0, np.asarray(cond, dtype=np.float64))
    return np.asarray(n_neighbours) * np.maximum(c, 1.0) * EPS * np.maximum(fmax, 1e-300) / h


# ----------------------------------------------------------------- small dense solves
#
# Per-matrix twins of sphconv.methods.linalg, plain Python floats in the textbook
# order (left-looking Cholesky; forward, then backward substitution, each sum taken
# term by term in ascending index), so the batched versions must match them bit for bit.


def cholesky_lower(mat):
    """Lower L with L L^T = mat (list of lists), or None at a pivot that is not > 0."""
    n = len(mat)
    low = [[0.0] * n for _ in range(n)]
    for k in range(n):
        acc = mat[k][k]
        for m in range(k):
            acc -= low[k][m] * low[k][m]
        if not acc > 0.0:
            return None
        low[k][k] = math.sqrt(acc)
        for r in range(k + 1, n):
            acc = mat[r][k]
            for m in range(k):
                acc -= low[r][m] * low[k][m]
            low[r][k] = acc / low[k][k]
    return low


def chol_solve(low, rhs):
    """x with (L L^T) x = rhs: L y = rhs, then L^T x = y."""
    n = len(low)
    y = [0.0] * n
    for r in range(n):
        acc = rhs[r]
        for m in range(r):
            acc -= low[r][m] * y[m]
        y[r] = acc / low[r][r]
    for r in range(n - 1, -1, -1):
        acc = y[r]
        for m in range(r + 1, n):
            acc -= low[m][r] * y[m]
        y[r] = acc / low[r][r]
    return y


def chol_inverse(low):
    """(L L^T)^-1 as a list of rows, column c from chol_solve(L, e_c)."""
    n = len(low)
    cols = [chol_solve(low, [1.0 if r == c else 0.0 for r in range(n)]) for c in range(n)]
    return [[cols[c][r] for c in range(n)] for r in range(n)]


def max_row_sum(mat):
    """max_r sum_c |mat[r][c]| (sums in ascending c): the 1-norm of a symmetric matrix."""
    best = 0.0
    for row in mat:
        acc = 0.0
        for v in row:
            acc += abs(v)
        best = max(best, acc)
    return best
