"""The stress layouts in 2D and 3D (ball, stretched, pinched: sphconv/particles/box.py and
sphconv/particles/stress.py) and the error classes of every layout (``classify``),
against their docstrings and docs/conventions.md, 11.7."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import sphconv
from sphconv.particles import stress as particles_stress
from sphconv.limits import MAX_PARTICLES
from sphconv.particles import SpacingTooFine, box_ends, layout_param_defaults, n_intervals

ND = sphconv.particles.LAYOUTS_ND
LAYOUTS = sphconv.LAYOUTS  # the layouts of dim 1
# (layout, params) of every stress layout, with the parameters that change the set.
STRESS = [("ball", {}), ("stretched", {"aspect": 2.0}), ("stretched", {"aspect": 0.5}),
          ("pinched", {}), ("pinched", {"twins": "face"}), ("pinched", {"twins": "corner"}),
          ("pinched", {"twins": "all", "gap": 1e-6})]
# (a, b, dx) boxes: a common interval with even and odd interval counts, per-axis boxes
# (odd counts, a + n dx rounding past b on an axis: 0.1 + 3 * 0.2 = 0.7000000000000001).
BOXES = {2: [(0.0, 2.0, 0.25), (0.0, 2.0, 0.4), ((-1.0, 0.0), (1.0, 3.0), 0.5),
             ((0.1, 0.1), (0.7, 0.9), 0.2)],
         3: [(0.0, 1.0, 0.25), (0.0, 1.2, 0.2), ((-1.0, 0.0, 0.5), (1.0, 0.5, 1.5), 0.25),
             ((0.1, 0.1, 0.1), (0.7, 0.9, 0.5), 0.2)]}


def _box(a, b, d):
    return box_ends(a, b, d)


def _fits(layout, params, n):
    """Whether (layout, params) can be built on n (the stretched rule)."""
    try:
        ND[layout].check_size(n, ND[layout].check_params(params))
    except ValueError:
        return False
    return True


@pytest.mark.parametrize("d", [2, 3])
def test_count_equals_the_built_size_and_every_particle_is_inside_the_box(d):
    built = 0
    for (a, b, dx), (layout, params) in itertools.product(BOXES[d], STRESS):
        lo, hi = _box(a, b, d)
        n = n_intervals(lo, hi, dx, len(lo))
        if not _fits(layout, params, n):
            continue
        x, vol = sphconv.make_particles(layout, a, b, dx, dim=d, **params)
        what = (layout, params, a, b, dx)
        assert x.shape == (ND[layout].count(n, ND[layout].check_params(params)), d), what
        assert x.dtype == vol.dtype == np.float64 and x.flags.c_contiguous, what
        assert np.all(x >= np.array(lo)) and np.all(x <= np.array(hi)), what
        assert np.unique(x, axis=0).shape[0] == x.shape[0], what  # no two coincide
        built += 1
    assert built >= 20  # the stretched rule leaves out some boxes, not most


def _ball_by_brute_force(n):
    """Nodes i (axis 0 fastest) with |i - n/2| <= min(n)/2, in exact rationals (x 2)."""
    m = min(n)
    idx = itertools.product(*(range(k + 1) for k in reversed(n)))
    return [i[::-1] for i in idx if sum((2 * c - k) ** 2 for c, k in zip(i[::-1], n)) <= m * m]


def test_ball_count_is_exact_against_brute_force():
    shapes = [(n0, n1) for n0 in range(2, 12) for n1 in range(2, 12)]
    shapes += [(n0, n1, n2) for n0 in (2, 3, 6, 7) for n1 in (2, 5, 6) for n2 in (3, 4, 9)]
    shapes += [(40, 41), (3, 64), (17, 18, 19)]
    for n in shapes:
        assert particles_stress.ball_count(n) == len(_ball_by_brute_force(n)), n


@pytest.mark.parametrize("d", [2, 3])
def test_ball_is_the_nodes_inside_the_inscribed_ball(d):
    for a, b, dx in BOXES[d]:
        lo, hi = _box(a, b, d)
        x, vol = sphconv.make_particles("ball", a, b, dx, dim=d)
        nodes, _ = sphconv.make_particles("nodes", a, b, dx, dim=d)
        # every ball particle is a node, bit for bit, in the nodes' order
        pos = {tuple(p): i for i, p in enumerate(nodes.tolist())}
        where = [pos[tuple(p)] for p in x.tolist()]
        assert where == sorted(where), (a, b, dx)
        # and the nodes kept are those within R of the centre, to the rounding of the
        # positions (1e-12 relative of R: far below the gap to the next node shell)
        centre, r_ball = (np.array(lo) + hi) / 2, min(np.array(hi) - lo) / 2
        dist = np.linalg.norm(nodes - centre, axis=1)
        inside = dist <= r_ball * (1 + 1e-12)
        assert inside.sum() == x.shape[0] and np.array_equal(np.flatnonzero(inside), where)
        assert np.all(vol == dx ** d)


def test_ball_classify_against_the_distance_to_the_sphere():
    a, b, dx = (0.0, -1.0), (3.0, 1.0), 0.1  # not a square: R = 1, centre (1.5, 0)
    x, _ = sphconv.make_particles("ball", a, b, dx, dim=2)
    for radius in (0.13, 0.2, 0.35):
        cls = ND["ball"].classify(x, a, b, radius)
        assert cls.dtype == np.int8 and cls.shape == (x.shape[0],)
        gap = 1.0 - np.hypot(x[:, 0] - 1.5, x[:, 1])
        # a gap within 1e-9 of the radius only touches (sphconv.particles.registry.TOUCH)
        assert np.array_equal(cls, (gap < radius - 1e-9 * radius).astype(np.int8)), radius
        assert set(np.unique(cls)) == {0, 1}  # both classes, never edge_corner
    # The box rule would call the particles near (1.5, +-1) face and more: the ball's
    # own rule is not the box's.
    box_rule = LAYOUTS["nodes"].classify(x, a, b, 0.35)
    assert not np.array_equal(box_rule, ND["ball"].classify(x, a, b, 0.35))
    assert ND["ball"].classify(x, a, b, 10.0).min() == 1  # a support larger than R


def test_ball_refuses_too_few_intervals_and_huge_sizes_before_building():
    with pytest.raises(ValueError, match="at least 2 intervals on every axis"):
        sphconv.make_particles("ball", 0.0, 1.0, 1.0, dim=2)
    # 2^16 intervals per axis in 3D: at least 37837^3 = 5e13 particles, refused at once
    with pytest.raises(SpacingTooFine, match="more than the 2,147,483,648 allowed"):
        ND["ball"].check_size((2**16,) * 3, {})
    ND["ball"].check_size((2**10,) * 3, {})  # 5.6e8 particles: allowed, counted exactly
    assert 0.5 * MAX_PARTICLES > particles_stress.ball_count((2**10,) * 3) > 5e8


# ------------------------------------------------------------------ classify: the box rule


def test_1d_classes_agree_exactly_with_the_interior_rule():
    rng = np.random.default_rng(3)
    a, b, radius = 0.0, 2.0, 0.25
    # particles at exactly radius from an end (a touching ball is interior), just inside
    # and outside it, and random ones; also a support wider than the domain
    x = np.concatenate(([0.0, 0.25, np.nextafter(0.25, 0), 1.75, np.nextafter(1.75, 2), 2.0],
                        rng.uniform(a, b, 200)))
    for lay in LAYOUTS.values():
        for r in (radius, 1.5):
            cls = lay.classify(x, a, b, r)
            assert cls.dtype == np.int8 and cls.shape == x.shape
            interior = (x - a >= r) & (b - x >= r)
            assert np.array_equal(cls == 0, interior)
            assert np.array_equal(cls, (x - a < r).astype(np.int8) + (b - x < r))
    assert LAYOUTS["nodes"].classify(x[:6], a, b, radius).tolist() == [1, 0, 1, 0, 1, 1]


@pytest.mark.parametrize("d", [2, 3])
def test_box_classes_count_the_faces_crossed_capped_at_2(d):
    lo, hi = (0.0, -1.0, 0.5)[:d], (2.0, 1.0, 1.5)[:d]
    x, _ = sphconv.make_particles("jittered", lo, hi, 0.125, dim=d, seed=4)
    radius = 0.3
    faces = np.zeros(x.shape[0], dtype=int)
    for k in range(d):
        faces += (x[:, k] - lo[k] < radius).astype(int) + (hi[k] - x[:, k] < radius)
    for name in ("nodes", "jittered", "stretched", "pinched"):
        cls = ND[name].classify(x, lo, hi, radius)
        assert cls.dtype == np.int8 and np.array_equal(cls, np.minimum(faces, 2)), name
    assert set(np.unique(faces)) == set(range(d + 1))  # 3 faces at a 3D corner: class 2


# ------------------------------------------------------------------ stretched


@pytest.mark.parametrize("d", [2, 3])
def test_stretched_spacing_is_dx_on_axis_0_and_aspect_dx_on_the_others(d):
    for aspect in (2.0, 5.0, 0.5):
        x, vol = sphconv.make_particles("stretched", 0.0, 2.0, 0.1, dim=d, aspect=aspect)
        for k in range(d):
            step = 0.1 if k == 0 else aspect * 0.1
            coords = np.unique(x[:, k])
            assert coords[0] == 0.0 and coords[-1] == 2.0
            assert coords.size == round(2.0 / step) + 1, (aspect, k)
            # spacings to the rounding of a + i step (1e-12 relative of the step)
            assert np.allclose(np.diff(coords), step, rtol=1e-12, atol=0), (aspect, k)
        assert np.all(vol == 0.1 * (aspect * 0.1) ** (d - 1))
    assert ND["stretched"].uniform_volume(0.1, 2, {"aspect": 3.0}) == 0.1 * (3.0 * 0.1)
    with pytest.raises(ValueError, match="depends on aspect"):
        ND["stretched"].cell_volume(0.1, 2)


def test_stretched_refuses_an_axis_that_is_no_whole_number_of_its_spacing():
    with pytest.raises(ValueError, match=r"axis 1 holds 20 intervals of dx, i.e. 6.66667 of "
                                         r"its own spacing aspect \* dx; it must hold a whole"):
        sphconv.make_particles("stretched", 0.0, 2.0, 0.1, dim=2, aspect=3.0)
    with pytest.raises(ValueError, match="axis 2 holds 4 intervals"):
        sphconv.make_particles("stretched", (0, 0, 0), (1, 2, 1), 0.25, dim=3, aspect=8.0)
    with pytest.raises(ValueError, match="stretched aspect must be a positive"):
        sphconv.make_particles("stretched", 0.0, 2.0, 0.1, dim=2, aspect=0.0)


# ------------------------------------------------------------------ pinched


@pytest.mark.parametrize("d", [2, 3])
def test_pinched_twins_sit_gap_dx_from_their_nodes(d):
    dx = 0.125
    nodes, _ = sphconv.make_particles("nodes", 0.0, 2.0, dx, dim=d)
    for gap in (1e-12, 1e-6, 0.5):
        x, vol = sphconv.make_particles("pinched", 0.0, 2.0, dx, dim=d, gap=gap, twins="all")
        assert np.array_equal(x[:-3], nodes) and x.shape[0] == nodes.shape[0] + 3
        twins = x[-3:]
        # each twin's node: the centre (1, .., 1), the face centre (0, 1, ..), the corner 0
        at = np.array([[1.0] * d, [0.0] + [1.0] * (d - 1), [0.0] * d])
        dist = np.linalg.norm(twins - at, axis=1)
        # gap dx to the rounding of the twin's coordinates: sqrt(d) ulp(1) = 4e-16 at most,
        # relative to gap dx = 1.25e-13 that is 0.4%
        assert np.all(np.abs(dist - gap * dx) <= math.sqrt(d) * 2.3e-16), (gap, dist)
        assert np.all(twins > at), "the twins move into the box"
        assert np.all(vol == dx ** d)
    # the twin pair is the nearest pair of the set, gap dx apart to the rounding of the
    # twin's coordinates (sqrt(3) ulp(1) < 4e-16, as above); the next pair is the twin
    # and a neighbour of its node, at least dx - gap dx apart (to 1e-12 relative)
    x, _ = sphconv.make_particles("pinched", 0.0, 1.0, 0.25, dim=d, gap=1e-6)
    dist = np.linalg.norm(x[:, None] - x[None], axis=2)
    np.fill_diagonal(dist, np.inf)
    assert abs(dist.min() - 0.25e-6) <= 4e-16
    assert np.sort(dist, axis=None)[2] >= 0.25 * (1 - 1e-6) * (1 - 1e-12)


def test_pinched_refuses_twins_the_float64_grid_cannot_separate_and_few_intervals():
    with pytest.raises(ValueError, match="below the float64 resolution"):
        sphconv.make_particles("pinched", 1e6, 1e6 + 2, 0.1, dim=2, gap=1e-12)
    with pytest.raises(ValueError, match="at least 2 intervals on every axis"):
        sphconv.make_particles("pinched", (0, 0), (1, 2), 1.0, dim=2)
    with pytest.raises(ValueError, match="pinched twins must be one of 'centre', 'face'"):
        sphconv.make_particles("pinched", 0.0, 1.0, 0.25, dim=2, twins="middle")


def test_parameter_names_are_one_set_across_dims():
    names = layout_param_defaults()
    assert names["gap"] == LAYOUTS["pinched"].check_params({})["gap"] == 1e-12
    assert names["aspect"] == 4.0 and names["twins"] == "centre"
    assert list(names)[:4] == list(layout_param_defaults(1))
    assert ND["pinched"].params_json(twins="all") == '{"gap": 1e-12, "twins": "all"}'


# ------------------------------------------------------------------ the gradients run


_RUNS = [("ball", {}, 0.1), ("stretched", {"aspect": 2.0}, 0.1),
         ("pinched", {"twins": "all"}, 0.1), ("pinched", {"twins": "all", "gap": 1e-6}, 0.1)]


@pytest.mark.parametrize("method", ["kgc", "rk2"])
def test_gradients_on_stress_layouts_are_finite_or_flagged(method):
    """2D, a few hundred particles, eta 1 and 2: a NaN only where a flag says why, and a
    linear field's gradient to round-off at every unflagged particle (both methods
    reproduce degree 1; 1e-11 is 1e5 eps, far above the round-off at the condition
    numbers met here, at most ~1e3, far below any real error)."""
    checked = 0
    for layout, params, dx in _RUNS:
        x, vol = sphconv.make_particles(layout, 0.0, 2.0, dx, dim=2, **params)
        f = 0.3 + 1.5 * x[:, 0] - 0.7 * x[:, 1]
        for eta in (1.0, 2.0):
            res = sphconv.gradient(method, x, vol, f, eta * dx)
            flagged = res.flag != 0
            what = (layout, params, method, eta)
            assert np.all(np.isfinite(res.grad[~flagged])), what
            assert np.all(np.isnan(res.grad[flagged])), what
            err = np.abs(res.grad[~flagged] - [1.5, -0.7])
            assert err.size == 0 or err.max() < 1e-11, (what, err.max())
            checked += err.size
            if eta == 2.0 and layout != "stretched":
                assert not flagged.any(), what
    assert checked > 1000  # the reproduction was checked on many unflagged particles
