"""Gradient methods (sphconv.METHODS): exact reproduction, chain rule, flags.

Error budget used throughout
----------------------------
``reference.roundoff_bound`` gives, per particle i, the round-off scale

    n_i * max(cond_i, 1) * eps * max_{j in N(i)} |f_j| / h

(n_i neighbours summed, the correction's condition number cond_i as reported by the
method, the field size over the support; see its docstring for why).  A method that is
exact in exact arithmetic must come within ``FACTOR`` times that.  FACTOR = 10: on the
regular cases of this file (nodes, cells, jittered, graded, eta 1.5-4, every method)
the measured ratio error / bound is at most 0.7, and at most 1.7 on 3000 random
clustered configurations for kgc, cgck, rk1 and rk2 (exploration while writing these
tests), so 10 is a safety margin of 6x or more, far below the O(1) / bound ~ 1e10 that a
wrong formula produces.
"""
from __future__ import annotations

import numpy as np
import pytest

import reference as ref
import sphconv

EPS = np.finfo(np.float64).eps
FACTOR = 10.0
METHODS = sphconv.METHODS
EXACT = [name for name, m in METHODS.items() if m.degree >= 0]
CORRECTED = [name for name, m in METHODS.items() if m.min_neighbours >= 2]
RK = [name for name in METHODS if name.startswith("rk")]
PAPER = ["kgc", "cgck", "rk1", "rk2"]


def power(x, p, centre=1.0):
    """f = (x - centre)^p and its exact derivative."""
    f = (x - centre) ** p
    df = p * (x - centre) ** (p - 1) if p > 0 else np.zeros_like(x)
    return f, df


def assert_reproduces(res, x, f, exact, h, radius, where, what):
    """|grad - exact| <= FACTOR * roundoff_bound at the particles ``where``."""
    bound = FACTOR * ref.roundoff_bound(x, f, h, res.n_neighbours, res.cond, radius)
    err = np.abs(res.grad - exact)
    bad = where & ~(err <= bound)
    if bad.any():
        i = int(np.flatnonzero(bad)[np.argmax((err / bound)[bad])])
        raise AssertionError(
            f"{what}: {int(bad.sum())} of {int(where.sum())} checked particles miss; worst i={i} "
            f"x={x[i]!r} grad={res.grad[i]!r} exact={exact[i]!r} err={err[i]:.3g} "
            f"tol={bound[i]:.3g} cond={res.cond[i]:.3g} flag={res.flag[i]} "
            f"n={res.n_neighbours[i]}")


def too_few_neighbours(x, radius, need):
    """Particles with fewer than ``need`` neighbours strictly inside the support.

    Counted with |r| < R (1 - 1e-9): a neighbour in R (1 - 1e-9) <= |r| < R has a
    cubic-spline weight below 1e-26 of the peak, i.e. it is in the window but contributes
    nothing, so it cannot make a moment system solvable.  So that this decides cleanly,
    no particle may change class if the cut moves to R (1 - 1e-3) (weights 2e-9 of the
    peak, which would make the system solvable but ill-conditioned); the test layouts are
    checked for that and the test fails, not skips, if one is ambiguous.
    """
    d = np.abs(x[:, None] - x[None, :])
    loose = np.count_nonzero(d < radius * (1 - 1e-9), axis=1)
    strict = np.count_nonzero(d < radius * (1 - 1e-3), axis=1)
    ambiguous = (strict < need) & (loose >= need)
    assert not ambiguous.any(), (
        f"test layout is ambiguous at {np.flatnonzero(ambiguous)}: a neighbour at the "
        "support edge decides whether there are enough; choose another seed")
    return loose < need


# ------------------------------------------------------------------ registry


def test_registry_metadata_is_consistent():
    assert {"sph", "sph_diff", "kgc", "cgck", "rk1", "rk2"} <= set(METHODS)
    for name, m in METHODS.items():
        assert m.name == name
        assert m.form in ("plain", "closed", "solve")
        assert m.min_neighbours >= 1
        if name.startswith("rk"):
            # Order p reproduces degree p and needs p + 1 points.
            assert m.degree == m.order == ref.rk_order(name)
            assert m.min_neighbours == m.order + 1
    assert METHODS["sph"].degree == -1 and METHODS["sph_diff"].degree == 0
    assert METHODS["kgc"].degree == METHODS["cgck"].degree == 1


# ------------------------------------------------------------------ reproduction

LAYOUTS = [("nodes", {}), ("cells", {}), ("jittered", {"jitter": 0.3}),
           ("graded", {"ratio": 1.05})]
ETAS = [1.5, 2.0, 3.0, 4.0]
DX = 0.05


@pytest.mark.parametrize("method", EXACT)
@pytest.mark.parametrize("eta", ETAS)
@pytest.mark.parametrize("layout,params", LAYOUTS, ids=[name for name, _ in LAYOUTS])
def test_reproduces_polynomial_gradients_at_every_particle(layout, params, eta, method):
    meth = METHODS[method]
    x, vol = sphconv.make_particles(layout, 0.0, 2.0, DX, seed=7, **params)
    h = eta * DX
    radius = 2.0 * h
    too_few = too_few_neighbours(x, radius, meth.min_neighbours)
    for p in range(meth.degree + 1):
        f, exact = power(x, p)
        res = sphconv.gradient(method, x, vol, f, h)
        flagged = res.flag != 0
        # Only particles with too few neighbours may be flagged, and all of them must be:
        # window count below the registry minimum gives flag 1 exactly; a window padded
        # by a zero-weight edge neighbour may instead give 2 or 3.
        assert np.array_equal(flagged, too_few), (
            f"flagged {np.flatnonzero(flagged)} but too few neighbours at "
            f"{np.flatnonzero(too_few)}")
        assert np.all(res.flag[res.n_neighbours < meth.min_neighbours] == 1)
        assert np.all(np.isnan(res.grad[flagged]))
        assert np.all(np.isfinite(res.grad[~flagged]))
        assert_reproduces(res, x, f, exact, h, radius, ~flagged, f"{method} p={p}")
    # The skip above cannot hide everything: on the near-uniform layouts the boundary
    # itself is checked for every method that needs <= 3 points (eta >= 1.5 gives each
    # end particle >= 3 neighbours), and once eta >= 3 at most the outer three
    # particles at an end are skipped for the others (graded, rk6: 5 at the coarse end).
    if layout != "graded" and meth.min_neighbours <= 3:
        assert not too_few.any()
    if eta >= 3.0:
        assert too_few.sum() <= 6, np.flatnonzero(too_few)


@pytest.mark.parametrize("method", PAPER)
def test_paper_methods_reproduce_to_near_machine_precision(method):
    # For the paper's corrections the conditioning is mild (cond <= 300 measured on these
    # layouts), so the cond-scaled tolerance really is machine precision: <= 1e-9 here.
    for layout, params in LAYOUTS:
        x, vol = sphconv.make_particles(layout, 0.0, 2.0, DX, seed=7, **params)
        for eta in ETAS:
            h = eta * DX
            res = sphconv.gradient(method, x, vol, (x - 1.0) ** METHODS[method].degree, h)
            ok = res.flag == 0
            assert ok.sum() >= x.size - 1  # graded, eta <= 2: rk2's last particle
            assert np.max(res.cond[ok]) < 1e3  # measured <= 280 on these layouts
            tol = FACTOR * ref.roundoff_bound(x, x, h, res.n_neighbours, res.cond, 2 * h)
            assert np.max(tol[ok]) < 1e-9


@pytest.mark.parametrize("method", ["sph", "sph_diff"])
def test_negative_control_uncorrected_methods_miss_linear_at_boundary(method):
    # If sph or sph_diff were corrected by accident, or the check above were vacuous,
    # this fails: at the end particles half the support is missing, so the linear
    # gradient comes out wrong by O(1), about 1e12 times the round-off tolerance.
    x, vol = sphconv.make_particles("nodes", 0.0, 2.0, DX)
    h = 2.0 * DX
    f, exact = power(x, 1)
    res = sphconv.gradient(method, x, vol, f, h)
    tol = FACTOR * ref.roundoff_bound(x, f, h, res.n_neighbours, res.cond, 2 * h)
    err = np.abs(res.grad - exact)
    for i in (0, 1, x.size - 2, x.size - 1):
        assert err[i] > 1e-2 and err[i] > 1e6 * tol[i], (method, i, err[i], tol[i])


def test_negative_control_sph_misses_constant_at_boundary():
    x, vol = sphconv.make_particles("nodes", 0.0, 2.0, DX)
    res = sphconv.gradient("sph", x, vol, np.full(x.size, 3.0), 2.0 * DX)
    assert abs(res.grad[0]) > 1.0 and abs(res.grad[-1]) > 1.0


def test_sph_diff_gradient_of_constant_is_exactly_zero():
    x, vol = sphconv.make_particles("jittered", 0.0, 2.0, DX, seed=1)
    res = sphconv.gradient("sph_diff", x, vol, np.full(x.size, 7.25), 2.0 * DX)
    assert np.all(res.grad == 0.0)


# ------------------------------------------------------------------ closed vs solve


@pytest.mark.parametrize("closed,solved", [("rk1", "rk1_solve"), ("rk2", "rk2_solve")])
@pytest.mark.parametrize("eta", ETAS)
@pytest.mark.parametrize("layout,params", LAYOUTS, ids=[name for name, _ in LAYOUTS])
def test_closed_form_equals_moment_system(closed, solved, layout, params, eta):
    # Issue requirement: 1e-12 relative where cond < 1e4.  Both are the same function
    # evaluated along different round-off paths; with cond <= 1e4, ~10 neighbours and
    # fields of size <= 7.4 with gradients >= 0.25, the difference is bounded by about
    # 1e-11 relative and measured at most 2.5e-13.  The fields' derivatives stay away
    # from zero, so relative error is well defined.
    x, vol = sphconv.make_particles(layout, 0.0, 2.0, DX, seed=7, **params)
    h = eta * DX
    n_compared = 0
    for f in (np.exp(x), 1.0 / (x + 1.0), x + 0.3 * np.sin(2.0 * x)):
        a = sphconv.gradient(closed, x, vol, f, h)
        b = sphconv.gradient(solved, x, vol, f, h)
        assert np.array_equal(a.flag, b.flag)
        # Both report the same 1-norm condition number of the same matrix, computed by
        # two routes (adjugate vs Cholesky inverse); each carries a relative error of
        # about cond * eps <= 2e-12 here, so 1e-10 is a 50x margin.
        ok = (a.flag == 0) & (a.cond < 1e4)
        np.testing.assert_allclose(a.cond[ok], b.cond[ok], rtol=1e-10)
        rel = np.abs(a.grad - b.grad)[ok] / np.maximum(np.abs(a.grad), np.abs(b.grad))[ok]
        assert np.all(rel <= 1e-12), np.max(rel)
        n_compared += int(ok.sum())
    assert n_compared >= 0.9 * 3 * x.size


# ------------------------------------------------------------------ complex step

CS_STEP = 1e-30


def _complex_step_gradient(method, x, vol, f, h):
    """d/dx of u(x) = sum_j V_j f_j W~_j(x) at x = x_i, by complex step.

    u is evaluated at z = x_i + 1e-30 i in complex arithmetic with the neighbour set of
    x_i, the moments M_k(z) recomputed at z (so their x-dependence is included), and
    each kernel piece chosen from the real part of q.  Im u(z) / 1e-30 is u'(x_i) with
    no cancellation, i.e. to round-off of the evaluation itself.
    """
    P = ref._Particles(x, vol, f, h, exact=False)
    nbs = ref.brute_neighbours(x, 2.0 * h)
    out = np.full(x.size, np.nan)
    for i, nb in enumerate(nbs):
        nb = [int(j) for j in nb]
        z = complex(x[i], CS_STEP)
        if len(nb) < METHODS[method].min_neighbours:
            continue
        if method == "rk1":
            u = ref.paper_w1_value(P, z, nb, "cubic_spline", None)
        elif method == "rk2":
            u = ref.paper_w2_value(P, z, nb, "cubic_spline", None)
        else:
            u = ref.rk_value(P, z, nb, ref.rk_order(method), "cubic_spline", None)
        out[i] = u.imag / CS_STEP
    return out


CS_CASES = [("nodes", 2.0), ("jittered", 3.0), ("graded", 1.5), ("random", 2.5)]


@pytest.mark.parametrize("method", ["rk1", "rk2", "rk0", "rk1_solve", "rk2_solve", "rk3",
                                    "rk4"])
@pytest.mark.parametrize("layout,eta", CS_CASES)
def test_gradient_is_derivative_of_corrected_interpolant(method, layout, eta):
    # rk1 / rk2 are compared with the paper's closed-form kernels W1 (eqs 13-14) and
    # W2 (eqs 16-18, errata applied), the others with the kernel from the moment system;
    # the field is not a polynomial, so reproduction cannot make the two agree by
    # accident.  Tolerance: the cond-scaled round-off budget (measured ratio <= 0.4).
    dx = 0.1
    x, vol = sphconv.make_particles(layout, 0.0, 2.0, dx, seed=7)
    h = eta * dx
    f = np.sin(3.0 * x) + x ** 3
    res = sphconv.gradient(method, x, vol, f, h)
    cs = _complex_step_gradient(method, x, vol, f, h)
    ok = res.flag == 0
    assert ok.sum() >= x.size - 4, "at most the two particles at each end may be flagged"
    assert_reproduces(res, x, f, cs, h, 2.0 * h, ok, f"{method} vs complex step")


@pytest.mark.parametrize("p", [1, 2])
def test_complex_step_detects_the_dropped_moment_derivative(p):
    # Negative control for the test above: a gradient that drops k M_{k-1} from
    # dM_k/dx (the docs/conventions.md pitfall) must miss the complex-step derivative by
    # far more than the tolerance used there, at the boundary and inside.
    dx = 0.1
    x, vol = sphconv.make_particles("jittered", 0.0, 2.0, dx, seed=7)
    h = 2.0 * dx
    f = np.sin(3.0 * x) + x ** 3
    method = f"rk{p}"
    res = sphconv.gradient(method, x, vol, f, h)
    cs = _complex_step_gradient(method, x, vol, f, h)
    P = ref._Particles(x, vol, f, h, exact=False)
    wrong = np.array([ref.rk_value_and_gradient(P, x[i], [int(j) for j in nb], p,
                                                "cubic_spline", None, drop_shift=True)[1]
                      for i, nb in enumerate(ref.brute_neighbours(x, 2 * h))])
    tol = FACTOR * ref.roundoff_bound(x, f, h, res.n_neighbours, res.cond, 2 * h)
    miss = np.abs(wrong - cs) > 1e6 * tol
    assert miss[0] and miss[-1] and miss.sum() > 0.9 * x.size, np.flatnonzero(~miss)


# ------------------------------------------------------------------ flags


@pytest.mark.parametrize("method", CORRECTED)
def test_cond_limit_flags_exactly_the_ill_conditioned(method):
    x, vol = sphconv.make_particles("jittered", 0.0, 2.0, DX, seed=7)
    h = 2.0 * DX
    f = np.sin(x)
    base = sphconv.gradient(method, x, vol, f, h)
    ok = base.flag == 0
    assert ok.sum() >= x.size - 6  # rk4..rk6 lack points at the ends
    limit = float(np.median(base.cond[ok]))
    res = sphconv.gradient(method, x, vol, f, h, cond_limit=limit)
    ill = ok & (base.cond > limit)
    assert 0 < ill.sum() < x.size
    assert np.all(res.flag[ill] == 3) and np.all(np.isnan(res.grad[ill]))
    keep = ok & ~ill
    assert np.array_equal(res.grad[keep], base.grad[keep]) and np.all(res.flag[keep] == 0)
    assert np.array_equal(res.flag[~ok], base.flag[~ok])  # too few stays too few
    assert np.array_equal(res.cond, base.cond, equal_nan=True)
    counts = res.flag_counts()
    assert counts["ill_conditioned"] == ill.sum() + np.count_nonzero(base.flag == 3)


def test_too_few_neighbours_isolated_particle():
    # An isolated particle has only itself: every method needing >= 2 neighbours says
    # flag 1 and NaN; the rest of the particles are unaffected and still exact.
    dx = 0.1
    x = np.concatenate([np.arange(11) * dx, [5.0]])
    vol = np.full(x.size, dx)
    h = 2.0 * dx
    for method in EXACT:
        meth = METHODS[method]
        f, exact = power(x, min(meth.degree, 1))
        res = sphconv.gradient(method, x, vol, f, h)
        assert res.n_neighbours[-1] == 1
        if meth.min_neighbours >= 2:
            assert res.flag[-1] == 1 and np.isnan(res.grad[-1]), method
        else:
            assert res.flag[-1] == 0 and res.grad[-1] == 0.0, method
        too_few = too_few_neighbours(x, 2 * h, meth.min_neighbours)
        assert np.array_equal(res.flag != 0, too_few), method
        assert_reproduces(res, x, f, exact, h, 2 * h, res.flag == 0, method)


def test_two_neighbours_enough_for_rk1_not_rk2():
    # Particles 0 and 1 see only each other: a line through two points is determined
    # (rk1, kgc, cgck reproduce it), a parabola is not (rk2, rk2_solve: flag 1).
    x = np.array([0.0, 0.1, 3.0, 3.1, 3.2, 3.3, 3.4])
    vol = np.full(x.size, 0.1)
    h = 0.14  # R = 0.28: the pair sees only itself, the others 3 to 5 particles
    f, exact = power(x, 1)
    for method in ("kgc", "cgck", "rk1", "rk1_solve"):
        res = sphconv.gradient(method, x, vol, f, h)
        assert np.all(res.flag[:2] == 0), method
        assert_reproduces(res, x, f, exact, h, 2 * h, res.flag == 0, method)
    for method in ("rk2", "rk2_solve"):
        res = sphconv.gradient(method, x, vol, f, h)
        assert np.all(res.flag[:2] == 1) and np.all(np.isnan(res.grad[:2])), method
        assert np.all(res.flag[2:] == 0)


def test_support_holding_only_the_particle_flags_every_corrected_method():
    # eta = 0.5, kappa = 2 on nodes: R = dx, so the only neighbour with weight is the
    # particle itself (x_i +- dx lie at |r| = R up to rounding: out, or in with weight
    # ~1e-48).  Every correction needing >= 2 points must flag every particle.
    dx = 0.1
    x, vol = sphconv.make_particles("nodes", 0.0, 2.0, dx)
    f = (x - 1.0) ** 2
    for method in CORRECTED:
        res = sphconv.gradient(method, x, vol, f, 0.5 * dx)
        assert np.all(res.flag != 0), (method, res.flag)
        assert np.all(np.isnan(res.grad)), method
        assert res.n_singular == x.size
    for method in [m for m in METHODS if m not in CORRECTED]:
        res = sphconv.gradient(method, x, vol, f, 0.5 * dx)
        assert np.all(res.flag == 0) and np.all(np.isfinite(res.grad)), method


def _check_flagged_or_correct(method, x, vol, h, what):
    """Every particle: flag != 0 with NaN, or a reproduced polynomial gradient."""
    meth = METHODS[method]
    n_ok = 0
    for p in range(meth.degree + 1):
        f, exact = power(x, p)
        res = sphconv.gradient(method, x, vol, f, h)
        flagged = res.flag != 0
        assert np.all(np.isnan(res.grad[flagged]))
        assert_reproduces(res, x, f, exact, h, 2 * h, ~flagged, f"{what} {method} p={p}")
        n_ok += int((~flagged).sum())
    return n_ok


@pytest.mark.parametrize("method", EXACT)
@pytest.mark.parametrize("where", ["interior", "end"])
def test_one_nearly_coincident_particle(method, where):
    # A particle inserted 1e-12 dx from a node (bulk or first node).
    dx = 0.1
    x, _ = sphconv.make_particles("nodes", 0.0, 2.0, dx)
    k = 10 if where == "interior" else 0
    x = np.insert(x, k + 1, x[k] + 1e-12 * dx)
    vol = np.full(x.size, dx)
    n_ok = 0
    for eta in (1.5, 2.0, 3.0):
        n_ok += _check_flagged_or_correct(method, x, vol, eta * dx, f"gap 1e-12 {where}")
    assert n_ok > x.size, "most particles must be checked, not flagged"


@pytest.mark.parametrize("method", EXACT)
def test_twin_particles_flagged_or_correct(method):
    # Every node doubled at a gap g dx: near the ends the support then holds only two or
    # three clusters, so the moment matrices become nearly singular, cond ~ 1 / g^2.
    # Whatever the gap, a particle must be flagged (NaN) or exact to the cond-scaled
    # round-off; never a silent wrong finite number.
    dx = 0.1
    base = np.arange(21) * dx
    for gap in (1e-12, 1e-9, 1e-5, 1e-4, 1e-3):
        x = np.sort(np.concatenate([base, base[:-1] + gap * dx]))
        vol = np.full(x.size, 0.5 * dx)
        for eta in (1.0, 1.5, 2.0):
            _check_flagged_or_correct(method, x, vol, eta * dx, f"twins gap={gap} eta={eta}")


@pytest.mark.parametrize("method", [m for m in EXACT if METHODS[m].degree >= 1])
def test_two_clusters_minimal_case(method):
    # Four particles in two pairs, 1e-5 apart: a line is well determined, a parabola
    # nearly not (cond of the 3x3 moment matrix ~ 1e11, below the default limit 1e12).
    # The linear field's gradient must be flagged or exact to the cond-scaled round-off
    # (here at most ~1e-4, by the cond * eps promise of api.DEFAULT_COND_LIMIT).
    x = np.array([0.0, 1e-5, 1.0, 1.0 + 1e-5])
    vol = np.full(4, 0.5)
    res = sphconv.gradient(method, x, vol, x.copy(), 1.0)
    flagged = res.flag != 0
    assert np.all(np.isnan(res.grad[flagged]))
    assert_reproduces(res, x, x, np.ones(4), 1.0, 2.0, ~flagged, method)


@pytest.mark.parametrize("method", EXACT)
@pytest.mark.parametrize("eta", [1.5, 2.0])
def test_random_layout_flagged_or_correct(method, eta):
    # sphconv's own "random" layout, 1001 particles: uniform positions cluster by
    # chance, the hardest ordinary case.  Same requirement: flagged or exact.
    n = 1000
    dx = 2.0 / n
    x, vol = sphconv.make_particles("random", 0.0, 2.0, dx, seed=4)
    n_ok = _check_flagged_or_correct(method, x, vol, eta * dx, f"random eta={eta}")
    assert n_ok > 0.5 * x.size


# ------------------------------------------------------------------ scale invariance


@pytest.mark.parametrize("method", list(METHODS))
def test_scaling_positions_by_a_power_of_two_scales_the_gradient_exactly(method):
    # Everything is computed in s = r / h and V / h, which a power-of-two change of units
    # leaves bit-identical, so grad must scale by exactly 1/lambda and the flags must not
    # change: no absolute threshold anywhere (the DESIGN.md warning about small h).
    x, vol = sphconv.make_particles("jittered", 0.0, 2.0, DX, seed=7)
    h = 2.0 * DX
    f = np.sin(3.0 * x)
    base = sphconv.gradient(method, x, vol, f, h)
    for lam in (2.0 ** -40, 2.0 ** 40):
        res = sphconv.gradient(method, lam * x, lam * vol, f, lam * h)
        assert np.array_equal(res.flag, base.flag)
        assert np.array_equal(res.grad * lam, base.grad, equal_nan=True), lam
        assert np.array_equal(res.cond, base.cond, equal_nan=True)


@pytest.mark.parametrize("method", [m for m in EXACT if METHODS[m].degree >= 1])
@pytest.mark.parametrize("dx", [1e-9, 1e7])
def test_reproduction_at_extreme_spacings(method, dx):
    # Decimal spacings far from 1: the moment matrices are O(1) in s whatever dx is, so
    # the linear field is reproduced with the usual cond-scaled budget.
    x, vol = sphconv.make_particles("jittered", 0.0, 40 * dx, dx, seed=7)
    h = 3.0 * dx
    f = x / dx
    res = sphconv.gradient(method, x, vol, f, h)
    assert np.count_nonzero(res.flag) <= 4
    assert_reproduces(res, x, f, np.full(x.size, 1.0 / dx), h, 2 * h, res.flag == 0, method)


def test_list_shows_every_method_with_its_dimensions_and_engine():
    # `sphconv list` is where a user reads the contract of each method (rule 9): the
    # dimensions it runs in and the engine that runs it come from the registry.
    from click.testing import CliRunner

    from sphconv.cli.main import main

    out = CliRunner().invoke(main, ["list"]).output
    for name, m in METHODS.items():
        line = next(ln for ln in out.splitlines() if ln.split()[:1] == [name])
        assert f"d={','.join(map(str, m.dims))} {m.engine}" in line, line
