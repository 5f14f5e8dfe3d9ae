"""Smoothing kernels (sphconv.kernels) in 1D: normalisation, derivative, support, continuity.

Every entry of sphconv.KERNELS is checked; a kernel added to the registry without an
entry in tests/reference.py (its textbook formula, breakpoints and support) makes
``test_every_kernel_has_a_reference`` fail instead of being skipped silently.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import reference as ref
import sphconv
from sphconv.kernels.index import pair_table
from sphconv.kernels.shapes import SHAPES

EPS = np.finfo(np.float64).eps
NAMES = list(sphconv.KERNELS)


def _pieces(name, kappa_new=None):
    """Intervals [lo, hi] in r/h on which the (possibly stretched) kernel is smooth."""
    kern = sphconv.KERNELS[name]
    stretch = 1.0 if kappa_new is None else kappa_new / kern.kappa
    ends = [0.0] + [b * stretch for b in ref.breakpoints(name)]
    return list(zip(ends[:-1], ends[1:]))


def _gauss_legendre(fun, lo, hi, n):
    t, wts = np.polynomial.legendre.leggauss(n)
    r = 0.5 * (hi - lo) * t + 0.5 * (hi + lo)
    return 0.5 * (hi - lo) * sum(wt * fun(float(ri)) for ri, wt in zip(r, wts))


def _integral(name, h, kappa_new=None, n=24):
    """int_{-kappa h}^{kappa h} W(r, h) dr = 2 int_0^{kappa h} W, piece by piece."""
    kern = sphconv.KERNELS[name]
    return 2.0 * sum(_gauss_legendre(lambda r: kern.value(r, h, kappa_new), lo * h, hi * h, n)
                     for lo, hi in _pieces(name, kappa_new))


def test_every_kernel_has_a_reference():
    assert NAMES, "the kernel registry is empty"
    for name, kern in sphconv.KERNELS.items():
        assert name in ref.KERNEL_TABLE, f"tests/reference.py has no formula for {name!r}"
        assert kern.kappa == ref.natural_kappa(name)
        assert kern.name == name


def _table(kid, x, h, qscale, c0, c1, kmax, with_w):
    """Run pair_table into fresh arrays (Wt pre-filled with a sentinel)."""
    ncol = c1 - c0
    S = np.full((kmax + 1) * ncol, np.nan)
    Wt = np.full((kmax + 1) * ncol, -7.0)
    Dt = np.full((kmax + 1) * ncol, np.nan)
    pair_table(kid, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w)
    return S, Wt, Dt


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("stretch", [None, 1.7])
def test_pair_table_evaluates_this_kernel(name, stretch):
    # pair_table is what every gradient routine calls: for the registry index of each
    # kernel it must give exactly (bit for bit) the kernel's own w and dw at
    # q = |x_b - x_(b+k)| / h * qscale, for every pair it covers, so a kernel registered
    # without its dispatch branch (or with another kernel's) fails here.  Positions are
    # spread so that q runs from 0 past the support end.
    kern = sphconv.KERNELS[name]
    qscale = 1.0 if stretch is None else kern.scaled(kern.kappa * stretch)[0]
    h = 0.3
    x = np.sort(np.random.default_rng(1).uniform(0.0, 5.0 * kern.kappa * h / qscale, 40))
    c0, c1, kmax = 3, 30, 9
    S, Wt, Dt = _table(kern.index, x, h, qscale, c0, c1, kmax, True)
    ncol = c1 - c0
    n_support = 0
    for k in range(kmax + 1):
        for b in range(c0, c1):
            e = k * ncol + (b - c0)
            s = (x[b] - x[b + k]) / h
            q = abs(s) * qscale
            assert S[e] == s and Wt[e] == kern.w(q) and Dt[e] == kern.dw(q), (k, b)
            n_support += q < kern.kappa
    assert 0 < n_support < (kmax + 1) * ncol  # inside and outside the support both seen
    # with_w=False fills S and Dt the same and leaves Wt alone.
    S2, Wt2, Dt2 = _table(kern.index, x, h, qscale, c0, c1, kmax, False)
    assert np.array_equal(S2, S) and np.array_equal(Dt2, Dt) and np.all(Wt2 == -7.0)


def test_pair_table_stops_at_the_last_particle():
    # Pairs (b, b + k) with b + k past the end are not written (the rows keep their
    # sentinel), and row 0 is each particle with itself: s = +0, w(0), dw(0).
    kern = sphconv.KERNELS["cubic_spline"]
    x = np.linspace(0.0, 1.0, 8)
    S, Wt, Dt = _table(kern.index, x, 0.2, 1.0, 4, 8, 3, True)
    ncol = 4
    assert np.all(S[:ncol] == 0.0) and not np.any(np.signbit(S[:ncol]))
    assert np.all(Wt[:ncol] == kern.w(0.0)) and np.all(Dt[:ncol] == kern.dw(0.0))
    for k in range(1, 4):
        for b in range(4, 8):
            e = k * ncol + (b - 4)
            assert np.isnan(S[e]) == (b + k >= x.size), (k, b)


def test_unknown_kernel_index_raises():
    # One past the table of shapes (every kernel index, all dimensions) and a negative
    # index must raise, not fall back to some kernel's values, in the dispatch of
    # pair_table.
    x = np.linspace(0.0, 1.0, 5)
    for kid in (len(SHAPES), -1):
        with pytest.raises(ValueError, match="unknown kernel index"):
            _table(kid, x, 0.5, 1.0, 0, 5, 2, True)


def test_registry_indices_are_positions():
    assert [k.index for k in sphconv.KERNELS.values()] == list(range(len(sphconv.KERNELS)))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("h", [1.0, 0.37])
def test_integrates_to_one(name, h):
    # 24-point Gauss-Legendre per piece is exact for polynomials of degree <= 47 (every
    # spline and Wendland piece is degree <= 10), so what is left is summation round-off,
    # about (number of nodes) * eps ~ 1e-14.  The Gaussian piece is entire on [0, 3]; 24
    # nodes already converge to round-off, which the 48-node run confirms.
    total = _integral(name, h)
    assert abs(total - 1.0) < 1e-13, total
    if name not in ref.POLYNOMIAL_KERNELS:
        assert abs(_integral(name, h, n=48) - total) < 1e-14


@pytest.mark.parametrize("name", NAMES)
def test_sigma_matches_the_exact_normalisation(name):
    # Exact values from Beta integrals (see reference.py); 4 eps covers the rounding of a
    # ratio of small integers, or of the erf/exp expression for the Gaussian.
    exact = ref.sigma(name, exact=True)
    assert abs(sphconv.KERNELS[name].sigma - float(exact)) <= 4 * EPS * float(exact)


@pytest.mark.parametrize("name", NAMES)
def test_shape_matches_textbook_formula(name):
    # sphconv writes the polynomials in a different (factored / Horner) form than the
    # textbook truncated powers of reference.py; the two agree to round-off, a few eps
    # times the largest term: the quintic's terms reach 3^5 = 243 in w and 5 * 6 * 2^4 =
    # 480 in dw, the others' stay below 4.  Measured: quintic 260 eps (w) and 640 eps
    # (dw), the others <= 5 eps; the bounds 16 eps * scale (* 5 for dw) leave >= 10x.
    kern = sphconv.KERNELS[name]
    scale = 243.0 if name == "quintic_spline" else 4.0
    qs = np.concatenate([np.linspace(0.0, kern.kappa * 1.05, 211), ref.breakpoints(name)])
    for q in qs:
        assert abs(kern.w(q) - ref.shape(name, float(q))) <= 16 * EPS * scale, q
        assert abs(kern.dw(q) - ref.shape_d(name, float(q))) <= 16 * EPS * 5 * scale, q


@pytest.mark.parametrize("name", NAMES)
def test_nonnegative_and_peaked_at_zero(name):
    kern = sphconv.KERNELS[name]
    qs = np.linspace(0.0, kern.kappa, 401)
    vals = np.array([kern.w(q) for q in qs])
    assert np.all(vals >= 0.0)
    assert vals[0] == vals.max() > 0.0


# 8th-order central difference: weights for f(q + k d), k = 1..4 (antisymmetric).
_FD8 = (4.0 / 5.0, -1.0 / 5.0, 4.0 / 105.0, -1.0 / 280.0)


def _fd8(fun, q, d):
    return sum(c * (fun(q + k * d) - fun(q - k * d)) for k, c in zip((1, 2, 3, 4), _FD8)) / d


@pytest.mark.parametrize("name", NAMES)
def test_derivative_matches_finite_difference(name):
    # Step d = 1e-3: the stencil is exact for polynomials of degree <= 8 and its truncation
    # error d^8 |w^(9)| / 630 is < 1e-20 for every kernel here (degree-10 Wendland C6
    # included, whose coefficients are O(100)), so the error is round-off, about
    # eps * (largest term of w) / d * (sum of |weights| = 2.1): ~5e-13 * max|w| for most
    # kernels, ~2e-12 * max|w| for the quintic (terms up to 3^5 = 243 against max|w| =
    # 66); measured here at most 1.6e-12 * max|w|.  Tolerance 1e-11 * max|w| leaves a
    # margin of 6x or more.  Points within 5 d of a breakpoint are skipped (the stencil
    # would straddle two pieces).
    kern = sphconv.KERNELS[name]
    d = 1e-3
    wmax = kern.w(0.0)
    bps = (0.0,) + ref.breakpoints(name)
    qs = [q for q in np.linspace(0.0, kern.kappa * 1.2, 241)
          if min(abs(q - b) for b in bps) > 5 * d]
    assert len(qs) > 150
    for q in qs:
        assert abs(kern.dw(q) - _fd8(kern.w, q, d)) <= 1e-11 * wmax, q


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("kappa_new", [None, 1.5, 3.7])
def test_dW_dr_matches_finite_difference_in_r(name, kappa_new):
    # Kernel.derivative is dW/dr with the sign of r and the stretch s = kappa/kappa_new;
    # same stencil and error budget as above, now in r with step 1e-3 h, relative to
    # max|W| / h.
    kern = sphconv.KERNELS[name]
    h = 0.3
    d = 1e-3 * h
    wmax = kern.value(0.0, h, kappa_new)
    bps = [b * h for lo_hi in _pieces(name, kappa_new) for b in lo_hi]
    rmax = (kern.kappa if kappa_new is None else kappa_new) * h
    rs = [r for r in np.linspace(-1.1 * rmax, 1.1 * rmax, 203)
          if min(abs(abs(r) - b) for b in bps) > 5 * d]
    assert len(rs) > 150
    for r in rs:
        fd = _fd8(lambda t: kern.value(t, h, kappa_new), r, d)
        assert abs(kern.derivative(r, h, kappa_new) - fd) <= 1e-11 * wmax / h, r


@pytest.mark.parametrize("name", NAMES)
def test_zero_at_and_beyond_support(name):
    kern = sphconv.KERNELS[name]
    k = kern.kappa
    for q in (k, math.nextafter(k, math.inf), k * (1 + 1e-9), k + 1e-3, 1.5 * k, 10 * k,
              1e300, math.inf):
        assert kern.w(q) == 0.0, q
        assert kern.dw(q) == 0.0, q
    # ... and strictly positive just inside, so the support is not shorter than kappa.
    assert kern.w(k * (1 - 1e-4)) > 0.0


@pytest.mark.parametrize("name", NAMES)
def test_continuity_at_breakpoints(name):
    # |w(b - delta) - w(b + delta)| <= 2 delta max|w'| for a continuous w, plus round-off
    # of the two evaluations (4 eps max|w|).  delta = 1e-10 b, so a jump of 1e-8 max|w|
    # would already fail.  The last breakpoint is the cut: w must go to zero there.  The
    # B-splines are C2 (cubic) and C4 (quintic), so dw is continuous at their interior
    # breakpoints too (same bound with max|w''| <= 25 max|w|); the Gaussian's dw is not
    # (cut at q = 3 and shifted only in value), which the contract allows.
    kern = sphconv.KERNELS[name]
    qs = np.linspace(0.0, kern.kappa, 2001)
    wmax = max(abs(kern.w(q)) for q in qs)
    dmax = max(abs(kern.dw(q)) for q in qs)
    for b in ref.breakpoints(name):
        delta = 1e-10 * b
        jump = abs(kern.w(b - delta) - kern.w(b + delta))
        assert jump <= 2 * delta * dmax + 4 * EPS * wmax, (b, jump)
        if b < kern.kappa and name in ("cubic_spline", "quintic_spline"):
            djump = abs(kern.dw(b - delta) - kern.dw(b + delta))
            assert djump <= 2 * delta * 25 * wmax + 4 * EPS * dmax, (b, djump)
    assert abs(kern.w(kern.kappa * (1 - 1e-10))) <= 2e-10 * kern.kappa * dmax


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("kappa_new", [1.3, 2.5, 4.0])
def test_scaled_kappa_keeps_unit_integral_and_moves_support(name, kappa_new):
    kern = sphconv.KERNELS[name]
    s, norm = kern.scaled(kappa_new)
    # One division and one multiplication: a couple of roundings, 4 eps relative.
    assert s == pytest.approx(kern.kappa / kappa_new, rel=4 * EPS)
    assert norm == pytest.approx(kern.sigma * s, rel=4 * EPS)
    assert kern.scaled(None) == (1.0, kern.sigma)
    h = 0.7
    # Same quadrature argument as test_integrates_to_one.
    assert abs(_integral(name, h, kappa_new) - 1.0) < 1e-13
    support = kappa_new * h
    for r in (support * (1 + 1e-12), support * 1.01, 2 * support):
        assert kern.value(r, h, kappa_new) == 0.0
        assert kern.value(-r, h, kappa_new) == 0.0
        assert kern.derivative(r, h, kappa_new) == 0.0
    assert kern.value(support * (1 - 1e-4), h, kappa_new) > 0.0
    assert kern.value(-support * (1 - 1e-4), h, kappa_new) > 0.0


def test_unknown_kernel_suggests_close_name():
    with pytest.raises(ValueError, match="cubic_spline"):
        sphconv.get_kernel("cubic")
    with pytest.raises(ValueError, match="unknown kernel"):
        sphconv.get_kernel("no_such_kernel")
