"""The d-dimensional reference (tests/reference_nd.py) checked against mathematics.

Before sphconv's nD engine is compared with it, the reference must itself be right:
here its kernels integrate to one, its gradients are the derivatives of its values
(mpmath derivatives and complex steps), every method reproduces the gradients of every
monomial up to its degree at every particle (corners included) in 40-digit and in
float64 arithmetic, the checks fail where they should (negative controls), d = 1
agrees with the 1D reference (tests/reference.py) and with sphconv's 1D closed forms,
the rk methods are rotation invariant, and the singular detector finds the singular
systems.

Point sets are built here (not by sphconv.make_particles), all in the unit box:
``nodes`` (n + 1 per axis), ``hexagonal`` (the hex rule of docs/conventions.md, 11.4), ``jittered`` (face
particles moved only along their faces) and ``random``.

Tolerances:
* mpmath (40 digits): |error| <= 1e-30 * max(1, |grad|).  The data are exact (float64
  positions convert exactly, polynomial fields are evaluated in mpmath), so the only
  error is 40-digit round-off times the systems' condition numbers (<= 2e4 here) and the
  neighbour count (<= ~100): below 1e-34.  Measured: at most 9e-38 (rk3 in 2D); 1e-30
  is far below anything float64 could produce, so it checks the formulas alone.
* float64: |error| <= FACTOR * reference_nd.roundoff_bound (n_i cond_i eps max|f| / h,
  see its docstring).  Measured ratio error / bound on the cases below: at most 0.26.
"""
from __future__ import annotations

import itertools
import math

import mpmath
import numpy as np
import pytest

import reference as ref1
import reference_nd as R

DPS = R.DPS
MP_TOL = mpmath.mpf(10) ** -30
FACTOR = 4.0            # over the measured maximum ratio 0.26, with room for other seeds
EPS = np.finfo(np.float64).eps


# ------------------------------------------------------------------ point sets


def nodes(n, d, spacing=None):
    """Tensor lattice i / n, i = 0..n on every axis (or i * spacing); V = dx^d."""
    g = np.linspace(0.0, 1.0, n + 1) if spacing is None else np.arange(n + 1) * spacing
    dx = 1.0 / n if spacing is None else spacing
    x = np.array(list(itertools.product(g, repeat=d)), dtype=np.float64)
    return x, np.full(len(x), dx ** d), dx


def hexagonal(n):
    """Hex rows (docs/conventions.md, 11.4) y_j = j dy, dy = dx sqrt(3)/2; even rows x = i dx (i = 0..n),
    odd rows shifted by dx/2 with n particles; V = dx dy."""
    dx = 1.0 / n
    dy = dx * math.sqrt(3.0) / 2.0
    pts = []
    for j in range(int(math.floor(1.0 / dy)) + 1):
        xs = [i * dx for i in range(n + 1)] if j % 2 == 0 else [(i + 0.5) * dx
                                                               for i in range(n)]
        pts.extend((xv, j * dy) for xv in xs)
    x = np.array(pts)
    return x, np.full(len(x), dx * dy), dx


def jittered(n, d, seed=1, amp=0.3):
    """nodes moved by U(-amp, amp) dx per component, components on a face kept."""
    x, vol, dx = nodes(n, d)
    move = np.random.default_rng(seed).uniform(-amp, amp, x.shape) * dx
    on_face = (x == 0.0) | (x == 1.0)
    return np.where(on_face, x, x + move), vol, dx


def random_set(n, d, seed=1):
    """(n + 1)^d uniform points in the box, V = 1 / N, nominal dx = 1 / n."""
    N = (n + 1) ** d
    x = np.random.default_rng(seed).uniform(0.0, 1.0, (N, d))
    return x, np.full(N, 1.0 / N), 1.0 / n


LAYOUTS = {
    # name: (builder, eta); eta = h / dx, enough neighbours for rk2 at the corners
    "nodes1": (lambda: nodes(8, 1), 1.3),
    "random1": (lambda: random_set(10, 1, 4), 2.5),
    "nodes2": (lambda: nodes(5, 2), 1.3),
    "hex2": (lambda: hexagonal(5), 1.3),
    "jittered2": (lambda: jittered(5, 2), 1.5),
    "random2": (lambda: random_set(5, 2, 1), 2.0),
    "nodes3": (lambda: nodes(2, 3), 1.3),
    "jittered3": (lambda: jittered(2, 3, 2, 0.2), 1.5),
}
# rk3 needs C(3 + d, d) = 10 (2D) / 20 (3D) neighbours that no cubic vanishes on; at
# eta = 1.3 the lattice's edge particles see only three rows, which a cubic does vanish
# on (test_singular_detector_matches_where_rk3_fails), so rk3 runs at larger eta.
RK3_ETA = {"nodes1": 2.0, "random1": 3.0, "nodes2": 2.0, "hex2": 2.0, "jittered2": 2.0,
           "random2": 2.5, "nodes3": 2.0, "jittered3": 2.0}
# In 3D a cubic needs four planes of particles per axis: rk3 runs on the 4^3 sets (slow).
RK3_LAYOUTS = dict(LAYOUTS, nodes3=(lambda: nodes(3, 3), 2.0),
                   jittered3=(lambda: jittered(3, 3, 2, 0.2), 2.0))
# The float64 runs use 4^3 sets in 3D (the 40-digit ones 3^3, for time).
FLOAT_LAYOUTS = dict(LAYOUTS, nodes3=(lambda: nodes(3, 3), 1.3),
                     jittered3=(lambda: jittered(3, 3, 2, 0.3), 1.5))
FIXED = ("sph_diff", "rk0", "kgc", "cgck", "rk1", "rk2", "rk1_ig", "rk2_ig", "rk3")


def _case(name, method, layouts):
    build, eta = (RK3_LAYOUTS if method == "rk3" and name.endswith("3") else layouts)[name]
    x, vol, dx = build()
    if method == "rk3":
        eta = RK3_ETA[name]
    return x, vol, eta * dx


# ------------------------------------------------------------------ polynomial fields


def _mono_grad(p, alpha, one):
    """Exact gradient of x^alpha at p (a list), in the type of ``one``."""
    out = []
    for k, a in enumerate(alpha):
        if a == 0:
            out.append(0 * one)
        else:
            lower = tuple(c - (m == k) for m, c in enumerate(alpha))
            out.append(a * R._mono(p, lower, one))
    return out


def _fields(alphas):
    """f(p) = [p^alpha for alpha in alphas], in the arithmetic of p."""
    return lambda p: [R._mono(p, a, 0 * p[0] + 1) for a in alphas]


def _exact_of_degree(degree, d):
    return [a for a in R.monomials(degree, d) if sum(a) == degree]


def reproduction_errors_mp(method, x, vol, h, alphas, kernel="cubic_spline", kappa=None,
                           **kw):
    """Per particle, max over monomials and components of |error| / max(1, |grad|) in
    40-digit arithmetic (float64 array of the ratios)."""
    g = R.gradient(method, x, vol, _fields(alphas), h, kernel, kappa, mp=True, raw=True, **kw)
    out = np.zeros(len(x))
    with mpmath.workdps(DPS):
        for i, row in enumerate(x):
            p = [mpmath.mpf(float(c)) for c in row]
            worst = mpmath.mpf(0)
            for m, a in enumerate(alphas):
                ex = _mono_grad(p, a, mpmath.mpf(1))
                for k in range(x.shape[1]):
                    e = abs(g[i, m, k] - ex[k]) / max(1, abs(ex[k]))
                    worst = max(worst, e) if not mpmath.isnan(e) else mpmath.inf
            out[i] = float(worst)
    return out


def reproduction_errors_f64(method, x, vol, h, alphas, kernel="cubic_spline", kappa=None,
                            **kw):
    """Per particle (max |error|, round-off bound) for the monomials in float64."""
    f = np.array([[np.prod(p ** np.array(a)) for a in alphas] for p in x])
    ex = np.array([[_mono_grad(list(p), a, 1.0) for a in alphas] for p in x])
    g = R.gradient(method, x, vol, f, h, kernel, kappa, **kw)
    err = np.abs(g - ex).max(axis=(1, 2))
    bound = FACTOR * R.roundoff_bound(method, x, vol, f, h, kernel, kappa)
    return np.where(np.isnan(err), np.inf, err), bound


# ------------------------------------------------------------------ kernels


def _radial_measure(d, r):
    return {1: 2 + 0 * r, 2: 2 * mpmath.pi * r, 3: 4 * mpmath.pi * r * r}[d]


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("name", R.KERNELS)
def test_kernel_integrates_to_one(name, d):
    # int W d^d r = int_0^R W(r e_1) |S^(d-1)| r^(d-1) dr by mpmath.quad on each piece
    # (breakpoints scaled with the support): the polynomial pieces integrate to ~1e-40,
    # the Gaussian's analytic piece too; 1e-30 checks the table's sigma_d (and the
    # Gaussian's closed form), with and without a kappa override (the s^d factor).
    with mpmath.workdps(DPS):
        h = mpmath.mpf("0.37")
        for kappa in (None, 2.5, 3.75):
            k = R.natural_kappa(name) if kappa is None else kappa
            stretch = mpmath.mpf(k) / R.natural_kappa(name)
            pts = [0] + [b * stretch * h for b in R.breakpoints(name)]

            def integrand(r):
                return R.W([r] + [0 * r] * (d - 1), h, name, kappa) * _radial_measure(d, r)

            total = mpmath.quad(integrand, pts)
            assert abs(total - 1) < MP_TOL, (name, d, kappa, total)
            # W vanishes at and beyond the support edge
            assert R.W([pts[-1]] + [0] * (d - 1), h, name, kappa) == 0


def test_sigma_table_values():
    # the kernel table of docs/conventions.md, 11.3, spelled out as decimals computed independently
    # here, so a typo in
    # either the table transcription or _table_sigma shows.
    pi = math.pi
    expect = {("cubic_spline", 2): 10 / (7 * pi), ("cubic_spline", 3): 1 / pi,
              ("quintic_spline", 2): 7 / (478 * pi), ("quintic_spline", 3): 1 / (120 * pi),
              ("wendland_c2", 2): 7 / (4 * pi), ("wendland_c2", 3): 21 / (16 * pi),
              ("wendland_c4", 2): 9 / (4 * pi), ("wendland_c4", 3): 495 / (256 * pi),
              ("wendland_c6", 2): 39 / (14 * pi), ("wendland_c6", 3): 1365 / (512 * pi),
              ("gaussian", 2): 1 / (pi * (1 - 10 * math.exp(-9)))}
    for (name, d), v in expect.items():
        assert R.sigma(name, d) == pytest.approx(v, rel=4 * EPS), (name, d)
    with pytest.raises(ValueError, match="allowed 1, 2, 3"):
        R.sigma("cubic_spline", 4)


@pytest.mark.parametrize("name", R.KERNELS)
def test_one_d_kernels_are_those_of_tests_reference(name):
    # d = 1 uses the 1D forms (the Wendland ones differ from d >= 2); both files write
    # them independently.  Agreement to 8 ulps of the largest term summed: 1 for most,
    # but the quintic's three terms cancel (their sum of magnitudes is at most
    # 3^5 + 6 2^5 + 15 = 450 for w and 5 (3^4 + 6 2^4 + 15) = 960 for dw).
    scale = 960.0 if name == "quintic_spline" else 1.0
    for q in np.linspace(0.0, R.natural_kappa(name) + 0.2, 61):
        a, b = R.kernel_w(name, q, 1), ref1.shape(name, q)
        assert abs(a - b) <= 8 * EPS * max(scale, abs(b)), (q, a, b)
        a, b = R.kernel_dw(name, q, 1), ref1.shape_d(name, q)
        assert abs(a - b) <= 8 * EPS * max(scale, abs(b)), (q, a, b)
    assert R.sigma(name, 1) == pytest.approx(ref1.sigma(name), rel=2 * EPS)
    if name.startswith("wendland"):
        # the d >= 2 shape is a different function
        assert abs(R.kernel_w(name, 0.7, 2) - R.kernel_w(name, 0.7, 1)) > 1e-3


@pytest.mark.parametrize("name", R.KERNELS)
def test_shape_derivative_is_the_derivative(name):
    # dw/dq against mpmath.diff (a 40-digit numerical derivative, error ~1e-35) away
    # from the knots, in every d.
    with mpmath.workdps(DPS):
        for d in (1, 2, 3):
            for q in ("0.05", "0.4", "0.93", "1.3", "1.71", "2.3", "2.8"):
                q = mpmath.mpf(q)
                if q >= R.natural_kappa(name) or any(abs(q - b) < 0.02
                                                     for b in R.breakpoints(name)):
                    continue
                num = mpmath.diff(lambda t: R.kernel_w(name, t, d), q)
                assert abs(num - R.kernel_dw(name, q, d)) < MP_TOL * 100, (d, q)


@pytest.mark.parametrize("name", R.KERNELS)
def test_gradW_is_the_complex_step_of_W(name):
    # A complex step of size 1e-25 in mpmath: the truncation error is O(delta^2) ~ 1e-50
    # relative, with no cancellation, so 1e-30 relative to the gradient's scale
    # sigma s^(d+1) / h^(d+1) tests the formula, for random offsets inside the support.
    rng = np.random.default_rng(7)
    delta = mpmath.mpf(10) ** -25
    with mpmath.workdps(DPS):
        for d in (1, 2, 3):
            for kappa in (None, 3.4):
                h = mpmath.mpf("0.3")
                radius = R.support_radius(name, 0.3, kappa)
                scale = 1 / h ** (d + 1)
                for _ in range(6):
                    r = rng.normal(size=d)
                    r = r / np.linalg.norm(r) * rng.uniform(0.01, 0.99) * radius
                    rm = [mpmath.mpf(float(c)) for c in r]
                    g = R.gradW(rm, h, name, kappa)
                    for k in range(d):
                        step = [mpmath.mpc(c, delta if m == k else 0)
                                for m, c in enumerate(rm)]
                        cs = R.W(step, h, name, kappa).imag / delta
                        assert abs(cs - g[k]) < MP_TOL * scale, (d, kappa, r, k)
                assert R.gradW([mpmath.mpf(0)] * d, h, name, kappa) == [0] * d


# ------------------------------------------------------------------ basis, neighbours


def test_monomials_order_and_count():
    assert R.monomials(2, 2) == [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)]
    for p in range(4):
        for d in (1, 2, 3):
            al = R.monomials(p, d)
            assert len(al) == math.comb(p + d, d) == len(set(al))
            assert al[0] == (0,) * d
            if p >= 1:     # a_(e_k) is entry 1 + k (rk_p_ig relies on it)
                assert al[1:1 + d] == [tuple(int(m == k) for m in range(d))
                                       for k in range(d)]


def test_neighbours_are_strict_and_include_self():
    # Dyadic offsets, exact in float64: |(0.375, 0.5)| = 0.625 and |(0.625, 0)| = 0.625
    # are at the radius (excluded), (0.6, 0) inside.
    x = np.array([[0.0, 0.0], [0.625, 0.0], [0.375, 0.5], [0.6, 0.0]])
    nbs = R.neighbours(x, 0.625)
    assert nbs[0].tolist() == [0, 3]
    assert all(i in nb for i, nb in enumerate(nbs))


def test_error_classes():
    # radius 0.25 and dyadic positions, so every distance is exact: (0.5, 0.75) is at
    # distance exactly 0.25 from the top face and only touches it (interior);
    # (0.5, 0.7501) crosses it.
    x = np.array([[0.5, 0.5], [0.5, 0.125], [0.125, 0.125], [0.5, 0.75], [0.0, 0.5],
                  [0.5, 0.7501], [1.0, 1.0]])
    got = R.error_classes(x, 0.0, 1.0, 0.25)
    assert got.tolist() == ["interior", "face", "edge_corner", "interior", "face", "face",
                            "edge_corner"]
    # a per-axis box [0, 1] x [0, 1] x [0, 2]
    x3 = np.array([[0.5, 0.5, 0.1], [0.1, 0.1, 0.5], [0.5, 0.5, 0.5], [0.05, 0.05, 0.05],
                   [0.5, 0.5, 1.9]])
    assert R.error_classes(x3, [0, 0, 0], [1, 1, 2], 0.3).tolist() == [
        "face", "edge_corner", "interior", "edge_corner", "face"]
    # 1D: a support wider than half the interval crosses both ends
    assert R.error_classes(np.array([[0.5], [0.1], [0.95]]), 0.0, 1.0, 0.6).tolist() == [
        "edge_corner", "face", "face"]


# ------------------------------------------------------------------ reproduction


def _mp_cases():
    out = []
    for name in LAYOUTS:
        for method in FIXED:
            # 40-digit rk3 costs seconds in 3D (and ~1 s per 2D set): the fast suite
            # keeps it on nodes2 and jittered2
            slow = method == "rk3" and name not in ("nodes1", "random1", "nodes2",
                                                    "jittered2")
            marks = [pytest.mark.slow] if slow else []
            out.append(pytest.param(name, method, marks=marks, id=f"{name}-{method}"))
    return out


@pytest.mark.parametrize("name,method", _mp_cases())
def test_reproduction_mp(name, method):
    """Every monomial of total degree <= the method's degree (mixed terms included) has
    its gradient reproduced at every particle, corners included, to 1e-30 (module
    docstring), in 40 digits."""
    x, vol, h = _case(name, method, LAYOUTS)
    alphas = R.monomials(R.DEGREE[method], x.shape[1])
    err = reproduction_errors_mp(method, x, vol, h, alphas)
    assert np.all(err <= float(MP_TOL)), (np.flatnonzero(err > float(MP_TOL)), err.max())


def _float_cases():
    return [pytest.param(name, method, id=f"{name}-{method}",
                         marks=[pytest.mark.slow] if (name.endswith("3") and method == "rk3")
                         else [])
            for name in FLOAT_LAYOUTS for method in FIXED]


@pytest.mark.parametrize("name,method", _float_cases())
def test_reproduction_float64(name, method):
    """The same in float64, every particle within FACTOR times the round-off bound."""
    x, vol, h = _case(name, method, FLOAT_LAYOUTS)
    alphas = R.monomials(R.DEGREE[method], x.shape[1])
    err, bound = reproduction_errors_f64(method, x, vol, h, alphas)
    assert np.all(err <= bound), (np.flatnonzero(err > bound), np.max(err / bound))


@pytest.mark.parametrize("kernel,kappa", [("quintic_spline", None), ("wendland_c2", None),
                                          ("wendland_c4", 2.6), ("wendland_c6", None),
                                          ("gaussian", 2.4), ("cubic_spline", 2.7)])
@pytest.mark.parametrize("method", ["kgc", "cgck", "rk2"])
def test_reproduction_other_kernels_mp(kernel, kappa, method):
    # Reproduction does not depend on the kernel: every kernel (d >= 2 Wendland forms)
    # and the kappa override, on the jittered 2D set, 40 digits, same tolerance.
    x, vol, dx = jittered(4, 2, seed=5)
    h = 3.0 * dx / (kappa or R.natural_kappa(kernel))     # support radius 3 dx
    alphas = R.monomials(R.DEGREE[method], 2)
    err = reproduction_errors_mp(method, x, vol, h, alphas, kernel, kappa)
    assert np.all(err <= float(MP_TOL)), err.max()


# ------------------------------------------------------------------ negative controls


@pytest.mark.parametrize("method", FIXED)
def test_reproduction_fails_one_degree_up(method):
    """Negative control: the same check, for the monomials of degree + 1, fails at some
    particle by far more than either tolerance (truncation ~ h^0..h^1, not round-off)."""
    name = "jittered2"
    x, vol, h = _case(name, method, LAYOUTS)
    alphas = _exact_of_degree(R.DEGREE[method] + 1, 2)
    err, bound = reproduction_errors_f64(method, x, vol, h, alphas)
    assert np.max(err / bound) > 1e6, np.max(err / bound)
    # and the 40-digit check, on a smaller set (x_1^(degree + 1) alone)
    xs, vs, dx = jittered(3, 2, seed=8)
    hs = (2.4 if method == "rk3" else 1.5) * dx
    err_mp = reproduction_errors_mp(method, xs, vs, hs, alphas[:1])
    assert err_mp.max() > 1e-6, err_mp.max()


@pytest.mark.parametrize("method", ["rk1", "rk2"])
def test_dropping_dM_breaks_reproduction_at_the_boundary(method):
    """Negative control of the field-point derivative: drop d_k c = -M^-1 (d_k M) c.

    Then the gradient of a constant, sum_j V_j grad W~_j, equals -(c^T d_k M e_0): zero
    where the neighbourhood is point-symmetric (c has no odd-degree part there and the
    odd part of d_k M e_0 sums to zero), not elsewhere.  So on a nodes lattice the
    constant is still right at the particles two rows or more from every face and wrong
    at every other one, corners included.  For the monomials of degree 1..p the dropped
    term is needed everywhere (for rk1 the interior result becomes the Shepard-
    normalised SPH gradient), so the full check fails at every particle."""
    x, vol, dx = nodes(6, 2, spacing=0.125)   # dyadic: the lattice is exactly symmetric
    h = 1.3 * dx                             # support 2.6 dx: offsets up to 2 rows
    alphas = R.monomials(R.DEGREE[method], 2)
    full = reproduction_errors_mp(method, x, vol, h, alphas)
    drop = reproduction_errors_mp(method, x, vol, h, alphas, drop_dm=True)
    const = reproduction_errors_mp(method, x, vol, h, alphas[:1], drop_dm=True)
    rows = np.rint(x / dx).astype(int)
    symmetric = np.all((rows >= 2) & (rows <= 4), axis=1)
    assert symmetric.sum() == 9
    assert np.all(full <= float(MP_TOL))
    assert np.all(const[symmetric] <= float(MP_TOL))
    assert np.all(const[~symmetric] > 1e-3), const[~symmetric].min()
    assert np.all(drop > 1e-3), drop.min()


# ------------------------------------------------------------------ other identities


def test_vector_field_equals_componentwise():
    # f (N, m): one solve serves every component; the numbers must be the very same as
    # m scalar calls (same operations in the same order).
    x, vol, dx = jittered(3, 2, seed=3)
    f = np.stack([np.sin(x[:, 0]) * x[:, 1], np.cos(2 * x[:, 1]), x[:, 0] ** 3], axis=1)
    for method in R.METHODS:
        g = R.gradient(method, x, vol, f, 1.5 * dx)
        assert g.shape == (len(x), 3, 2)
        for c in range(3):
            assert np.array_equal(g[:, c, :], R.gradient(method, x, vol, f[:, c], 1.5 * dx),
                                  equal_nan=True)


def test_sph_is_sph_diff_plus_the_kernel_gradient_sum():
    x, vol, dx = random_set(5, 2, 9)
    h = 2 * dx
    f = np.exp(x[:, 0]) - x[:, 1]
    s = R.gradient("sph", x, vol, f, h, mp=True)
    sd = R.gradient("sph_diff", x, vol, f, h, mp=True)
    one = R.gradient("sph", x, vol, np.ones(len(x)), h, mp=True)
    np.testing.assert_allclose(s, sd + f[:, None] * one, rtol=1e-13, atol=1e-13 / h)


def test_shepard_gradients_sum_to_zero_and_rk0_is_shepard():
    # sum_j V_j grad W~_ij = grad(sum_j V_j W~_j) = grad 1 = 0 (the denominator's
    # derivative included), and rk0's corrected kernel is the Shepard kernel.
    x, vol, dx = jittered(3, 3, seed=4)
    h = 1.5 * dx
    with mpmath.workdps(DPS):
        P = R.Particles(x, vol, np.zeros(len(x)), h, exact=True)
        nbs = R.neighbours(x, 2 * h)
        for i in (0, 5, 21):
            nb = [int(j) for j in nbs[i]]
            sg = R.shepard_gradients(P, i, nb, ("cubic_spline", None))
            rk0 = R.rk_corrected_gradient(P, i, nb, 0, ("cubic_spline", None))
            for k in range(3):
                assert abs(sum(P.v[j] * sg[j][k] for j in nb)) < MP_TOL / h
                for j in nb:
                    assert abs(sg[j][k] - rk0[j][k]) < MP_TOL / h ** 4


@pytest.mark.parametrize("d,p", [(2, 1), (2, 2), (3, 1), (3, 2), (2, 3)])
def test_rk_gradient_is_the_complex_step_of_the_corrected_kernel(d, p):
    """grad W~_j(x_i) by the product rule against a 40-digit complex step of the
    *values* W~_j(X) (moments rebuilt at the stepped field point X = x_i + i delta e_k,
    so the derivative of M is in the step by construction).  delta = 1e-30: truncation
    O(delta^2), nothing cancels; tolerance 1e-30 of max(1, |grad|)."""
    x, vol, dx = jittered(3 if d == 2 else 2, d, seed=6)
    h = (2.0 if p == 3 else 1.5) * dx
    delta = mpmath.mpf(10) ** -30
    kern = ("cubic_spline", None)
    with mpmath.workdps(DPS):
        P = R.Particles(x, vol, np.zeros(len(x)), h, exact=True)
        nbs = R.neighbours(x, 2 * h)
        # every particle in 2D; in 3D (cost) the corners, an edge, a face and the centre
        for i in (range(len(x)) if d == 2 else (0, 1, 4, 13, 2, 8, 26)):
            nb = [int(j) for j in nbs[i]]
            g = R.rk_corrected_gradient(P, i, nb, p, kern)
            for k in range(d):
                X = [mpmath.mpc(c, delta if m == k else 0) for m, c in enumerate(P.x[i])]
                val = R.rk_corrected_kernel(P, X, nb, p, kern)
                for j in nb:
                    cs = val[j].imag / delta
                    assert abs(cs - g[j][k]) < MP_TOL * max(1, abs(g[j][k])), (i, j, k)


# ------------------------------------------------------------------ d = 1 against 1D


CASES_1D = [("jittered", "cubic_spline", None), ("graded", "quintic_spline", None),
            ("jittered", "wendland_c4", 2.5), ("graded", "gaussian", None),
            ("jittered", "wendland_c2", None)]


def _set_1d(kind):
    if kind == "jittered":
        x = np.linspace(0.0, 1.0, 17)
        x[1:-1] += np.random.default_rng(11).uniform(-0.3, 0.3, 15) / 16
        return x, np.gradient(x), 1.0 / 16
    # graded: spacing growing by 1.1
    steps = 1.1 ** np.arange(16)
    x = np.concatenate([[0.0], np.cumsum(steps)]) / steps.sum()
    return x, np.gradient(x), 1.0 / 16


@pytest.mark.parametrize("kind,kernel,kappa", CASES_1D[:3])
def test_one_d_agrees_with_tests_reference_mp(kind, kernel, kappa):
    # Both references in 40 digits on the same float64 data: the same numbers to
    # 1e-30 relative for every method both have (their rk_p are the moment systems,
    # different code, same corrected kernel).
    x, vol, dx = _set_1d(kind)
    h = 2.5 * dx
    methods = ["sph", "sph_diff", "kgc", "cgck", "rk0", "rk1", "rk2", "rk3"]
    for method in methods:
        with mpmath.workdps(DPS):
            f = lambda t: mpmath.sin(3 * t) + t * t          # noqa: E731
            g1, _, _ = ref1.reference_gradient(method, x, vol, f, h, kernel, kappa,
                                               exact=True)
            gd = R.gradient(method, x, vol, lambda p: f(p[0]), h, kernel, kappa, mp=True,
                            raw=True)
            for i in range(len(x)):
                a, b = g1[i], gd[i, 0]
                assert abs(a - b) <= MP_TOL * max(1, abs(a)), (method, i, a, b)


ONE_D_METHODS = ["sph", "sph_diff", "kgc", "cgck", "rk0", "rk1", "rk2", "rk3"]


@pytest.mark.parametrize("kind,kernel,kappa", CASES_1D)
def test_one_d_agrees_with_tests_reference_float64(kind, kernel, kappa):
    # The same in float64 for every case: two float64 evaluations of one formula in
    # different orders differ by round-off, within 10 x tests/reference.py's bound (its
    # own calibration, measured ratio <= 0.3 there).
    x, vol, dx = _set_1d(kind)
    h = 2.5 * dx
    f = np.sin(3 * x) + x * x
    for method in ONE_D_METHODS:
        g1, c1, n1 = ref1.reference_gradient(method, x, vol, f, h, kernel, kappa)
        gd = R.gradient(method, x, vol, f, h, kernel, kappa)[:, 0]
        radius = R.support_radius(kernel, h, kappa)
        bound = 10 * ref1.roundoff_bound(x, f, h, n1, np.array(c1), radius)
        assert np.all(np.abs(np.array(g1) - gd) <= bound), method


@pytest.mark.parametrize("closed,p", [(ref1.paper_w1_value, 1), (ref1.paper_w2_value, 2)])
def test_one_d_rk_is_the_derivative_of_the_paper_closed_forms(closed, p):
    """The claim that the paper's closed forms W1 (eqs 13-14) and W2 (eqs 16-18, errata)
    are this corrected kernel: d/dX of sum_j V_j f_j W_j(X), the closed form's value
    (tests/reference.py), by a 40-digit complex step, equals rk_p of this reference at
    every particle to 1e-30 relative."""
    x, vol, dx = _set_1d("graded")
    h = 2.0 * dx
    delta = mpmath.mpf(10) ** -30
    nbs = R.neighbours(x, 2 * h)
    with mpmath.workdps(DPS):
        f = lambda t: mpmath.exp(t) * (1 + t)                # noqa: E731
        gd = R.gradient(f"rk{p}", x, vol, lambda q: f(q[0]), h, mp=True, raw=True)
        P = ref1._Particles(x, vol, f, h, exact=True)
        for i in range(len(x)):
            X = mpmath.mpc(P.x[i], delta)
            cs = closed(P, X, [int(j) for j in nbs[i]], "cubic_spline", None).imag / delta
            assert abs(cs - gd[i, 0]) <= MP_TOL * max(1, abs(cs)), (i, cs, gd[i, 0])


@pytest.mark.parametrize("method", ["sph", "sph_diff", "kgc", "cgck", "rk0", "rk1", "rk2",
                                    "rk3"])
def test_one_d_agrees_with_sphconv_1d_engine(method):
    """sphconv's 1D engine (closed forms for rk1, rk2) against this reference at d = 1:
    within 10 x the 1D round-off bound of tests/reference.py (n_i cond_i eps |f| / h,
    measured ratio there <= 0.3), i.e. ~1e-12 relative for these sets."""
    sphconv = pytest.importorskip("sphconv")
    x, vol, dx = _set_1d("jittered")
    h = 2.5 * dx
    f = np.sin(3 * x) + x * x
    res = sphconv.gradient(method, x, vol, f, h)
    g = R.gradient(method, x, vol, f, h)[:, 0]
    ok = res.flag == 0
    assert ok.sum() >= len(x) - 2
    bound = 10 * ref1.roundoff_bound(x, f, h, res.n_neighbours, res.cond, 2 * h)
    assert np.all(np.abs(res.grad - g)[ok] <= bound[ok]), np.max((np.abs(res.grad - g)
                                                                  / bound)[ok])
    rel = np.abs(res.grad - g)[ok] / np.maximum(np.abs(g[ok]), 1.0)
    assert rel.max() < 1e-11, rel.max()


# ------------------------------------------------------------------ rotation invariance


def _rotation(d, seed):
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(d, d)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("method", ["rk1", "rk2", "rk1_ig", "rk2_ig"])
def test_rotation_invariance(method, d):
    """Rotating the particles about the box centre (y = c + Q (x - c)) and carrying the
    field along (the same values f_j) rotates the gradient: g'(y_i) = Q g(x_i).  Total
    degree <= p is a rotation-invariant polynomial space, so W~ is invariant; the
    float64 rotation moves each position by ~eps, which perturbs the result like
    round-off: within FACTOR x the round-off bound (of the unrotated set).  The
    neighbour sets are checked equal first (no pair within rounding of the radius).
    Negative control: comparing against the unrotated gradient fails."""
    x, vol, dx = random_set(5 if d == 2 else 3, d, seed=12 + d)
    h = (2.0 if d == 2 else 1.2) * dx
    q = _rotation(d, 3)
    c = np.full(d, 0.5)
    y = c + (x - c) @ q.T
    f = np.sin(2 * x[:, 0] + 1) * np.cos(x[:, -1]) + x[:, 0] * x[:, 1]
    nx, ny = R.neighbours(x, 2 * h), R.neighbours(y, 2 * h)
    assert all(np.array_equal(a, b) for a, b in zip(nx, ny))
    gx = R.gradient(method, x, vol, f, h)
    gy = R.gradient(method, y, vol, f, h)
    assert not np.any(np.isnan(gx))
    bound = FACTOR * R.roundoff_bound(method, x, vol, f, h)
    err = np.abs(gy - gx @ q.T).max(axis=1)
    assert np.all(err <= bound), np.max(err / bound)
    assert np.max(np.abs(gy - gx).max(axis=1) / bound) > 1e6


# ------------------------------------------------------------------ singular systems


def test_singular_on_a_line_in_2d_and_a_plane_in_3d():
    # Particles on y = 0.5 (exact): every 2D moment matrix is rank-deficient (no
    # y-dependence can be resolved) except rk0's and the sph ones (nothing inverted).
    xs = np.arange(9) / 8.0
    x = np.stack([xs, np.full(9, 0.5)], axis=1)
    vol = np.full(9, 1.0 / 64)
    h = 1.5 / 8
    for method in R.METHODS:
        sing, cond = R.singular(method, x, vol, h, return_cond=True)
        expect = method not in ("sph", "sph_diff", "rk0")
        assert np.all(sing == expect), (method, sing)
        if expect:
            assert np.all(cond > 1e35), (method, cond)   # the RANK_TOL gap
    # a plane z = 0.25 in 3D: kgc's 3 x 3 matrix has no z-row
    x3 = np.array([[a, b, 0.25] for a in xs[:5] for b in xs[:5]])
    assert np.all(R.singular("kgc", x3, np.full(25, 1.0 / 512), h))
    assert np.all(R.singular("rk1_ig", x3, np.full(25, 1.0 / 512), h))


def test_singular_cross_is_rk2_but_not_rk1():
    # Neighbours only on the two axes through the particle: the quadratic xy vanishes on
    # all of them, so rk2's 6 x 6 (and rk2_ig's) is singular while rk1's 3 x 3 and kgc's
    # 2 x 2 are not.  Particle 0 is the centre.
    a = 0.1
    pts = [(0, 0)] + [(s * k * a, 0) for s in (-1, 1) for k in (1, 2)] \
        + [(0, s * k * a) for s in (-1, 1) for k in (1, 2)]
    x = np.array(pts, dtype=np.float64) + 0.5
    vol = np.full(len(x), a * a)
    h = 1.3 * a
    for method, expect in (("rk2", True), ("rk2_ig", True), ("rk1", False),
                           ("rk1_ig", False), ("kgc", False), ("cgck", False)):
        sing, cond = R.singular(method, x, vol, h, return_cond=True)
        assert sing[0] == expect, (method, cond[0])
        assert (cond[0] > 1e35) if expect else (cond[0] < 1e3), (method, cond[0])


def test_singular_particle_alone():
    # One particle far from a small lattice: its only neighbour is itself.
    x, vol, dx = nodes(3, 2)
    x = np.vstack([x, [[5.0, 5.0]]])
    vol = np.append(vol, vol[0])
    h = 1.5 * dx
    for method in R.METHODS:
        sing = R.singular(method, x, vol, h)
        alone = method not in ("sph", "sph_diff", "rk0")
        assert sing[-1] == alone, method
        if method in ("kgc", "cgck", "rk1", "rk1_ig"):
            assert not np.any(sing[:-1]), method
        g = R.gradient(method, x, vol, x[:, 0], h)
        assert np.all(np.isnan(g[-1])) == alone      # too few neighbours -> NaN


def test_singular_detector_matches_where_rk3_fails():
    """On the 2D nodes lattice at eta = 1.3, rk3's boundary particles see only three
    rows (or columns) of the lattice, on which the cubic y(y - dx)(y - 2 dx) vanishes:
    exactly singular.  The detector flags exactly the particles where the float64
    reproduction of the cubic gradients fails (error > 1e-8, NaN included: the solve
    returns garbage of order one or more there); elsewhere cond < 1e3 and the errors are
    within the round-off bound."""
    x, vol, dx = nodes(5, 2)
    h = 1.3 * dx
    sing, cond = R.singular("rk3", x, vol, h, return_cond=True)
    err, bound = reproduction_errors_f64("rk3", x, vol, h, R.monomials(3, 2))
    assert np.array_equal(sing, ~(err <= 1e-8))
    assert np.all(err[~sing] <= bound[~sing])
    assert 0 < sing.sum() < len(x)
    assert np.all(cond[sing] > 1e35) and np.all(cond[~sing] < 1e3)


def test_no_singular_particle_on_the_reproduction_sets():
    # Negative control of the detector: the sets used above are regular, with condition
    # numbers far from any limit.
    for name, method in (("random2", "rk2"), ("hex2", "cgck"), ("jittered2", "rk2_ig")):
        x, vol, h = _case(name, method, LAYOUTS)
        sing, cond = R.singular(method, x, vol, h, return_cond=True)
        assert not sing.any() and cond.max() < 1e6, (name, method, cond.max())
