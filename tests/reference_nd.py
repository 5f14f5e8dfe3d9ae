"""Slow, obviously-correct d-dimensional twins of sphconv's nD core, for the tests only.

Written from the 2D/3D conventions (restated in docs/conventions.md, section 11), independently of
sphconv: nothing here
imports sphconv (not its kernels, methods or neighbours); the kernels' textbook formulas
are written out below.  One particle at a time, brute-force neighbours, physical offsets,
dense Gaussian elimination.  Every formula is generic over the number type, so the same
code runs in float64, in complex arithmetic (complex step) and in mpmath.

Contents
--------
* ``kernel_w(name, q, d)``, ``kernel_dw(name, q, d)``: the shape w(q) and dw/dq (the
  Wendland kernels take their d >= 2 forms for d >= 2 and the 1D forms of
  tests/reference.py in d = 1), ``sigma(name, d)``, ``natural_kappa(name)``;
* ``W(r_vec, h, name, kappa)`` and ``gradW(r_vec, h, name, kappa)``: the kernel and its
  gradient with respect to the first argument's position (zero at r = 0).  A kappa
  override stretches the shape so its support is ``kappa' h`` and it still integrates to
  one in d dimensions: ``W(r, h; kappa') = sigma s^d / h^d w(s |r| / h)``,
  ``s = kappa / kappa'`` (in 1D this is sphconv.kernels.Kernel.scaled's ``sigma * s``);
* ``neighbours``: all j with sqrt(sum_k (x_ik - x_jk)^2) < kappa h (strict, in float64,
  squares summed in axis order), self included;
* ``gradient(method, x, vol, f, h, ...)`` for sph, sph_diff, kgc, cgck, rk0..rk3 (full
  field-point derivative, product rule written out), rk1_ig, rk2_ig (MLS implicit
  gradient); ``rk_corrected_kernel`` (the values W~_j(X), for complex steps);
* ``singular(method, x, vol, h, ...)``: whether each particle's system is singular in
  exact arithmetic (decided in mpmath);
* ``error_classes(x, lo, hi, radius)``: interior / face / edge_corner (docs/conventions.md, 11.7);
* ``monomials(p, d)``: the basis ordering used by rk_p and rk_p_ig.

Number types: a quantity is mpmath (mpf / mpc) when computed with ``mp=True`` (40 digits,
``DPS``), else Python float or complex.  Kernel branches compare ``q.real``, so complex q
(complex step) follows the same piece as its real part and stays analytic inside it.
"""
from __future__ import annotations

import cmath
import functools
import math
from itertools import product

import mpmath
import numpy as np

DPS = 40
KERNELS = ("cubic_spline", "quintic_spline", "wendland_c2", "wendland_c4", "wendland_c6",
           "gaussian")
METHODS = ("sph", "sph_diff", "kgc", "cgck", "rk0", "rk1", "rk2", "rk3", "rk1_ig", "rk2_ig")
# Degree of the polynomials whose gradients each method reproduces (docs/conventions.md, 11.6).
DEGREE = {"sph": None, "sph_diff": 0, "kgc": 1, "cgck": 1, "rk0": 0, "rk1": 1, "rk2": 2,
          "rk3": 3, "rk1_ig": 1, "rk2_ig": 2}
CLASSES = ("interior", "face", "edge_corner")


# ----------------------------------------------------------------- number helpers


def _is_mp(v) -> bool:
    return isinstance(v, (mpmath.mpf, mpmath.mpc))


def _any_mp(values) -> bool:
    return any(_is_mp(v) for v in values)


def _exp(z):
    if _is_mp(z):
        return mpmath.exp(z)
    if isinstance(z, complex):
        return cmath.exp(z)
    return math.exp(z)


def _sqrt(z):
    """Principal square root in z's own type (analytic near the positive real axis)."""
    if _is_mp(z):
        return mpmath.sqrt(z)
    if isinstance(z, complex):
        return cmath.sqrt(z)
    return math.sqrt(z)


# ----------------------------------------------------------------- kernel shapes
#
# Piecewise polynomials written as in the kernel table of docs/conventions.md, 11.3; each piece's
# derivative by hand
# (product rule for the Wendland functions).  Rational coefficients are written as
# integer operations on q (35 * q * q / 12), so they are exact in mpmath.


def _cubic(q):
    if q.real < 1:
        return 1 - 3 * q * q / 2 + 3 * q * q * q / 4
    if q.real < 2:
        return (2 - q) ** 3 / 4
    return 0 * q


def _cubic_d(q):
    if q.real < 1:
        return -3 * q + 9 * q * q / 4
    if q.real < 2:
        return -3 * (2 - q) ** 2 / 4
    return 0 * q


def _quintic(q):
    """(3-q)^5 - 6(2-q)^5 + 15(1-q)^5, each term dropped past its knot."""
    v = 0 * q
    for knot, coef in ((3, 1), (2, -6), (1, 15)):
        if q.real < knot:
            v = v + coef * (knot - q) ** 5
    return v


def _quintic_d(q):
    v = 0 * q
    for knot, coef in ((3, 1), (2, -6), (1, 15)):
        if q.real < knot:
            v = v - 5 * coef * (knot - q) ** 4
    return v


def _wendland(n, poly, dpoly, variable):
    """w = (1 - q/2)^n P(u) on q < 2, with u = q/2 (1D forms) or u = q (d >= 2 forms);
    dw/dq by the product rule: (1-q/2)^n P'(u) du/dq - (n/2) (1-q/2)^(n-1) P(u)."""
    half = variable == "half"

    def w(q):
        if q.real >= 2:
            return 0 * q
        return (1 - q / 2) ** n * poly(q / 2 if half else q)

    def dw(q):
        if q.real >= 2:
            return 0 * q
        t = 1 - q / 2
        u = q / 2 if half else q
        dp = dpoly(u) / 2 if half else dpoly(u)        # times du/dq
        return t ** n * dp - n * t ** (n - 1) * poly(u) / 2

    return w, dw


# d = 1 forms (tests/reference.py, sphconv's 1D kernels), in s = q / 2.
_C2_1D = _wendland(3, lambda s: 1 + 3 * s, lambda s: 3 + 0 * s, "half")
_C4_1D = _wendland(5, lambda s: 1 + 5 * s + 8 * s * s, lambda s: 5 + 16 * s, "half")
_C6_1D = _wendland(7, lambda s: 1 + 7 * s + 19 * s * s + 21 * s ** 3,
                   lambda s: 7 + 38 * s + 63 * s * s, "half")
# d >= 2 forms (the kernel table of docs/conventions.md, 11.3), in q.
_C2_ND = _wendland(4, lambda q: 2 * q + 1, lambda q: 2 + 0 * q, "q")
_C4_ND = _wendland(6, lambda q: 35 * q * q / 12 + 3 * q + 1, lambda q: 35 * q / 6 + 3, "q")
_C6_ND = _wendland(8, lambda q: 4 * q ** 3 + 25 * q * q / 4 + 4 * q + 1,
                   lambda q: 12 * q * q + 25 * q / 2 + 4, "q")


def _gauss(q):
    if q.real >= 3:
        return 0 * q
    return _exp(-q * q) - _exp(-9 + 0 * q)


def _gauss_d(q):
    if q.real >= 3:
        return 0 * q
    return -2 * q * _exp(-q * q)


def _gauss_sigma(d):
    """1 / int_{|r| < 3} (exp(-|r|^2) - exp(-9)) d^d r, worked out:

    d = 1: 2 int_0^3 = sqrt(pi) erf(3) - 6 e^-9
    d = 2: 2 pi int_0^3 q (e^-q^2 - e^-9) dq = pi (1 - e^-9) - 9 pi e^-9 = pi (1 - 10 e^-9)
    d = 3: 4 pi int_0^3 q^2 (e^-q^2 - e^-9) dq, with int_0^3 q^2 e^-q^2 dq
           = sqrt(pi) erf(3) / 4 - 3 e^-9 / 2 (by parts) and int_0^3 q^2 dq = 9:
           = pi^(3/2) erf(3) - 6 pi e^-9 - 36 pi e^-9 = pi^(3/2) erf(3) - 42 pi e^-9
    """
    pi, e9 = mpmath.pi, mpmath.exp(-9)
    return 1 / {1: mpmath.sqrt(pi) * mpmath.erf(3) - 6 * e9,
                2: pi * (1 - 10 * e9),
                3: pi ** mpmath.mpf(1.5) * mpmath.erf(3) - 42 * pi * e9}[d]


def _table_sigma(one_d, two_d, three_d):
    """sigma_d from the kernel table of docs/conventions.md, 11.3; entries are
    (numerator, denominator, has_pi)."""
    def sigma_of(d):
        num, den, has_pi = (one_d, two_d, three_d)[d - 1]
        v = mpmath.mpf(num) / den
        return v / mpmath.pi if has_pi else v
    return sigma_of


# name: (natural kappa, shapes for d = 1, shapes for d >= 2, sigma_d builder,
#        interior breakpoints and support end in q)
_TABLE = {
    "cubic_spline": (2, (_cubic, _cubic_d), (_cubic, _cubic_d),
                     _table_sigma((2, 3, False), (10, 7, True), (1, 1, True)), (1, 2)),
    "quintic_spline": (3, (_quintic, _quintic_d), (_quintic, _quintic_d),
                       _table_sigma((1, 120, False), (7, 478, True), (1, 120, True)),
                       (1, 2, 3)),
    "wendland_c2": (2, _C2_1D, _C2_ND,
                    _table_sigma((5, 8, False), (7, 4, True), (21, 16, True)), (2,)),
    "wendland_c4": (2, _C4_1D, _C4_ND,
                    _table_sigma((3, 4, False), (9, 4, True), (495, 256, True)), (2,)),
    "wendland_c6": (2, _C6_1D, _C6_ND,
                    _table_sigma((55, 64, False), (39, 14, True), (1365, 512, True)),
                    (2,)),
    "gaussian": (3, (_gauss, _gauss_d), (_gauss, _gauss_d), _gauss_sigma, (3,)),
}
POLYNOMIAL_KERNELS = KERNELS[:5]


def _entry(name):
    try:
        return _TABLE[name]
    except KeyError:
        raise ValueError(f"unknown kernel {name!r}; known: {', '.join(KERNELS)}") from None


def _check_dim(d):
    if d not in (1, 2, 3):
        raise ValueError(f"dimension {d!r}: allowed 1, 2, 3")


def natural_kappa(name) -> int:
    return _entry(name)[0]


def breakpoints(name):
    """Interior breakpoints and the support end, in q, of the natural kernel."""
    return _entry(name)[4]


def kernel_w(name, q, d):
    """w(q) of kernel ``name`` in dimension d (q float, complex, mpf or mpc, Re q >= 0);
    zero for Re q >= kappa."""
    _check_dim(d)
    ent = _entry(name)
    return (ent[1] if d == 1 else ent[2])[0](q)


def kernel_dw(name, q, d):
    """dw/dq of kernel ``name`` in dimension d; zero for Re q >= kappa."""
    _check_dim(d)
    ent = _entry(name)
    return (ent[1] if d == 1 else ent[2])[1](q)


def sigma(name, d, exact=False):
    """sigma_d (the kernel table of docs/conventions.md, 11.3; the Gaussian's worked out
    in ``_gauss_sigma``): an mpf at
    the current mpmath precision if ``exact``, else the float nearest to it (computed at
    30 digits, then rounded once)."""
    _check_dim(d)
    return _sigma_cached(name, d, exact, mpmath.mp.prec if exact else 0)


@functools.cache
def _sigma_cached(name, d, exact, prec):
    if exact:
        return _entry(name)[3](d)
    with mpmath.workdps(30):
        return float(_entry(name)[3](d))


def scaling(name, d, kappa=None, exact=False):
    """``(s, norm)`` with ``W = norm / h^d w(s |r| / h)``: s = kappa0 / kappa', norm =
    sigma_d s^d (s = 1 without an override)."""
    k0 = natural_kappa(name)
    if kappa is None:
        s = mpmath.mpf(1) if exact else 1.0
    else:
        s = mpmath.mpf(k0) / mpmath.mpf(float(kappa)) if exact else k0 / float(kappa)
    return s, sigma(name, d, exact) * s ** d


def support_radius(name, h, kappa=None) -> float:
    """kappa' h in float64 (kappa' the override or the natural kappa)."""
    return (float(natural_kappa(name)) if kappa is None else float(kappa)) * float(h)


def _norm(r):
    return _sqrt(sum(c * c for c in r))


def W(r_vec, h, name, kappa=None):
    """W(r, h) = sigma_d s^d / h^d w(s |r| / h) for the offset r = x_i - x_j (length d).

    Exact (mpmath constants) when any of r, h is an mpmath number.  For complex r,
    |r| = sqrt(sum r_k^2) (principal branch), analytic off r = 0: complex steps work."""
    r = list(r_vec)
    d = len(r)
    exact = _any_mp(r + [h])
    s, norm = scaling(name, d, kappa, exact)
    return norm / h ** d * kernel_w(name, s * _norm(r) / h, d)


def gradW(r_vec, h, name, kappa=None):
    """grad_i W(x_i - x_j): sigma_d s^(d+1) / h^(d+1) w'(s |r| / h) r / |r|, a list of d
    numbers; exactly zero at r = 0."""
    r = list(r_vec)
    d = len(r)
    exact = _any_mp(r + [h])
    rn = _norm(r)
    if rn == 0:
        return [0 * c for c in r]
    s, norm = scaling(name, d, kappa, exact)
    g = norm * s / h ** (d + 1) * kernel_dw(name, s * rn / h, d)
    return [g * c / rn for c in r]


# ----------------------------------------------------------------- neighbours, classes


def neighbours(x, radius):
    """For each i, the indices j (ascending) with sqrt(sum_k (x_ik - x_jk)^2) < radius,
    self included, in float64 exactly as written: the squares summed over k = 0..d-1 in
    axis order starting from 0.0, then sqrt, then the strict comparison.  (Comparing
    the sum with radius^2 instead is not the same rule: for pairs at the radius up to
    rounding the two disagree about a quarter of the time.)"""
    x = _as_points(x)
    out = []
    for i in range(x.shape[0]):
        total = np.zeros(x.shape[0])
        for k in range(x.shape[1]):
            t = x[i, k] - x[:, k]
            total = total + t * t
        out.append(np.flatnonzero(np.sqrt(total) < radius))
    return out


def error_classes(x, lo, hi, radius):
    """The class of each particle (docs/conventions.md, 11.7) by where its support ball lies in the box
    [lo, hi] (scalars or one value per axis): a face is crossed when the particle's
    distance to it is strictly below ``radius`` (kappa h); 0 faces -> "interior", 1 ->
    "face", 2 or more -> "edge_corner".  Every box face counts, so in 1D a support wider
    than the whole interval crosses both ends and is "edge_corner".  Returns an array of
    str."""
    x = _as_points(x)
    d = x.shape[1]
    lo = [float(v) for v in np.broadcast_to(np.asarray(lo, dtype=np.float64), (d,))]
    hi = [float(v) for v in np.broadcast_to(np.asarray(hi, dtype=np.float64), (d,))]
    # 2D/3D: a distance within 1e-9 of the radius only touches (sphconv.particles.registry.TOUCH)
    r = radius if d == 1 else radius - radius * 1e-9
    out = []
    for p in x:
        crossed = sum(1 for k in range(d) for dist in (p[k] - lo[k], hi[k] - p[k])
                      if dist < r)
        out.append(CLASSES[min(crossed, 2)])
    return np.array(out)


def _as_points(x):
    x = np.asarray(x, dtype=np.float64)
    return x[:, None] if x.ndim == 1 else x


# ----------------------------------------------------------------- basis


def monomials(p, d):
    """Exponents alpha (tuples of length d) of the monomials of total degree <= p, in
    graded order: by total degree, then lexicographically descending in the exponents,
    e.g. p = 2, d = 2: 1, x, y, x^2, xy, y^2.  The first is the constant, the next d are
    x_1..x_d (so a_(e_k) is entry 1 + k).  C(p + d, d) of them."""
    out = []
    for deg in range(p + 1):
        out.extend(sorted((a for a in product(range(deg + 1), repeat=d) if sum(a) == deg),
                          reverse=True))
    return out


def _mono(s, alpha, one):
    v = one
    for c, a in zip(s, alpha):
        for _ in range(a):
            v = v * c
    return v


def _basis(s, alphas, one):
    return [_mono(s, a, one) for a in alphas]


def _basis_d(s, alphas, k, one, h):
    """d/dx_k of P(s) with s = (x - x_j) / h: alpha_k s^(alpha - e_k) / h."""
    out = []
    for a in alphas:
        if a[k] == 0:
            out.append(0 * one)
        else:
            lower = tuple(c - (m == k) for m, c in enumerate(a))
            out.append(a[k] * _mono(s, lower, one) / h)
    return out


# ----------------------------------------------------------------- dense solver


class SingularSystem(ZeroDivisionError):
    """An exactly zero pivot in Gaussian elimination."""


def solve(a, b):
    """Solve a y = b by Gaussian elimination with partial pivoting (largest |pivot|).

    ``a``: n x n list of lists, ``b``: list of n right-hand sides, each a list of n
    numbers (so several fields share one elimination).  Any number type; raises
    SingularSystem on an exactly zero pivot.  Returns the solutions as a list of lists.
    """
    n = len(a)
    m = [list(a[r]) + [rhs[r] for rhs in b] for r in range(n)]
    for col in range(n):
        piv = max(range(col, n), key=lambda r: abs(m[r][col]))
        if m[piv][col] == 0:
            raise SingularSystem(f"zero pivot in column {col}")
        m[col], m[piv] = m[piv], m[col]
        for r in range(col + 1, n):
            fac = m[r][col] / m[col][col]
            if fac != 0:
                m[r] = [vr - fac * vc for vr, vc in zip(m[r], m[col])]
    sols = []
    for c in range(len(b)):
        y = [None] * n
        for r in range(n - 1, -1, -1):
            acc = m[r][n + c]
            for k in range(r + 1, n):
                acc = acc - m[r][k] * y[k]
            y[r] = acc / m[r][r]
        sols.append(y)
    return sols


# ----------------------------------------------------------------- particle data


class Particles:
    """Positions, volumes, field and h in the working arithmetic (mpf if ``exact``).

    ``f``: an (N,) or (N, m) array, or a callable of a position (a list of d numbers in
    the working arithmetic) returning a number or a sequence of m numbers; a callable
    lets a polynomial field be exact in mpmath rather than rounded to float64 first.
    ``self.f[j]`` is always a list of m components; ``self.vector`` says whether f had
    components.  float64 inputs convert exactly to mpf.
    """

    def __init__(self, x, vol, f, h, exact):
        self.exact = exact
        self.xf = _as_points(x)
        self.n, self.d = self.xf.shape
        conv = mpmath.mpf if exact else float
        self.one = conv(1)
        self.x = [[conv(float(c)) for c in row] for row in self.xf]
        self.v = [conv(float(v)) for v in np.asarray(vol, dtype=np.float64)]
        self.h = conv(float(h))
        if callable(f):
            vals = [f(xi) for xi in self.x]
            self.vector = isinstance(vals[0], (list, tuple, np.ndarray))
            self.f = [list(v) if self.vector else [v] for v in vals]
        else:
            arr = np.asarray(f, dtype=np.float64)
            self.vector = arr.ndim == 2
            arr = arr.reshape(self.n, -1)
            self.f = [[conv(float(c)) for c in row] for row in arr]
        self.m = len(self.f[0])

    def offset(self, i, j):
        """x_i - x_j."""
        return [a - b for a, b in zip(self.x[i], self.x[j])]


def _zero_vec(P, n):
    return [0 * P.one for _ in range(n)]


# ----------------------------------------------------------------- methods


def _sph(P, i, nb, kern, diff):
    """sum_j V_j f_j grad W_ij (sph), or with f_j - f_i (sph_diff); [m][d]."""
    out = [_zero_vec(P, P.d) for _ in range(P.m)]
    for j in nb:
        g = gradW(P.offset(i, j), P.h, *kern)
        for c in range(P.m):
            df = P.f[j][c] - P.f[i][c] if diff else P.f[j][c]
            out[c] = [o + P.v[j] * df * gk for o, gk in zip(out[c], g)]
    return out


def _correction_matrix(P, i, nb, grads):
    """A = sum_j V_j g_j (x_j - x_i)^T, d x d, rows from g_j, columns from the offset."""
    a = [_zero_vec(P, P.d) for _ in range(P.d)]
    for j in nb:
        off = [-c for c in P.offset(i, j)]          # x_j - x_i
        for r in range(P.d):
            a[r] = [a[r][c] + P.v[j] * grads[j][r] * off[c] for c in range(P.d)]
    return a


def _corrected(P, i, nb, grads, use_fi):
    """A^-1 sum_j V_j f~_j g_j (A from ``_correction_matrix``), f~_j = f_j - f_i
    (``use_fi``) or f_j: the d x d correction of kgc and cgck; [m][d]."""
    rhs = [_zero_vec(P, P.d) for _ in range(P.m)]
    for j in nb:
        for c in range(P.m):
            fj = P.f[j][c] - P.f[i][c] if use_fi else P.f[j][c]
            rhs[c] = [o + P.v[j] * fj * gk for o, gk in zip(rhs[c], grads[j])]
    return solve(_correction_matrix(P, i, nb, grads), rhs)


def _kgc(P, i, nb, kern):
    grads = {j: gradW(P.offset(i, j), P.h, *kern) for j in nb}
    return _corrected(P, i, nb, grads, use_fi=True)


def shepard_gradients(P, i, nb, kern):
    """grad_i of W~_ij = W_ij / S_i, S_i = sum_k V_k W_ik (the denominator depends on
    x_i): (grad W_ij - W_ij gamma_i) / S_i, gamma_i = sum_k V_k grad W_ik / S_i."""
    w = {j: W(P.offset(i, j), P.h, *kern) for j in nb}
    g = {j: gradW(P.offset(i, j), P.h, *kern) for j in nb}
    s = sum(P.v[j] * w[j] for j in nb)
    gamma = [sum(P.v[j] * g[j][k] for j in nb) / s for k in range(P.d)]
    return {j: [(g[j][k] - w[j] * gamma[k]) / s for k in range(P.d)] for j in nb}


def _cgck(P, i, nb, kern):
    """1D cgck (tests/reference.py, eq. 12) in d dimensions: the Shepard kernel's exact
    gradient, A = sum_j V_j grad W~_ij (x_j - x_i)^T, grad f = A^-1 sum_j V_j f_j
    grad W~_ij (f_j, not f_j - f_i, as eq. 12; the same for exact Shepard gradients
    since sum_j V_j grad W~_ij = 0)."""
    return _corrected(P, i, nb, shepard_gradients(P, i, nb, kern), use_fi=False)


def rk_moment_matrix(P, X, nb, alphas, kern, with_derivative):
    """M(X) = sum_j V_j P(s_j) P(s_j)^T W(X - x_j), s_j = (X - x_j) / h, and, if asked,
    dM/dX_k for k < d.

    Entry (a, b) of P P^T is the monomial s^(alpha_a + alpha_b), so M_ab = m(alpha_a +
    alpha_b) with the moments m(g) = sum_j V_j s_j^g W_j over the exponents g of total
    degree <= 2p; and by the product rule (d s^g / dX_k = g_k s^(g - e_k) / h)
    d_k m(g) = g_k m(g - e_k) / h + sum_j V_j s_j^g d_k W_j, the derivative of the
    moment matrix with nothing dropped.

    Returns (M, [dM_k], per-neighbour data {j: (P_j, [dP_jk], W_j, gradW_j)})."""
    zero = 0 * X[0]
    one = P.one + zero
    gammas = monomials(2 * max(sum(a) for a in alphas), P.d)
    mom = {g: zero for g in gammas}
    gmom = [{g: zero for g in gammas} for _ in range(P.d)]     # sum_j V_j s^g d_k W_j
    data = {}
    for j in nb:
        r = [a - b for a, b in zip(X, P.x[j])]
        s = [c / P.h for c in r]
        wj = W(r, P.h, *kern)
        gj = gradW(r, P.h, *kern) if with_derivative else None
        pj = _basis(s, alphas, one)
        dpj = [_basis_d(s, alphas, k, one, P.h) for k in range(P.d)] \
            if with_derivative else None
        data[j] = (pj, dpj, wj, gj)
        for g in gammas:
            sg = P.v[j] * _mono(s, g, one)
            mom[g] = mom[g] + sg * wj
            if with_derivative:
                for k in range(P.d):
                    gmom[k][g] = gmom[k][g] + sg * gj[k]

    def add(a, b):
        return tuple(u + v for u, v in zip(a, b))

    def dmom(k, g):
        if g[k] == 0:
            return gmom[k][g]
        lower = tuple(c - (m == k) for m, c in enumerate(g))
        return g[k] * mom[lower] / P.h + gmom[k][g]

    mat = [[mom[add(a, b)] for b in alphas] for a in alphas]
    dmat = [[[dmom(k, add(a, b)) for b in alphas] for a in alphas]
            for k in range(P.d)] if with_derivative else None
    return mat, dmat, data


def rk_corrected_kernel(P, X, nb, p, kern):
    """The values W~_j(X) = P(0)^T M(X)^-1 P(s_j) W(X - x_j) for j in nb (a dict), at a
    field point X of any number type (complex for a complex step)."""
    alphas = monomials(p, P.d)
    mat, _, data = rk_moment_matrix(P, X, nb, alphas, kern, with_derivative=False)
    e0 = [P.one + 0 * X[0]] + [0 * X[0]] * (len(alphas) - 1)
    c = solve(mat, [e0])[0]                 # M symmetric: P(0)^T M^-1 = (M^-1 P(0))^T
    return {j: sum(ca * pa for ca, pa in zip(c, data[j][0])) * data[j][2] for j in nb}


def rk_corrected_gradient(P, i, nb, p, kern, drop_dm=False):
    """grad W~_j(x) at x = x_i for j in nb (a dict of length-d lists), by the product
    rule on W~_j = c(x)^T P(s_j) W_j, c = M^-1 P(0):

        d_k W~_j = (d_k c)^T P_j W_j + c^T (d_k P_j) W_j + c^T P_j d_k W_j,
        d_k c = -M^-1 (d_k M) c.

    ``drop_dm=True`` sets d_k c = 0 (the derivative of M dropped): negative controls only.
    """
    alphas = monomials(p, P.d)
    X = P.x[i]
    mat, dmat, data = rk_moment_matrix(P, X, nb, alphas, kern, with_derivative=True)
    nbasis = len(alphas)
    e0 = [P.one] + [0 * P.one] * (nbasis - 1)
    c = solve(mat, [e0])[0]
    rhs = [[-sum(dmat[k][a][b] * c[b] for b in range(nbasis)) for a in range(nbasis)]
           for k in range(P.d)]
    dc = solve(mat, rhs) if not drop_dm else [[0 * P.one] * nbasis] * P.d
    out = {}
    for j in nb:
        pj, dpj, wj, gj = data[j]
        cp = sum(ca * pa for ca, pa in zip(c, pj))
        out[j] = [sum(dca * pa for dca, pa in zip(dc[k], pj)) * wj
                  + sum(ca * dpa for ca, dpa in zip(c, dpj[k])) * wj
                  + cp * gj[k] for k in range(P.d)]
    return out


def _rk(P, i, nb, p, kern, drop_dm=False):
    g = rk_corrected_gradient(P, i, nb, p, kern, drop_dm)
    return [[sum(P.v[j] * P.f[j][c] * g[j][k] for j in nb) for k in range(P.d)]
            for c in range(P.m)]


def ig_system(P, i, nb, p, kern):
    """The rk_p_ig least-squares system at x_i: M = sum_j V_j W_ij P(t_j) P(t_j)^T and
    b_c = sum_j V_j W_ij P(t_j) f_jc, t_j = (x_j - x_i) / h."""
    alphas = monomials(p, P.d)
    nbasis = len(alphas)
    mat = [[0 * P.one] * nbasis for _ in range(nbasis)]
    rhs = [[0 * P.one] * nbasis for _ in range(P.m)]
    for j in nb:
        t = [-c / P.h for c in P.offset(i, j)]
        pt = _basis(t, alphas, P.one)
        wv = P.v[j] * W(P.offset(i, j), P.h, *kern)
        for a in range(nbasis):
            mat[a] = [mat[a][b] + wv * pt[a] * pt[b] for b in range(nbasis)]
        for c in range(P.m):
            rhs[c] = [rhs[c][a] + wv * pt[a] * P.f[j][c] for a in range(nbasis)]
    return mat, rhs


def _rk_ig(P, i, nb, p, kern):
    """grad_k f_i = a_(e_k) / h with M a = b (``ig_system``); e_k is basis entry 1 + k."""
    mat, rhs = ig_system(P, i, nb, p, kern)
    coef = solve(mat, rhs)
    return [[coef[c][1 + k] / P.h for k in range(P.d)] for c in range(P.m)]


def order(method) -> int:
    """Polynomial order p of rk_p / rk_p_ig."""
    return int(method[2:].split("_")[0])


def min_neighbours(method, d) -> int:
    """Fewest neighbours (self included) with which the method's system can be
    non-singular: 1 for sph, sph_diff; d + 1 for kgc, cgck (the self term adds nothing to
    the d x d matrix, so d others are needed); C(p + d, d) for rk_p and rk_p_ig (the
    moment matrix is a sum of n rank-one terms).  Fewer always means rank-deficient."""
    if method in ("sph", "sph_diff"):
        return 1
    if method in ("kgc", "cgck"):
        return d + 1
    return math.comb(order(method) + d, d)


def _check_method(method):
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; known: {', '.join(METHODS)}")


def _one_particle(method, P, i, nb, kern, drop_dm):
    if method in ("sph", "sph_diff"):
        return _sph(P, i, nb, kern, diff=method == "sph_diff")
    if method == "kgc":
        return _kgc(P, i, nb, kern)
    if method == "cgck":
        return _cgck(P, i, nb, kern)
    if method.endswith("_ig"):
        return _rk_ig(P, i, nb, order(method), kern)
    return _rk(P, i, nb, order(method), kern, drop_dm)


def gradient(method, x, vol, f, h, kernel="cubic_spline", kappa=None, mp=False,
             raw=False, drop_dm=False):
    """grad f at every particle by ``method``, slowly (docs/conventions.md, 11.6).

    x (N, d) or (N,) (then d = 1), vol (N,), f (N,), (N, m) or a callable (see
    ``Particles``), h > 0.  Neighbours: ``neighbours(x, kappa' h)``.  Returns an (N, d)
    float64 array, or (N, m, d) if f has components; NaN at a particle with fewer than
    ``min_neighbours`` neighbours or an exactly zero pivot (``singular`` decides
    singularity properly).  ``mp=True``: every sum and solve in mpmath at DPS = 40
    digits; the result is rounded to float64 unless ``raw``, then it is an object array
    of mpf (compare it inside ``mpmath.workdps(DPS)``).  ``drop_dm``: rk_p without the
    derivative of M, for negative controls only.
    """
    _check_method(method)
    with mpmath.workdps(DPS):
        P = Particles(x, vol, f, h, exact=mp)
        kern = (kernel, kappa)
        nbs = neighbours(P.xf, support_radius(kernel, h, kappa))
        need = min_neighbours(method, P.d)
        out = np.empty((P.n, P.m, P.d), dtype=object if (mp and raw) else np.float64)
        for i, nb in enumerate(nbs):
            nb = [int(j) for j in nb]
            try:
                if len(nb) < need:
                    raise SingularSystem("too few neighbours")
                g = _one_particle(method, P, i, nb, kern, drop_dm)
            except SingularSystem:
                g = [[mpmath.nan if mp else math.nan] * P.d] * P.m
            for c in range(P.m):
                for k in range(P.d):
                    out[i, c, k] = g[c][k] if (mp and raw) else float(g[c][k])
    return out if P.vector else out[:, 0, :]


# ----------------------------------------------------------------- singular systems


# Rank tolerance for ``singular``, relative to the largest singular value.  Why 1e-25:
# the matrices are assembled in 40-digit arithmetic from float64 data, which converts
# exactly, so an exactly singular matrix comes out with sigma_min / sigma_max of the
# order of its rounding errors, a few units of 1e-40 (measured 1e-41..1e-43 on the
# singular cases of tests/test_reference_nd.py; a backward-stable SVD keeps it there).
# A non-singular matrix with sigma_min / sigma_max < 1e-25 is possible only for
# configurations degenerate far below float64's resolution (condition number > 1e25 >
# 1 / eps^1.5), where any float64 engine must flag the particle anyway (sphconv's
# limit is 1e12).  So "singular" means singular in exact arithmetic, or so close to it
# that the difference cannot matter to a float64 code; the 15 orders of magnitude on
# either side make the answer insensitive to the exact choice.
RANK_TOL = mpmath.mpf(10) ** -25


def system_matrix(method, P, i, nb, kern):
    """The matrix the method inverts at particle i, or None for sph, sph_diff (nothing
    to invert): kgc's M_i and cgck's A_i (d x d, rows from the gradient, columns from
    x_j - x_i), rk_p's M(x_i), rk_p_ig's M."""
    if method in ("sph", "sph_diff"):
        return None
    if method == "kgc":
        return _correction_matrix(P, i, nb, {j: gradW(P.offset(i, j), P.h, *kern)
                                             for j in nb})
    if method == "cgck":
        return _correction_matrix(P, i, nb, shepard_gradients(P, i, nb, kern))
    if method.endswith("_ig"):
        return ig_system(P, i, nb, order(method), kern)[0]
    alphas = monomials(order(method), P.d)
    return rk_moment_matrix(P, P.x[i], nb, alphas, kern, with_derivative=False)[0]


def singular(method, x, vol, h, kernel="cubic_spline", kappa=None, return_cond=False):
    """Per particle, whether the method's system is singular in exact arithmetic: fewer
    neighbours than ``min_neighbours`` or sigma_min <= RANK_TOL * sigma_max of the
    matrix it inverts (``system_matrix``), both decided in mpmath at DPS digits.  sph,
    sph_diff and rk0 (M = sum_j V_j W_ij >= V_i W(0) > 0) are never singular.

    Returns a bool array, and with ``return_cond`` also sigma_max / sigma_min (the
    2-norm condition number in 40 digits, inf for sigma_min = 0, NaN for sph and
    sph_diff) as float64: for an exactly singular matrix it comes out above 1e35.
    """
    _check_method(method)
    with mpmath.workdps(DPS):
        P = Particles(x, vol, np.zeros(len(vol)), h, exact=True)
        kern = (kernel, kappa)
        nbs = neighbours(P.xf, support_radius(kernel, h, kappa))
        need = min_neighbours(method, P.d)
        sing = np.zeros(P.n, dtype=bool)
        cond = np.full(P.n, np.nan)
        for i, nb in enumerate(nbs):
            nb = [int(j) for j in nb]
            if method in ("sph", "sph_diff"):
                continue
            mat = system_matrix(method, P, i, nb, kern)
            sv = mpmath.svd_r(mpmath.matrix(mat), compute_uv=False)
            smax, smin = max(sv), min(sv)
            sing[i] = len(nb) < need or smin <= RANK_TOL * smax
            cond[i] = float(smax / smin) if smin > 0 else math.inf
    return (sing, cond) if return_cond else sing


def condition_numbers(method, x, vol, h, kernel="cubic_spline", kappa=None):
    """2-norm condition number of ``system_matrix`` per particle, in float64 (NaN for
    sph and sph_diff, inf where numpy finds it singular); for round-off bounds."""
    _check_method(method)
    P = Particles(x, vol, np.zeros(len(vol)), h, exact=False)
    kern = (kernel, kappa)
    nbs = neighbours(P.xf, support_radius(kernel, h, kappa))
    cond = np.full(P.n, np.nan)
    if method in ("sph", "sph_diff"):
        return cond
    for i, nb in enumerate(nbs):
        mat = np.array(system_matrix(method, P, i, [int(j) for j in nb], kern))
        cond[i] = np.linalg.cond(mat)
    return cond


def roundoff_bound(method, x, vol, f, h, kernel="cubic_spline", kappa=None):
    """Per-particle float64 round-off scale n_i max(cond_i, 1) eps max_{j in N(i)} |f_j| / h.

    Why this shape (as tests/reference.py's 1D ``roundoff_bound``): the gradient is 1/h
    times a sum over the n_i neighbours of f_j times O(1) weights, so summation adds
    about n_i eps max|f_j| / h, and the solve amplifies the perturbation of its small
    system by at most its condition number (``condition_numbers``; 1 where nothing is
    inverted).  f: (N,) or (N, m) float64; the bound is per particle (max over
    components).  Tests multiply it by a factor measured on their own cases."""
    xf = _as_points(x)
    fa = np.abs(np.asarray(f, dtype=np.float64)).reshape(xf.shape[0], -1).max(axis=1)
    nbs = neighbours(xf, support_radius(kernel, h, kappa))
    fmax = np.array([fa[nb].max() for nb in nbs])
    nn = np.array([len(nb) for nb in nbs])
    cond = condition_numbers(method, xf, vol, h, kernel, kappa)
    c = np.where(np.isnan(cond), 1.0, cond)
    eps = np.finfo(np.float64).eps
    return nn * np.maximum(c, 1.0) * eps * np.maximum(fmax, 1e-300) / h
