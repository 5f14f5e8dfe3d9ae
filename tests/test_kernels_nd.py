"""sphconv's kernels in d = 1, 2, 3 (``get_kernel(name).for_dim(d)``) against the
d-dimensional reference (tests/reference_nd.py, written from the conventions of
docs/conventions.md, section 11, without
sphconv) and against mathematics: each kernel integrates to one in its dimension (with
and without a kappa override), its values equal the reference's, its gradient is the
derivative of its values (central differences of ``value_nd``, complex steps of the
reference W), d = 1 is the 1D kernel itself, and a dimension outside 1..3 is refused.

Interface under test: ``Kernel.for_dim(d)`` returns a ``Kernel`` whose ``w``, ``dw``
(jitted shape functions with ``.py_func``), ``kappa``, ``sigma`` (sigma_d) and ``dim``
are for dimension d, with ``value_nd(r_vec, h, kappa=None)`` (W) and
``gradient_nd(r_vec, h, kappa=None)`` (grad W with respect to the first particle,
length d).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import reference_nd as R
from sphconv.kernels import KERNELS, get_kernel

EPS = np.finfo(np.float64).eps
DIMS = (1, 2, 3)
NAMES = list(R.KERNELS)
# Largest sum of |terms| in w and dw, the scale of their rounding errors: 1 for all but
# the quintic, whose three terms cancel (3^5 + 6 2^5 + 15 = 450 in w,
# 5 (3^4 + 6 2^4 + 15) = 960 in dw).
TERM_SCALE = {"quintic_spline": 960.0}


def _kernel(name, d):
    return get_kernel(name).for_dim(d)


def _surface(d, r):
    """|S^(d-1)| r^(d-1): 2, 2 pi r, 4 pi r^2."""
    return {1: 2.0, 2: 2.0 * math.pi * r, 3: 4.0 * math.pi * r * r}[d]


def test_every_registered_kernel_has_a_reference():
    assert set(KERNELS) == set(R.KERNELS)


# ------------------------------------------------------------------ normalisation


@pytest.mark.parametrize("d", DIMS)
@pytest.mark.parametrize("name", NAMES)
def test_integrates_to_one(name, d):
    """int W d^d r = int_0^R W(r e_1) |S^(d-1)| r^(d-1) dr = 1, by 40-point
    Gauss-Legendre on each polynomial piece (breakpoints of the natural kernel, scaled
    with the support).  Each piece is a polynomial of degree <= 13 there (C6 times r^2),
    integrated exactly by 40 points (exact to degree 79); the Gaussian's one piece is
    entire, where the 40-point rule's error is far below 1e-20.  What remains is
    rounding: ~80 terms of size <= 1 with 1-ulp nodes and weights, < 1e-14; tolerance
    1e-13.  Checked for the natural support (the shape functions and sigma_d, through
    w directly and through value_nd) and for two kappa overrides (value_nd: the s^d
    factor)."""
    k = _kernel(name, d)
    assert k.dim == d
    nodes, weights = np.polynomial.legendre.leggauss(40)
    knots = [0.0] + [float(b) for b in R.breakpoints(name)]

    def quad(fun, scale):
        total = 0.0
        for a, b in zip(knots[:-1], knots[1:]):
            a, b = a * scale, b * scale
            r = 0.5 * (b - a) * nodes + 0.5 * (a + b)
            total += 0.5 * (b - a) * sum(wt * fun(rv) for wt, rv in zip(weights, r))
        return total

    via_w = quad(lambda q: k.sigma * k.w(q) * _surface(d, q), 1.0)
    assert abs(via_w - 1.0) < 1e-13, via_w
    h = 0.37
    for kappa in (None, 2.5, 3.75):
        stretch = (k.kappa if kappa is None else kappa) / k.kappa
        total = quad(lambda r: k.value_nd([r] + [0.0] * (d - 1), h, kappa) * _surface(d, r),
                     stretch * h)
        assert abs(total - 1.0) < 1e-13, (kappa, total)


def test_integration_check_can_fail():
    # Negative control: the 1D sigma with the 2D measure (what a missing for_dim would
    # give) is off by far more than the tolerance.
    k1 = get_kernel("cubic_spline")
    nodes, weights = np.polynomial.legendre.leggauss(40)
    total = 0.0
    for a, b in ((0.0, 1.0), (1.0, 2.0)):
        r = 0.5 * (b - a) * nodes + 0.5 * (a + b)
        total += 0.5 * (b - a) * sum(wt * k1.sigma * k1.w(q) * _surface(2, q)
                                     for wt, q in zip(weights, r))
    assert abs(total - 1.0) > 0.1


# ------------------------------------------------------------------ against the reference


@pytest.mark.parametrize("d", DIMS)
@pytest.mark.parametrize("name", NAMES)
def test_shape_and_constants_equal_the_reference(name, d):
    # The same functions written twice (different evaluation orders): 8 ulps of the
    # largest term summed; sigma_d to 4 ulps (each side rounds a few operations); kappa
    # exactly.  Past the support both are exactly zero.
    k = _kernel(name, d)
    scale = TERM_SCALE.get(name, 1.0)
    assert k.name == name and k.kappa == R.natural_kappa(name)
    assert k.sigma == pytest.approx(R.sigma(name, d), rel=4 * EPS, abs=0)
    for q in np.linspace(0.0, k.kappa + 0.5, 97):
        q = float(q)
        for fun, ref in ((k.w, R.kernel_w), (k.dw, R.kernel_dw)):
            a, b = fun(q), ref(name, q, d)
            assert abs(a - b) <= 8 * EPS * max(scale, abs(b)), (fun, q, a, b)
            assert getattr(fun, "py_func", fun)(q) == pytest.approx(a, rel=8 * EPS, abs=8 * EPS * scale)
            if q >= k.kappa:
                assert a == 0.0


def test_wendland_takes_its_d2_form_from_dimension_two():
    for name in ("wendland_c2", "wendland_c4", "wendland_c6"):
        one, two, three = (_kernel(name, d) for d in DIMS)
        assert two.w(0.7) != pytest.approx(one.w(0.7), rel=1e-3)
        assert two.w(0.7) == three.w(0.7) and two.dw(1.3) == three.dw(1.3)


def _seed(name, d, kappa, salt):
    """A fixed seed per case (Python's str hash changes between processes)."""
    return [NAMES.index(name), d, 0 if kappa is None else int(round(kappa * 10)), salt]


def _offsets(d, radius, rng, n=12):
    """Random offsets inside the support (|r| / radius in [0.02, 0.98]), one at the
    radius (up to rounding) and one at 1.3 times it."""
    out = []
    for _ in range(n):
        r = rng.normal(size=d)
        out.append(r / np.linalg.norm(r) * rng.uniform(0.02, 0.98) * radius)
    for f in (1.0, 1.3):
        r = rng.normal(size=d)
        out.append(r / np.linalg.norm(r) * radius * f)
    return out


@pytest.mark.parametrize("kappa", [None, 2.6, 3.3])
@pytest.mark.parametrize("d", DIMS)
@pytest.mark.parametrize("name", NAMES)
def test_value_nd_equals_reference_W(name, d, kappa):
    # Same formula, different operation order: 16 ulps of norm / h^d times the term
    # scale (sigma s^d and h^d each a few roundings, then the shape's own).
    k = _kernel(name, d)
    rng = np.random.default_rng(_seed(name, d, kappa, 0))
    h = 0.23
    radius = R.support_radius(name, h, kappa)
    norm = R.scaling(name, d, kappa)[1] / h ** d
    for r in _offsets(d, radius, rng):
        a, b = k.value_nd(list(r), h, kappa), R.W(list(r), h, name, kappa)
        assert abs(a - b) <= 16 * EPS * norm * TERM_SCALE.get(name, 1.0), (r, a, b)
        if np.linalg.norm(r) >= 1.2 * radius:   # at the radius itself rounding may leave
            assert a == 0.0                    # q a hair below kappa (W ~ 1e-60, fine)


@pytest.mark.parametrize("kappa", [None, 2.6])
@pytest.mark.parametrize("d", DIMS)
@pytest.mark.parametrize("name", NAMES)
def test_gradient_nd_is_the_derivative(name, d, kappa):
    """gradient_nd against

    * a complex step of the reference W (cmath, step 1e-20 h: exact to rounding, no
      cancellation): 16 ulps of the gradient scale sigma s^(d+1) / h^(d+1) times the
      term scale;
    * a central difference of value_nd itself, step delta = 1e-5 h: truncation
      (delta/h)^2 |w'''| / 6 <= 1e-10 * 3000 / 6 (the quintic's |w'''| is below
      5 4 3 (3^2 + 6 2^2 + 15) = 2880; the others' below 100) plus rounding
      eps |W| h / delta ~ 1e-11 * 66: at most ~6e-8 of the scale; tolerance 2e-7.
    At r = 0 the gradient is exactly zero."""
    k = _kernel(name, d)
    rng = np.random.default_rng(_seed(name, d, kappa, 1))
    h = 0.31
    radius = R.support_radius(name, h, kappa)
    s, norm = R.scaling(name, d, kappa)
    gscale = norm * s / h ** (d + 1)
    tscale = TERM_SCALE.get(name, 1.0)
    step_cs, step_fd = 1e-20 * h, 1e-5 * h
    offsets = _offsets(d, radius, rng)
    # Not the one at the radius: the Gaussian's w' jumps there by 6 e^-9 (W is
    # continuous, W' is not), so a difference straddling it, or a q rounded to either
    # side, differs by ~1e-4 of the scale; that is the kernel, not an error.
    for r in offsets[:-2] + offsets[-1:]:
        g = k.gradient_nd(list(r), h, kappa)
        assert len(g) == d
        for m in range(d):
            z = [complex(c) for c in r]
            z[m] += 1j * step_cs
            cs = R.W(z, h, name, kappa).imag / step_cs
            assert abs(g[m] - cs) <= 16 * EPS * gscale * tscale, (r, m, g[m], cs)
            up, down = list(r), list(r)
            up[m] += step_fd
            down[m] -= step_fd
            fd = (k.value_nd(up, h, kappa) - k.value_nd(down, h, kappa)) / (2 * step_fd)
            assert abs(g[m] - fd) <= 2e-7 * gscale, (r, m, g[m], fd)
    assert list(k.gradient_nd([0.0] * d, h, kappa)) == [0.0] * d


def test_gradient_check_can_fail():
    # Negative control: the gradient with the wrong power of h (the 1D 1/h^2 in 3D) is
    # caught by the complex-step comparison's tolerance by orders of magnitude.
    k = _kernel("cubic_spline", 3)
    h, r = 0.31, [0.1, -0.2, 0.15]
    g = k.gradient_nd(r, h)
    wrong = [c * h ** 2 for c in g]
    z = [complex(c) for c in r]
    z[0] += 1e-20j * h
    cs = R.W(z, h, "cubic_spline").imag / (1e-20 * h)
    assert abs(g[0] - cs) <= 16 * EPS * k.sigma / h ** 4
    assert abs(wrong[0] - cs) > 1e6 * 16 * EPS * k.sigma / h ** 4


# ------------------------------------------------------------------ d = 1 and bad d


@pytest.mark.parametrize("name", NAMES)
def test_for_dim_1_is_the_1d_kernel(name):
    base = get_kernel(name)
    k1 = base.for_dim(1)
    assert k1.dim == 1 and base.dim == 1
    assert k1.w is base.w and k1.dw is base.dw
    assert k1.sigma == base.sigma and k1.kappa == base.kappa and k1.name == base.name
    assert k1.index == base.index
    for r in (-0.41, -0.05, 0.0, 0.13, 0.52, 0.9):
        for kappa in (None, 2.7):
            assert k1.value_nd([r], 0.3, kappa) == pytest.approx(base.value(r, 0.3, kappa),
                                                                rel=4 * EPS, abs=0)
            assert k1.gradient_nd([r], 0.3, kappa)[0] == pytest.approx(
                base.derivative(r, 0.3, kappa), rel=4 * EPS, abs=0)
    # and the 1D scaling is unchanged: (s, sigma * s) exactly
    assert base.scaled(2.7) == (base.kappa / 2.7, base.sigma * (base.kappa / 2.7))


@pytest.mark.parametrize("d", [0, 4])
def test_for_dim_outside_1_to_3_raises(d):
    with pytest.raises(ValueError) as err:
        get_kernel("cubic_spline").for_dim(d)
    msg = str(err.value)
    assert all(str(a) in msg for a in DIMS), msg
