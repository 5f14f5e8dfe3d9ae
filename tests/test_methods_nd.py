"""The cells engine's methods in d = 1, 2, 3 against the slow reference, and their exactness.

Error budget (``nd_cases.roundoff``): per particle ``n_i max(cond_i, 1) eps max_{j in
N(i)} |f_j| / h``, with the condition number the method reports; a result must come
within ``FACTOR = 10`` times that.  Measured while writing these tests (the largest
ratio error / budget over every case of the test):

* agreement with the float64 reference (both sides round), every method, d = 1, 2, 3,
  nodes / jittered / random, eta 1.3 and 2: at most 0.48;
* agreement with the 40-digit reference (only sphconv rounds): at most 0.13 (2D) and
  0.07 (3D);
* monomial reproduction: at most 0.33; rotations: at most 0.17.

So 10 leaves a margin of 20x or more, while a wrong formula misses by orders of
magnitude: the negative controls miss FACTOR x the budget by 7e8 and more.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest

import reference_nd as ref
import sphconv
from nd_cases import (CORE, FACTOR, ND_METHODS, assert_within, check_flag_contract,
                      monomial, monomials, particles, ref_name, rotation, roundoff,
                      smooth_field)
from sphconv.methods import METHODS

SIZES = {1: 20, 2: 5, 3: 3}  # intervals per axis: 21, 36 and 64 particles
CASES = [(d, layout, eta) for d in (1, 2, 3) for layout in ("nodes", "jittered", "random")
         for eta in (1.3, 2.0)]


def _case_id(case):
    d, layout, eta = case
    return f"{d}d-{layout}-eta{eta}"


@functools.cache
def _case(d, layout, eta):
    x, vol, dx = particles(layout, d, SIZES[d], seed=2)
    f, _ = smooth_field(x)
    return x, vol, f, eta * dx


@functools.cache
def _reference(d, layout, eta, method, mp=False):
    x, vol, f, h = _case(d, layout, eta)
    return ref.gradient(method, x, vol, f, h, mp=mp)


# ------------------------------------------------------------------ registry


def test_registry_nd_entries_match_the_notes():
    # The degree and the minimum neighbour count per dimension of every method the
    # cells engine runs, against the reference's independent statement of the conventions
    # (docs/conventions.md, 11).
    for name in ND_METHODS:
        meth = METHODS[name]
        assert 1 in meth.dims and 2 in meth.dims and 3 in meth.dims, name
        r = ref_name(name)
        if r in ref.METHODS:
            assert meth.degree == (-1 if ref.DEGREE[r] is None else ref.DEGREE[r]), name
            for d in (1, 2, 3):
                assert meth.min_neighbours_for(d) == ref.min_neighbours(r, d), (name, d)
        else:  # rk4..rk6: C(p + d, d)
            for d in (1, 2, 3):
                assert meth.min_neighbours_for(d) == math.comb(meth.order + d, d), (name, d)
        assert meth.min_neighbours_for(1) == meth.min_neighbours, name


# ------------------------------------------------------------------ the reference


@pytest.mark.parametrize("method,case", [
    pytest.param(m, c, id=f"{m}-{_case_id(c)}")
    for c in CASES for m in CORE])
def test_agrees_with_the_reference_at_every_particle(method, case):
    # A non-polynomial field, every particle: the engine and the float64 reference of
    # the conventions (docs/conventions.md, 11) agree within FACTOR x the round-off budget.  Where
    # the reference meets an
    # exactly zero pivot or too few neighbours (NaN), the engine must have flagged the
    # particle; the engine may flag more (an exactly singular system that float64
    # elimination does not see: tests/test_methods_nd_flags.py compares those with the
    # reference's exact ``singular``).
    x, vol, f, h = _case(*case)
    want = _reference(*case, ref_name(method))
    res = sphconv.gradient(method, x, vol, f, h)
    check_flag_contract(res, method)
    assert res.grad.shape == x.shape
    ref_nan = np.isnan(want).any(axis=1)
    assert (res.flag[ref_nan] != 0).all(), np.flatnonzero(ref_nan & (res.flag == 0))
    where = (res.flag == 0) & ~ref_nan
    assert where.sum() >= 8, "too few particles left to compare"
    assert_within(res.grad, want, FACTOR * roundoff(res, x, f, h), where, method)


MP_CASES = [(2, "jittered", 1.3), (2, "random", 2.0)]


@pytest.mark.parametrize("case", MP_CASES, ids=[_case_id(c) for c in MP_CASES])
@pytest.mark.parametrize("method", CORE)
def test_agrees_with_the_mpmath_reference(method, case):
    # The 40-digit reference is exact to float64's resolution, so what is left is the
    # engine's own round-off, within the same budget (measured ratio <= 0.13).
    x, vol, f, h = _case(*case)
    want = _reference(*case, ref_name(method), mp=True)
    res = sphconv.gradient(method, x, vol, f, h)
    check_flag_contract(res, method)
    where = (res.flag == 0) & np.isfinite(want).all(axis=1)
    assert where.sum() >= 20
    assert_within(res.grad, want, FACTOR * roundoff(res, x, f, h), where, method)


@pytest.mark.parametrize("method", ["kgc", "cgck", "rk1", "rk2", "rk3", "rk1_ig", "rk2_ig"])
def test_agrees_with_the_mpmath_reference_in_3d(method):
    # 27 jittered particles, each seeing 19-26 (ratio <= 0.07; ~1 s for rk3 in mpmath).
    x, vol, _ = particles("jittered", 3, 2, seed=5)
    f, _ = smooth_field(x)
    h = 1.3 * 0.5
    want = ref.gradient(ref_name(method), x, vol, f, h, mp=True)
    res = sphconv.gradient(method, x, vol, f, h)
    check_flag_contract(res, method)
    where = (res.flag == 0) & np.isfinite(want).all(axis=1)
    assert where.sum() >= 20
    assert_within(res.grad, want, FACTOR * roundoff(res, x, f, h), where, method)


KERNEL_CASES = [(k, None, d, m) for k in sphconv.KERNELS for d in (1, 2)
                for m in ("sph_diff", "kgc", "cgck", "rk1", "rk2", "rk1_ig", "rk2_ig")]
KERNEL_CASES += [(k, None, 3, m) for k in sphconv.KERNELS for m in ("kgc", "rk2")]
KERNEL_CASES += [("cubic_spline", 2.6, d, m) for d in (2, 3) for m in ("cgck", "rk2_ig")]
KERNEL_CASES += [("wendland_c4", 2.5, 2, m) for m in ("kgc", "rk2")]


@pytest.mark.parametrize("kernel,kappa,d,method", KERNEL_CASES)
def test_agrees_with_the_reference_for_every_kernel(kernel, kappa, d, method):
    # Every kernel in its d-dimensional form (the Wendland kernels' d >= 2 functions,
    # the Gaussian renormalised for its cut) and a stretched support (kappa), against
    # the reference's textbook formulas; the same budget (cubic-spline cases above).
    x, vol, dx = particles("jittered", d, {1: 20, 2: 5, 3: 3}[d], seed=12)
    f, _ = smooth_field(x)
    h = 1.2 * dx
    want = ref.gradient(ref_name(method), x, vol, f, h, kernel=kernel, kappa=kappa)
    res = sphconv.gradient(method, x, vol, f, h, kernel=kernel, kappa=kappa)
    check_flag_contract(res, method)
    where = (res.flag == 0) & np.isfinite(want).all(axis=1)
    assert where.sum() >= x.shape[0] // 2
    radius = ref.support_radius(kernel, h, kappa)
    bound = FACTOR * roundoff(res, x, f, h, kappa=radius / h)
    assert_within(res.grad, want, bound, where, f"{method} {kernel}")


# ------------------------------------------------------------------ exact reproduction

REPRO_SETS = [(2, "nodes"), (2, "hex"), (2, "jittered"), (2, "random"), (3, "nodes"),
              (3, "jittered"), (3, "random"), (1, "nodes"), (1, "random")]
REPRO_N = {1: 24, 2: 8, 3: 4}
EXACT = [m for m in ND_METHODS if METHODS[m].degree >= 0]


def _repro_eta(method):
    # rk_p with p >= 3 needs p + 1 distinct offsets per axis at a corner, i.e. a support
    # radius above p dx: eta = 2 (radius 4 dx) is unisolvent at every lattice particle.
    return 2.0 if METHODS[method].order >= 3 else 1.5


@functools.cache
def _repro_set(d, layout):
    x, vol, dx = particles(layout, d, REPRO_N[d], seed=4)
    return x, vol, dx


def _monomial_errors(method, d, layout, degree):
    """For every monomial of total degree ``degree`` exactly: (worst ratio error /
    budget over the unflagged particles, res); asserts the flag contract."""
    x, vol, dx = _repro_set(d, layout)
    h = _repro_eta(method) * dx
    out = []
    for e in monomials(d, degree):
        if sum(e) != degree:
            continue
        f, g = monomial(x, e)
        res = sphconv.gradient(method, x, vol, f, h)
        check_flag_contract(res, f"{method} {e}")
        err = np.abs(res.grad - g).max(axis=1)
        ratio = np.where(res.flag == 0, err / (FACTOR * roundoff(res, x, f, h)), 0.0)
        out.append((e, float(ratio.max()), res))
    return out


@pytest.mark.parametrize("d,layout", REPRO_SETS, ids=[f"{d}d-{lay}" for d, lay in REPRO_SETS])
@pytest.mark.parametrize("method", [m for m in EXACT if METHODS[m].order <= 3])
def test_reproduces_every_monomial_gradient_up_to_the_degree(method, d, layout):
    # Every monomial prod (x_k - 0.4)^e_k of total degree <= Method.degree (mixed terms
    # included), at every unflagged particle.  On the lattices no particle may be flagged
    # (so corners and edges are checked); on the irregular sets most must not be.
    meth = METHODS[method]
    for degree in range(meth.degree + 1):
        for e, ratio, res in _monomial_errors(method, d, layout, degree):
            assert ratio <= 1.0, f"{method} misses the gradient of x^{e} (ratio {ratio:.3g})"
            flagged = int(np.count_nonzero(res.flag))
            if layout in ("nodes", "hex"):
                assert flagged == 0, f"{flagged} lattice particles flagged"
            else:
                assert flagged <= res.flag.size // 4, f"{flagged} of {res.flag.size} flagged"


@pytest.mark.parametrize("d,layout", REPRO_SETS, ids=[f"{d}d-{lay}" for d, lay in REPRO_SETS])
@pytest.mark.parametrize("method", [m for m in ND_METHODS if METHODS[m].order <= 3])
def test_negative_control_degree_plus_one_is_not_reproduced(method, d, layout):
    # The check above can fail: some monomial of degree Method.degree + 1 misses the
    # budget at some unflagged particle (sph: the constant; on a lattice by the
    # boundary, where symmetry no longer cancels the error), by more than 1e3 x FACTOR
    # x budget, far outside any round-off (measured: 7e8 at least).
    degree = METHODS[method].degree + 1
    worst = max(ratio for _, ratio, _ in _monomial_errors(method, d, layout, degree))
    assert worst > 1e3, f"{method} reproduces degree {degree}: ratio {worst:.3g}"


@pytest.mark.parametrize("method", ["rk4", "rk5", "rk6"])
def test_high_orders_reproduce_their_degree_in_2d(method):
    # rk4..rk6 run the same routine with larger tables.  A support radius of (p + 1) dx
    # (eta = (p + 1) / 2) leaves p + 1 distinct offsets per axis at a corner, so every
    # lattice particle is unisolvent for degree p (measured: none flagged, cond <= 3e8).
    meth = METHODS[method]
    x, vol, dx = particles("nodes", 2, 12)
    h = (meth.order + 1) / 2.0 * dx
    for e in monomials(2, meth.degree + 1):
        f, g = monomial(x, e)
        res = sphconv.gradient(method, x, vol, f, h)
        check_flag_contract(res, method)
        assert not res.flag.any(), (method, np.count_nonzero(res.flag))
        err = np.abs(res.grad - g).max(axis=1)
        ratio = float((err / (FACTOR * roundoff(res, x, f, h))).max())
        if sum(e) <= meth.degree:
            assert ratio <= 1.0, (method, e, ratio)
        elif e == (meth.degree + 1, 0):
            assert ratio > 1e3, (method, e, ratio)


# ------------------------------------------------------------------ invariances


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("method", CORE)
def test_rotation_invariance_on_random_sets(method, d):
    # Rotating the particles about the box centre (values f_j unchanged) rotates every
    # gradient: grad' = grad Q^T, within the round-off budget of both runs; the
    # neighbour counts and the flags do not change.
    x, vol, dx = particles("random", d, {2: 6, 3: 4}[d], seed=11)
    f, _ = smooth_field(x)
    h = 1.5 * dx
    q = rotation(d, seed=3)
    xr = np.ascontiguousarray((x - 0.5) @ q.T + 0.5)
    base = sphconv.gradient(method, x, vol, f, h)
    rot = sphconv.gradient(method, xr, vol, f, h)
    assert np.array_equal(rot.n_neighbours, base.n_neighbours)
    assert np.array_equal(rot.flag, base.flag)
    check_flag_contract(rot, method)
    where = base.flag == 0
    assert where.sum() >= x.shape[0] // 2
    bound = FACTOR * np.maximum(roundoff(base, x, f, h), roundoff(rot, xr, f, h))
    assert_within(rot.grad, base.grad @ q.T, bound, where, method)


@pytest.mark.parametrize("method", ND_METHODS)
def test_power_of_two_scaling_scales_the_gradient_exactly_in_2d(method):
    # Everything is computed in s = r / h and V / h^d, which a power-of-two change of
    # units leaves bit-identical (the cell grid too), so grad scales by exactly 1/lam
    # and cond and flags do not change: no absolute threshold anywhere.
    x, vol, dx = particles("jittered", 2, 6, seed=7)
    h = 2.0 * dx
    f, _ = smooth_field(x)
    base = sphconv.gradient(method, x, vol, f, h)
    for lam in (2.0 ** -30, 2.0 ** 30):
        res = sphconv.gradient(method, lam * x, lam * lam * vol, f, lam * h)
        assert np.array_equal(res.flag, base.flag), lam
        assert np.array_equal(res.grad * lam, base.grad, equal_nan=True), lam
        assert np.array_equal(res.cond, base.cond, equal_nan=True), lam


@pytest.mark.parametrize("case", CASES, ids=[_case_id(c) for c in CASES])
def test_the_agreement_budget_is_tight_at_the_typical_particle(case):
    # The gradients of the smooth field are O(1): the median FACTOR x budget over the
    # checked particles is below 1e-9 for every method but rk3 (measured <= 4e-10) and
    # below 1e-6 for rk3 (measured <= 6e-8: its moment matrices reach cond 1e8), so the
    # agreement tests are round-off checks, loose only where cond is large.
    x, vol, f, h = _case(*case)
    for method in CORE:
        res = sphconv.gradient(method, x, vol, f, h)
        median = float(np.median(FACTOR * roundoff(res, x, f, h)[res.flag == 0]))
        assert median < (1e-6 if method == "rk3" else 1e-9), (method, median)
