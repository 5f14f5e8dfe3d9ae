"""Every method against the slow reference of tests/reference.py; mpmath references.

The reference is written from the paper's equations and docs/conventions.md
(brute-force neighbours, physical r = x_i - x_j, dense solves); here it is first checked
against mathematics (exact reproduction and the moment conditions in 50-digit
arithmetic), then used to check sphconv.
"""
from __future__ import annotations

import mpmath
import numpy as np
import pytest

import reference as ref
import sphconv

EPS = np.finfo(np.float64).eps
METHODS = sphconv.METHODS
# Same factor and budget as test_methods.py (see its module docstring): measured
# error / roundoff_bound against the float reference here is at most 0.3.
FACTOR = 10.0
DPS = 50


def test_reference_covers_every_method():
    missing = set(METHODS) - set(ref.REFERENCE_METHODS)
    assert not missing, f"tests/reference.py has no reference for {missing}"
    for name, m in METHODS.items():
        assert ref._min_neighbours(name) == m.min_neighbours, name


# ------------------------------------------------------- the reference, checked first


def _mp_power(p, centre):
    c = mpmath.mpf(centre)
    return (lambda t: (t - c) ** p), (lambda t: p * (t - c) ** (p - 1) if p else 0 * t)


@pytest.mark.parametrize("method,degree", [("kgc", 1), ("cgck", 1), ("rk1", 1), ("rk2", 2),
                                           ("rk3", 3), ("sph_diff", 0)])
def test_reference_reproduces_exactly_in_exact_arithmetic(method, degree):
    # In 50-digit arithmetic with exact polynomial data, a method exact to degree d must
    # reproduce p' to ~1e-45 (round-off of 50 digits times cond <= 1e4); 1e-38 is far
    # below anything float64 could produce, so this is a check of the formulas alone.
    x, vol = sphconv.make_particles("jittered", 0.0, 1.0, 1.0 / 16, seed=3)
    h = 2.0 / 16
    with mpmath.workdps(DPS):
        for p in range(degree + 1):
            f, df = _mp_power(p, 0.5)
            g, _, n = ref.reference_gradient(method, x, vol, f, h, exact=True)
            for xi, gi in zip(x, g):
                assert abs(gi - df(mpmath.mpf(float(xi)))) < mpmath.mpf(10) ** -38


@pytest.mark.parametrize("closed,p", [(ref.paper_w1_value, 1), (ref.paper_w2_value, 2)])
def test_paper_closed_forms_are_the_order_p_reproducing_kernel(closed, p):
    # docs/conventions.md: W1 (eqs 13-14) and W2 (eqs 16-18, errata applied) are the
    # p = 1, 2 reproducing kernels.  In 50 digits: sum_j V_j r_j^k W~_j = delta_k0 for
    # k <= p, and the value of sum_j V_j f_j W~_j equals the moment-system one, at every
    # particle, boundary included, to ~1e-45 (tolerance 1e-38 as above).
    x, vol = sphconv.make_particles("graded", 0.0, 1.0, 1.0 / 12, ratio=1.1)
    h = 2.0 / 12
    nbs = ref.brute_neighbours(x, 2 * h)
    tol = mpmath.mpf(10) ** -38
    with mpmath.workdps(DPS):
        for i, nb in enumerate(nbs):
            nb = [int(j) for j in nb]
            xi = mpmath.mpf(float(x[i]))
            for k in range(p + 1):
                P = ref._Particles(x, vol, lambda t, k=k: (xi - t) ** k, h, exact=True)
                u = closed(P, xi, nb, "cubic_spline", None)
                assert abs(u - (1 if k == 0 else 0)) < tol, (i, k)
            P = ref._Particles(x, vol, lambda t: mpmath.sin(3 * t), h, exact=True)
            u_closed = closed(P, xi, nb, "cubic_spline", None)
            u_solve = ref.rk_value(P, xi, nb, p, "cubic_spline", None)
            assert abs(u_closed - u_solve) < tol, i


def test_erratum_17c_printed_form_breaks_zeroth_order_only_at_the_boundary():
    # docs/conventions.md: eq. 17c as printed uses beta (eq. 14a) instead of beta'.  Then
    # sum_j V_j W2_j != 1 at boundary particles, while in the interior of a uniform grid
    # M1 = M3 = 0 makes beta = beta' = 0 and hides the mistake.  Confirms why the
    # reference (and sphconv) use beta'.
    x, vol = sphconv.make_particles("nodes", 0.0, 1.0, 0.05)
    h = 2 * 0.05
    nbs = ref.brute_neighbours(x, 2 * h)
    with mpmath.workdps(DPS):
        P = ref._Particles(x, vol, x, h, exact=True)

        def printed_zeroth_moment(i):
            nb = [int(j) for j in nbs[i]]
            r = {j: P.x[i] - P.x[j] for j in nb}
            w = {j: ref.kernel_w("cubic_spline", r[j], P.h, exact=True) for j in nb}
            m0, m1, m2, m3, m4 = (sum(P.v[j] * r[j] ** k * w[j] for j in nb) for k in range(5))
            gam = (m2 - m1 * m3 / m2) / (m3 * m3 / m2 - m4)
            beta_p = -(m1 + gam * m3) / m2
            beta = -m1 / m2                               # eq. 14a
            alpha = 1 / (m0 + beta * m1 + gam * m2)       # eq. 17c as printed
            return sum(P.v[j] * alpha * (1 + beta_p * r[j] + gam * r[j] ** 2) * w[j]
                       for j in nb)

        assert abs(printed_zeroth_moment(0) - 1) > 1e-3
        assert abs(printed_zeroth_moment(10) - 1) < mpmath.mpf(10) ** -38


# ------------------------------------------------------- sphconv against the reference

CASES = [
    # layout, eta, kernel, kappa override, seed
    ("jittered", 2.0, "cubic_spline", None, 5),
    ("graded", 3.0, "cubic_spline", None, 5),
    ("random", 2.5, "quintic_spline", None, 5),
    ("nodes", 1.7, "wendland_c4", None, 5),
    ("cells", 2.0, "gaussian", None, 5),
    ("jittered", 2.0, "cubic_spline", 3.0, 5),
    ("jittered", 1.5, "wendland_c2", 2.5, 6),
    ("graded", 2.5, "wendland_c6", None, 5),
    ("random", 2.0, "wendland_c6", 2.5, 8),
]
# Every registered kernel is in at least one case (a kernel added to the registry
# without a case here fails test_cases_cover_every_kernel).


def test_cases_cover_every_kernel():
    assert {case[2] for case in CASES} == set(sphconv.KERNELS)


@pytest.fixture(scope="module")
def reference_results():
    """Reference gradients for every (case, method), computed once (the slow part)."""
    out = {}
    dx = 2.0 / 30
    for case in CASES:
        layout, eta, kernel, kappa, seed = case
        x, vol = sphconv.make_particles(layout, 0.0, 2.0, dx, seed=seed)
        h = eta * dx
        f = np.sin(3.0 * x) + x ** 2
        for method in METHODS:
            out[case, method] = (x, vol, f, h,
                                 ref.reference_gradient(method, x, vol, f, h, kernel, kappa))
    return out


@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[0]}-eta{c[1]}-{c[2]}-k{c[3]}")
def test_method_agrees_with_reference(reference_results, case, method):
    _, _, kernel, kappa, _ = case
    x, vol, f, h, (g_ref, c_ref, n_ref) = reference_results[case, method]
    g_ref = np.array(g_ref, dtype=np.float64)
    c_ref = np.array(c_ref, dtype=np.float64)
    res = sphconv.gradient(method, x, vol, f, h, kernel=kernel, kappa=kappa)
    radius = ref.support_radius(kernel, h, kappa)
    # Neighbour counts: the window equals the brute-force support.
    assert np.array_equal(res.n_neighbours, n_ref)
    # Flags: 1 exactly where the reference has too few neighbours; 2 / 3 only where the
    # reference's own condition number is within 10x of the limit (1e12) or worse.
    few = np.array(n_ref) < METHODS[method].min_neighbours
    assert np.array_equal(res.flag == 1, few)
    other = (res.flag != 0) & ~few
    assert np.all(c_ref[other] > 1e11), c_ref[other]
    assert not np.any((res.flag == 0) & (c_ref > 1e13))
    ok = res.flag == 0
    # Not a tolerance: at most the 4 outer particles at each end lack points for rk5/rk6
    # on these 31-particle cases, so most of every case is compared.
    assert ok.sum() >= x.size - 8
    bound = FACTOR * ref.roundoff_bound(x, f, h, res.n_neighbours, res.cond, radius)
    err = np.abs(res.grad - g_ref)
    assert np.all(err[ok] <= bound[ok]), (np.flatnonzero(ok & (err > bound)),
                                          np.max((err / bound)[ok]))
    # Condition numbers: 1-norm of the moment matrix in r/h; 1/|A| for kgc; for cgck
    # max(1/|A|, 1/M0) (rule 7 of the method contract, sphconv/methods/registry.py).  A
    # computed condition number carries a relative error of about cond * eps; 100x that.
    if method in ("sph", "sph_diff"):
        assert np.all(np.isnan(res.cond))
    else:
        np.testing.assert_allclose(res.cond[ok], c_ref[ok],
                                   rtol=max(1e-13, 100 * EPS * float(np.max(c_ref[ok]))))


# ------------------------------------------------------- mpmath: round-off vs truncation

MP_METHODS = [("kgc", 1), ("cgck", 1), ("rk1", 1), ("rk2", 2)]


@pytest.mark.parametrize("method,degree", MP_METHODS)
@pytest.mark.parametrize("layout", ["jittered", "graded"])
def test_float64_is_within_roundoff_of_exact_arithmetic(method, degree, layout):
    """float64 vs the same formulas in 50 digits, on 21 particles.

    For a polynomial of the method's degree the exact-arithmetic result is exact (to
    1e-38), and float64 is within the cond-scaled round-off of it.  For degree + 1 the
    exact-arithmetic result has a truncation error, and float64 is still within
    round-off of the *exact-arithmetic* result, while both are far (>= 1e4 x round-off)
    from the true derivative: the float64 error is truncation, not round-off.
    """
    x, vol = sphconv.make_particles(layout, 0.0, 1.0, 1.0 / 20, seed=2)
    h = 2.0 / 20
    radius = 2 * h
    for p in (degree, degree + 1):
        f_mp, df_mp = _mp_power(p, 0.5)
        f64 = (x - 0.5) ** p
        res = sphconv.gradient(method, x, vol, f64, h)
        assert np.all(res.flag == 0)
        with mpmath.workdps(DPS):
            g_mp, _, _ = ref.reference_gradient(method, x, vol, f_mp, h, exact=True)
            exact = [df_mp(mpmath.mpf(float(xi))) for xi in x]
            trunc = np.array([float(abs(a - b)) for a, b in zip(g_mp, exact)])
            g_mp = np.array([float(v) for v in g_mp])
        # f64 differs from the exact field by one rounding per value, which is inside
        # the same budget (it enters like round-off in the sums).
        bound = FACTOR * ref.roundoff_bound(x, f64, h, res.n_neighbours, res.cond, radius)
        assert np.all(np.abs(res.grad - g_mp) <= bound), np.max(np.abs(res.grad - g_mp) / bound)
        if p == degree:
            assert np.all(trunc < 1e-38)
        else:
            # Truncation dominates at most particles (it vanishes only where the
            # approximation happens to cross the exact derivative).
            assert np.median(trunc / bound) > 1e4, np.median(trunc / bound)
