"""Flags of the cells engine (method contract, rules 4-6) in d = 1, 2, 3.

A particle whose system is singular in exact arithmetic must be flagged, and a flagged
particle must have NaN in every component of its gradient, never a silent value.  Where
it can, a test compares the flags with ``reference_nd.singular``, which decides
singularity in 40-digit arithmetic (fewer neighbours than the method needs, or
sigma_min <= 1e-25 sigma_max of the matrix it inverts).
"""
from __future__ import annotations

import numpy as np
import pytest

import reference_nd as ref
import sphconv
from nd_cases import (CORE, EPS, FACTOR, ND_METHODS, check_flag_contract, particles,
                      ref_name)
from sphconv.methods import METHODS
from sphconv.statuses import (FLAG_FEW, FLAG_ILLCOND, FLAG_OK, FLAG_OVERFLOW,
                              FLAG_SINGULAR)

CORRECTED = [m for m in CORE if METHODS[m].min_neighbours_for(2) > 1]


def _needs(method, d):
    return METHODS[method].min_neighbours_for(d)


# ------------------------------------------------------------------ too few neighbours


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("method", CORE)
def test_a_particle_alone(method, d):
    # A lattice plus one particle far from it: the lone particle has one neighbour
    # (itself).  A method that needs more flags it FLAG_FEW with NaN; sph, sph_diff and
    # rk0 need one and give the reference's value (zero: grad W vanishes at r = 0).
    x, vol, dx = particles("nodes", d, 3)
    x = np.vstack([x, np.full((1, d), 5.0)])
    vol = np.append(vol, vol[0])
    f = np.sin(x.sum(axis=1))
    h = 1.3 * dx
    res = sphconv.gradient(method, x, vol, f, h)
    check_flag_contract(res, method)
    assert res.n_neighbours[-1] == 1
    if _needs(method, d) > 1:
        assert res.flag[-1] == FLAG_FEW
    else:
        assert res.flag[-1] == FLAG_OK
        want = ref.gradient(ref_name(method), x, vol, f, h)
        assert np.array_equal(res.grad[-1], want[-1]) and not res.grad[-1].any()
    alone = sphconv.gradient(method, x[-1:], vol[-1:], f[-1:], h)
    assert alone.flag[0] == res.flag[-1]
    check_flag_contract(alone, method)


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("method", ND_METHODS)
def test_few_flag_is_exactly_a_neighbour_count_below_the_minimum(method, d):
    # FLAG_FEW whatever the moments are, exactly where n_i < Method.min_neighbours_for(d)
    # (rule 4); on a sparse random set that holds for some particles and not others.
    x, vol, dx = particles("random", d, {1: 30, 2: 8, 3: 4}[d], seed=9)
    res = sphconv.gradient(method, x, vol, np.cos(x[:, 0]), 0.9 * dx)
    check_flag_contract(res, method)
    few = res.n_neighbours < _needs(method, d)
    assert np.array_equal(res.flag == FLAG_FEW, few)


@pytest.mark.parametrize("method", ["kgc", "cgck"])
def test_d_by_d_corrections_with_too_few_or_degenerate_neighbours(method):
    # kgc and cgck invert a d x d matrix: d + 1 particles are the fewest that can span
    # it.  2D: a pair is FLAG_FEW; three on a line are singular; a triangle is fine and
    # reproduces a linear field exactly.  3D: a triangle is FLAG_FEW, four coplanar
    # particles are singular, a tetrahedron is fine.
    def run(pts):
        x = np.array(pts, dtype=float)
        vol = np.full(x.shape[0], 0.01)
        f = 1.0 + 2.0 * x[:, 0] - 3.0 * x[:, -1]
        res = sphconv.gradient(method, x, vol, f, h=0.5)
        check_flag_contract(res, method)
        sing = ref.singular(method, x, vol, 0.5)
        assert np.array_equal(res.flag != FLAG_OK, sing), (pts, res.flag, sing)
        return res

    assert (run([[0, 0], [0.1, 0]]).flag == FLAG_FEW).all()
    assert (run([[0, 0.2], [0.1, 0.2], [0.2, 0.2]]).flag == FLAG_SINGULAR).all()
    ok = run([[0, 0], [0.1, 0], [0.03, 0.1]])
    assert (ok.flag == FLAG_OK).all()
    assert np.allclose(ok.grad, [2.0, -3.0], rtol=0, atol=1e-12)
    assert (run([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]]).flag == FLAG_FEW).all()
    flat = run([[0, 0, 0.3], [0.1, 0, 0.3], [0, 0.1, 0.3], [0.1, 0.1, 0.3]])
    assert (flat.flag == FLAG_SINGULAR).all()
    tet = run([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]])
    assert (tet.flag == FLAG_OK).all()
    assert np.allclose(tet.grad, [2.0, 0.0, -3.0], rtol=0, atol=1e-12)


# ------------------------------------------------------------------ degenerate geometry

T = np.linspace(0.0, 1.0, 11)
LINES = {"axis": np.stack([T, np.full_like(T, 0.3)], axis=1),
         "diagonal": np.stack([T, T], axis=1),
         "generic": np.stack([T, 0.37 * T + 0.11], axis=1)}


@pytest.mark.parametrize("line", list(LINES))
@pytest.mark.parametrize("method", CORE)
def test_particles_on_a_line_in_2d_are_flagged_never_silent(method, line):
    # Every basis with a y-dependence is degenerate on a line: the corrected methods
    # (kgc, cgck, rk1.., rk_ig) must flag every particle (singular, ill-conditioned, or
    # too few neighbours for the wider bases), with NaN; sph, sph_diff and rk0 invert
    # nothing d-dimensional and stay finite.  On the axis-parallel and the diagonal line
    # the points are exactly collinear in float64 and the reference agrees that every
    # system is singular; on the generic line the rounded points are not exactly
    # collinear, and the systems are singular to far below float64's resolution.
    x = LINES[line]
    vol = np.full(x.shape[0], 0.1)
    h = 0.3  # radius 0.6: 6 to 11 neighbours on the axis line, 5 to 9 on the diagonal
    res = sphconv.gradient(method, x, vol, np.sin(3 * T) + T, h)
    check_flag_contract(res, method)
    if method not in CORRECTED:
        assert (res.flag == FLAG_OK).all()
        return
    assert (res.flag != FLAG_OK).all(), res.flag
    few = res.n_neighbours < _needs(method, 2)
    assert np.array_equal(res.flag == FLAG_FEW, few)
    assert np.isin(res.flag[~few], [FLAG_SINGULAR, FLAG_ILLCOND]).all()
    if line != "generic" and method in ("rk1", "rk2", "kgc", "rk2_ig"):
        assert ref.singular(ref_name(method), x, vol, h).all()


@pytest.mark.parametrize("method", CORRECTED)
def test_particles_on_a_plane_in_3d_are_flagged(method):
    # The 3D analogue: a 2D lattice lying in the plane z = 0.5.
    x2, vol, dx = particles("nodes", 2, 4)
    x = np.column_stack([x2, np.full(x2.shape[0], 0.5)])
    res = sphconv.gradient(method, x, vol, x[:, 0] + x[:, 1] ** 2, 1.5 * dx)
    check_flag_contract(res, method)
    assert (res.flag != FLAG_OK).all(), res.flag
    if method in ("kgc", "rk1"):
        assert ref.singular(method, x, vol, 1.5 * dx).all()


# ------------------------------------------------------------------ exact singularity

SINGULAR_CASES = [
    # rk3 on a nodes lattice at eta = 1.3: the edge particles see only three rows, on
    # which s_y (s_y - 1)(s_y - 2) vanishes: exactly singular away from the corners too.
    ("rk3", "nodes", 2, 5, 1.3),
    ("rk2", "random", 2, 6, 0.8), ("rk2_ig", "random", 2, 6, 0.8),
    ("rk3", "random", 2, 6, 1.0), ("kgc", "random", 3, 3, 0.55), ("cgck", "random", 3, 3, 0.5),
    ("rk1", "random", 3, 3, 0.5), ("rk2", "random", 3, 3, 0.9),
]


@pytest.mark.parametrize("method,layout,d,n,eta", SINGULAR_CASES)
def test_flags_are_exactly_the_singular_systems(method, layout, d, n, eta):
    # The flagged particles are exactly those whose system is singular in exact
    # arithmetic (reference_nd.singular); the cases are chosen to contain some, and
    # every non-singular system in them has an exact condition number far below the
    # limit (checked, so that no particle is ambiguous).
    x, vol, dx = particles(layout, d, n, seed=5)
    h = eta * dx
    res = sphconv.gradient(method, x, vol, np.cos(x).sum(axis=1), h)
    check_flag_contract(res, method)
    sing, cond = ref.singular(ref_name(method), x, vol, h, return_cond=True)
    assert 0 < sing.sum() < sing.size
    assert cond[~sing].max() < 1e9
    assert np.array_equal(res.flag != FLAG_OK, sing), (res.flag, sing.astype(int))


def _cond1(a):
    return np.linalg.norm(a, 1) * np.linalg.norm(np.linalg.inv(a), 1)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("method", ["kgc", "cgck", "rk0", "rk1", "rk2", "rk3", "rk1_ig",
                                    "rk2_ig"])
def test_cond_is_the_documented_condition_number(method, d):
    # cond, from the reference's matrices (reference_nd.system_matrix, float64):
    # kgc max(cond_1(M), ||M^-1||_1); cgck the same of its Shepard-gradient matrix and
    # 1 / m0 (m0 = sum_j V_j W_ij); rk_p and rk_p_ig cond_1 of the moment matrix.
    # Tolerance: the relative round-off of a condition number, FACTOR n_i cond_i eps
    # (measured <= 0.01 of it).
    x, vol, dx = particles("random", d, {2: 5, 3: 3}[d], seed=4)
    h = 1.5 * dx
    res = sphconv.gradient(method, x, vol, np.zeros(x.shape[0]), h)
    P = ref.Particles(x, vol, np.zeros(x.shape[0]), h, exact=False)
    nbs = ref.neighbours(x, 2.0 * h)
    checked = 0
    for i, nb in enumerate(nbs):
        if res.flag[i] != FLAG_OK:
            continue
        nb = [int(j) for j in nb]
        a = np.array(ref.system_matrix(ref_name(method), P, i, nb, ("cubic_spline", None)))
        if method in ("kgc", "cgck"):
            want = max(_cond1(a), np.linalg.norm(np.linalg.inv(a), 1))
            if method == "cgck":
                m0 = sum(vol[j] * ref.W(x[i] - x[j], h, "cubic_spline") for j in nb)
                want = max(want, 1.0 / m0)
        else:
            want = _cond1(a)
        tol = FACTOR * len(nb) * want * EPS
        assert abs(res.cond[i] - want) <= tol * want, (i, res.cond[i], want)
        checked += 1
    assert checked >= x.shape[0] // 2


@pytest.mark.parametrize("method", CORRECTED)
def test_cond_limit_flags_exactly_the_particles_above_it(method):
    # With cond_limit at the median cond, FLAG_ILLCOND marks exactly the particles whose
    # cond exceeds it (FLAG_FEW and FLAG_SINGULAR take precedence, rule 5); cond itself
    # and the unflagged gradients do not depend on the limit.
    x, vol, dx = particles("random", 2, 8, seed=3)
    f = np.sin(x[:, 0]) * x[:, 1]
    base = sphconv.gradient(method, x, vol, f, 1.2 * dx)
    limit = float(np.median(base.cond[base.flag == FLAG_OK]))
    res = sphconv.gradient(method, x, vol, f, 1.2 * dx, cond_limit=limit)
    check_flag_contract(res, method)
    assert np.array_equal(res.cond, base.cond)
    hard = np.isin(base.flag, [FLAG_FEW, FLAG_SINGULAR])
    assert np.array_equal(res.flag[hard], base.flag[hard])
    assert np.array_equal(res.flag[~hard] == FLAG_ILLCOND, res.cond[~hard] > limit)
    keep = res.flag == FLAG_OK
    assert keep.sum() >= 10
    assert np.array_equal(res.grad[keep], base.grad[keep])


@pytest.mark.parametrize("method", ["sph", "kgc", "rk2", "rk1_ig"])
def test_overflowing_sums_are_flagged_not_inf(method):
    # Field values near the largest double overflow the sums: such a particle gets
    # FLAG_OVERFLOW and NaN, never an infinite gradient.
    x, vol, dx = particles("jittered", 2, 5, seed=1)
    f = 1.5e308 * np.cos(7 * x[:, 0])
    res = sphconv.gradient(method, x, vol, f, 1.3 * dx)
    check_flag_contract(res, method)
    assert not np.isinf(res.grad).any()
    assert (res.flag == FLAG_OVERFLOW).any()
