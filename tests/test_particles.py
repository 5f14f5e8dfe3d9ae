"""Particle layouts and volumes (sphconv.make_particles), against the module contract."""
from __future__ import annotations

import math

import numpy as np
import pytest

import sphconv

EPS = np.finfo(np.float64).eps
LAYOUTS = list(sphconv.LAYOUTS)
# (a, b, dx): the default domain, a symmetric one, and one where a + N dx rounds past b
# (0.1 + 3 * 0.2 == 0.7000000000000001 in float64).
DOMAINS = [(0.0, 2.0, 0.05), (-1.0, 1.0, 0.1), (0.1, 0.7, 0.2)]


def _n(a, b, dx):
    return int(round((b - a) / dx))


# Particle count per layout for N intervals, from the module docstring.  A layout added
# to the registry without an entry here fails test_every_layout_has_a_documented_count.
COUNT = {"nodes": 1, "cells": 0, "jittered": 1, "graded": 1, "random": 1, "pinched": 1}


def _expected_count(layout, n):
    return n + COUNT[layout]


def test_every_layout_has_a_documented_count():
    assert {"nodes", "cells", "jittered", "graded", "random"} <= set(LAYOUTS)
    missing = set(LAYOUTS) - set(COUNT)
    assert not missing, f"add the particle count of {missing} to COUNT in this file"


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("a,b,dx", DOMAINS)
def test_sorted_inside_domain_with_right_count(layout, a, b, dx):
    x, vol = sphconv.make_particles(layout, a, b, dx, seed=1)
    n = _n(a, b, dx)
    assert x.dtype == np.float64 and vol.dtype == np.float64
    assert x.size == vol.size == _expected_count(layout, n)
    assert np.all(np.diff(x) > 0), "positions must be strictly increasing"
    assert np.all(vol > 0)
    assert x[0] >= a and x[-1] <= b, (
        f"{layout} on [{a}, {b}]: x[0] = {x[0]!r}, x[-1] = {x[-1]!r} (contract: inside [a, b])")


@pytest.mark.parametrize("a,b,dx", DOMAINS + [(0.0, 2.0, 2.0 / 49)])
def test_jittered_nodes_keep_both_end_nodes_on_a_and_b(a, b, dx):
    # Contract: "the two end nodes stay on a and b".  [0, 2] with dx = 2/49 is a case
    # where a + N dx rounds to 1.9999999999999998 rather than b.
    x, _ = sphconv.make_particles("jittered", a, b, dx, seed=3)
    assert x[0] == a
    assert x[-1] == b, f"x[-1] = {x[-1]!r}, b = {b!r}"


def test_nodes_and_cells_positions():
    # Positions are a + i dx (nodes) and a + (i + 1/2) dx (cells); one rounding each,
    # so 2 eps relative to |x| <= 2 covers them.
    a, b, dx = 0.0, 2.0, 0.05
    x, _ = sphconv.make_particles("nodes", a, b, dx)
    np.testing.assert_allclose(x, a + dx * np.arange(41), rtol=0, atol=4 * EPS)
    xc, _ = sphconv.make_particles("cells", a, b, dx)
    np.testing.assert_allclose(xc, a + dx * (np.arange(40) + 0.5), rtol=0, atol=4 * EPS)


@pytest.mark.parametrize("layout", ["jittered", "random"])
def test_seeded_reproducibility(layout):
    x1, v1 = sphconv.make_particles(layout, 0.0, 2.0, 0.05, seed=11)
    x2, v2 = sphconv.make_particles(layout, 0.0, 2.0, 0.05, seed=11)
    x3, _ = sphconv.make_particles(layout, 0.0, 2.0, 0.05, seed=12)
    assert np.array_equal(x1, x2) and np.array_equal(v1, v2)
    assert not np.array_equal(x1, x3), "a different seed must give a different layout"


@pytest.mark.parametrize("layout", ["nodes", "cells", "graded"])
def test_deterministic_layouts_ignore_the_seed(layout):
    x1, _ = sphconv.make_particles(layout, 0.0, 2.0, 0.05, seed=1)
    x2, _ = sphconv.make_particles(layout, 0.0, 2.0, 0.05, seed=2)
    assert np.array_equal(x1, x2)


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("a,b,dx", DOMAINS)
def test_voronoi_volumes_sum_to_domain_length(layout, a, b, dx):
    # The half-gaps telescope to b - a; N + 1 rounded differences add up to at most about
    # (N + 1) eps |b|.
    x, vol = sphconv.make_particles(layout, a, b, dx, seed=2, volumes="voronoi")
    assert np.all(vol > 0)
    assert abs(vol.sum() - (b - a)) <= 4 * (x.size + 1) * EPS * max(abs(a), abs(b))
    # Each volume is the half-gap on either side, clipped to [a, b].
    mid = 0.5 * (x[1:] + x[:-1])
    edges = np.concatenate(([a], mid, [b]))
    np.testing.assert_allclose(vol, np.diff(edges), rtol=0, atol=8 * EPS * max(abs(a), abs(b)))


def test_uniform_volumes_convention():
    # docs/conventions.md / particles.py: V_j = dx; on nodes the sum is (N + 1) dx = b - a + dx (one
    # more particle than intervals); on cells it is N dx = b - a.  Sums of 41 equal
    # numbers: 41 eps relative.
    a, b, dx = 0.0, 2.0, 0.05
    n = 40
    x, vol = sphconv.make_particles("nodes", a, b, dx)
    assert np.all(vol == dx)
    assert vol.sum() == pytest.approx((n + 1) * dx, rel=64 * EPS)
    assert vol.sum() == pytest.approx(b - a + dx, rel=64 * EPS)
    xc, volc = sphconv.make_particles("cells", a, b, dx)
    assert np.all(volc == dx)
    assert volc.sum() == pytest.approx(b - a, rel=64 * EPS)


def test_default_volumes_per_layout():
    for layout in ("nodes", "cells"):
        _, vol = sphconv.make_particles(layout, 0.0, 2.0, 0.1)
        assert np.all(vol == 0.1)
    for layout in ("jittered", "graded", "random"):
        x, vol = sphconv.make_particles(layout, 0.0, 2.0, 0.1, seed=4)
        _, vor = sphconv.make_particles(layout, 0.0, 2.0, 0.1, seed=4, volumes="voronoi")
        assert np.array_equal(vol, vor)


@pytest.mark.parametrize("base", ["nodes", "cells"])
@pytest.mark.parametrize("jitter", [0.0, 0.1, 0.49])
def test_jitter_is_bounded_and_keeps_order(base, jitter):
    a, b, dx = 0.0, 2.0, 0.05
    x, _ = sphconv.make_particles("jittered", a, b, dx, seed=5, jitter=jitter, base=base)
    grid, _ = sphconv.make_particles(base, a, b, dx)
    assert x.size == grid.size
    # |shift| < jitter dx, plus one rounding of the sum.
    assert np.all(np.abs(x - grid) <= jitter * dx + 4 * EPS)
    if jitter == 0.0:
        assert np.array_equal(x, grid)
    else:
        # Not a tolerance: with 39+ independent U(-j, j) shifts the chance that none
        # exceeds j/2 is 2^-39; the seed is fixed anyway.
        assert np.max(np.abs(x - grid)) > 0.5 * jitter * dx, "jitter has no effect"
    assert np.all(np.diff(x) > 0)
    assert np.all((x >= a) & (x <= b))


@pytest.mark.parametrize("ratio", [1.0, 1.05, 0.9])
def test_graded_gaps_grow_geometrically(ratio):
    a, b, dx = 0.0, 2.0, 0.05
    x, _ = sphconv.make_particles("graded", a, b, dx, ratio=ratio)
    gaps = np.diff(x)
    assert gaps.size == 40, "N intervals, mean spacing dx"
    # The mean of the gaps telescopes to (b - a) / N: a few roundings of O(1) numbers
    # divided by 40, ~1e-15 relative; 1e-12 is a loose cap.
    assert gaps.mean() == pytest.approx(dx, rel=1e-12)
    # Successive gap ratios: each gap is a difference of two O(1) positions, so its
    # relative error is about eps / gap ~ 1e-14 here; 1e-10 is far above that.
    np.testing.assert_allclose(gaps[1:] / gaps[:-1], ratio, rtol=1e-10)
    assert x[0] == a and x[-1] == b


@pytest.mark.parametrize(
    "args,kwargs,match",
    [
        (("nodes", 0.0, 2.0, 0.3), {}, "whole number"),
        (("nodes", 0.0, 2.0, 0.0), {}, "dx must be positive"),
        (("nodes", 0.0, 2.0, -0.1), {}, "dx must be positive"),
        (("nodes", 0.0, 2.0, math.nan), {}, "dx must be finite"),
        (("nodes", 0.0, 2.0, math.inf), {}, "dx must be finite"),
        (("nodes", 0.0, math.nan, 0.1), {}, "b must be finite"),
        (("nodes", 2.0, 0.0, 0.1), {}, "empty or reversed"),
        (("nodes", 1.0, 1.0, 0.1), {}, "empty or reversed"),
        (("nodes", 0.0, 2.0, 3.0), {}, "larger than the domain"),
        (("node", 0.0, 2.0, 0.1), {}, "did you mean 'nodes'"),
        (("jittered", 0.0, 2.0, 0.1), {"jitter": 0.5}, "jitter must be in"),
        (("jittered", 0.0, 2.0, 0.1), {"jitter": -0.1}, "jitter must be in"),
        (("jittered", 0.0, 2.0, 0.1), {"base": "grid"}, "base must be"),
        (("graded", 0.0, 2.0, 0.1), {"ratio": 0.0}, "ratio must be"),
        (("graded", 0.0, 2.0, 0.1), {"ratio": math.nan}, "ratio must be"),
        (("nodes", 0.0, 2.0, 0.1), {"volumes": "equal"}, "volumes must be"),
    ],
)
def test_bad_arguments_raise_value_error_naming_the_problem(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        sphconv.make_particles(*args, **kwargs)


# ------------------------------------------------------------------ the registry


PARAM_SETS = {"jittered": [{"base": "nodes"}, {"base": "cells", "jitter": 0.1}]}


@pytest.mark.parametrize("layout", LAYOUTS)
def test_registry_count_is_the_number_of_particles_built(layout):
    entry = sphconv.particles.get_layout(layout)
    for params in PARAM_SETS.get(layout, [{}]):
        x, _ = sphconv.make_particles(layout, 0.0, 2.0, 0.05, seed=1, **params)
        assert x.size == entry.count(40, entry.check_params(params))


def test_layout_params_json_is_canonical():
    lay = sphconv.particles.get_layout("jittered")
    a = lay.params_json(jitter=0.25, base="nodes")
    assert a == lay.params_json(base="nodes", jitter=0.25) == lay.params_json() == (
        '{"base": "nodes", "jitter": 0.25}')
    assert lay.params_json(jitter=0) == '{"base": "nodes", "jitter": 0.0}'  # numbers as float
    assert sphconv.particles.get_layout("nodes").params_json() == "{}"
    with pytest.raises(ValueError, match="takes no parameter 'ratio'"):
        lay.params_json(ratio=1.1)
    with pytest.raises(ValueError, match="jitter must be"):
        lay.params_json(jitter=True)  # a bool is not a number (TOML has both)
    assert sphconv.particles.describe_layout_params(a) == "base=nodes, jitter=0.25"


def test_undeclared_parameter_is_refused_by_make_particles():
    with pytest.raises(ValueError, match="layout 'nodes' takes no parameter 'jitter'"):
        sphconv.make_particles("nodes", 0.0, 2.0, 0.1, jitter=0.1)


def test_a_new_layout_is_one_registry_entry(monkeypatch):
    """What the module docstring promises: one Layout entry, and make_particles, the
    particle count and the layout_params column all know the new layout."""
    from sphconv.particles import LAYOUTS as REGISTRY, Layout, LayoutEntry, LayoutParam
    from sphconv.run.study import Case

    def stretched(a, b, n, dx, rng, power):
        return a + (b - a) * (np.arange(n + 1) / n) ** power

    check = lambda v: float(v)  # noqa: E731 - a minimal check for the test
    form = Layout("stretched", stretched, "nodes mapped by t**power",
                  (LayoutParam("power", 1.5, check, "exponent of the map"),))
    # a 1D form for a name that has a box form: the one entry gains dim 1
    monkeypatch.setitem(REGISTRY, "stretched", LayoutEntry(
        "stretched", (form, *REGISTRY["stretched"].forms)))
    assert REGISTRY["stretched"].dims == (1, 2, 3)
    assert "stretched" in sphconv.LAYOUTS and sphconv.LAYOUTS["stretched"] is form
    x, vol = sphconv.make_particles("stretched", 0.0, 2.0, 0.1, power=2.0)
    assert x[0] == 0.0 and x[-1] == 2.0 and np.all(np.diff(x) > 0)
    # voronoi, the default off a grid: 21 half-gaps summed, each rounded once, so the
    # total is within ~21 eps = 4.7e-15 of b - a; 1e-14 leaves a factor of two.
    assert vol.sum() == pytest.approx(2.0, rel=1e-14)
    case = Case("f", "power", "{}", "sph", "cubic_spline", 2.0, 1.0, "stretched",
                REGISTRY["stretched"].form(1).params_json(power=2.0), 0, 1, ((0.0, 2.0),), 0.1,
                "voronoi", 1e12, "nan")
    assert case.layout_kwargs == {"power": 2.0} and case.n_particles == x.size
