"""Particles in a box in d = 2 and 3 (sphconv.make_particles(dim=d), sphconv/particles/box.py),
against the module contract and docs/conventions.md, 11.4."""
from __future__ import annotations

import hashlib
import itertools
import math

import numpy as np
import pytest

import sphconv
import sphconv.api
from sphconv.particles import box as particles_nd
from sphconv.limits import MAX_PARTICLES
from sphconv.particles import SpacingTooFine

EPS = np.finfo(np.float64).eps
# The stress layouts (ball, stretched, pinched) have tests of their own:
# tests/test_particles_nd_stress.py.
STRESS_LAYOUTS = ("ball", "stretched", "pinched")
ND_LAYOUTS = [k for k in sphconv.LAYOUTS_ND if k not in STRESS_LAYOUTS]
# (layout, params) per dim, every layout and both jitter bases.
CASES = {d: [(lay, {}) for lay in ND_LAYOUTS if d in sphconv.LAYOUTS_ND[lay].dims
             and lay != "jittered"] + [("jittered", {}), ("jittered", {"base": "cells"}),
                                       ("jittered", {"jitter": 0.45})]
         for d in (2, 3)}
# (a, b, dx) per dim: a common interval, per-axis boxes, and one where a + n dx rounds past
# b on an axis (0.1 + 3 * 0.2 == 0.7000000000000001 in float64).
BOXES = {2: [(0.0, 2.0, 0.25), ((-1.0, 0.0), (1.0, 3.0), 0.5), ((0.1, 0.0), (0.7, 1.0), 0.2)],
         3: [(0.0, 1.0, 0.25), ((-1.0, 0.0, 0.5), (1.0, 0.5, 1.5), 0.25),
             ((0.1, 0.1, 0.0), (0.7, 0.7, 0.4), 0.2)]}


def _axes(a, b, d):
    a = (float(a),) * d if np.ndim(a) == 0 else tuple(map(float, a))
    b = (float(b),) * d if np.ndim(b) == 0 else tuple(map(float, b))
    return a, b


def _n(a, b, dx):
    return [int(round((hi - lo) / dx)) for lo, hi in zip(a, b)]


def _hex_rows_by_counting(n_y):
    """Rows j = 0, 1, ... with j dy <= n_y dx (dx = 1), counted one by one (the row that
    lands within 1e-9 relative of the top face counts)."""
    dy = math.sqrt(3.0) / 2.0
    j = 0
    while (j + 1) * dy <= n_y * (1 + 1e-9):
        j += 1
    return j + 1


def _expected_count(layout, params, n):
    if layout == "hex":
        rows = _hex_rows_by_counting(n[1])
        return (rows + 1) // 2 * (n[0] + 1) + rows // 2 * n[0]
    if layout == "cells" or params.get("base") == "cells":
        return math.prod(n)
    return math.prod(k + 1 for k in n)


def _case_ids(case):
    lay, params = case
    return lay + "".join(f"-{k}={v}" for k, v in params.items())


# ------------------------------------------------------------------ counts, box, shape


@pytest.mark.parametrize("d", [2, 3])
def test_every_nd_layout_is_covered_here(d):
    assert {"nodes", "cells", "jittered", "random"} <= set(ND_LAYOUTS)
    assert ("hex" in ND_LAYOUTS) and sphconv.LAYOUTS_ND["hex"].dims == (2,)
    assert {lay for lay, _ in CASES[d]} | set(STRESS_LAYOUTS) == {
        k for k, v in sphconv.LAYOUTS_ND.items() if d in v.dims}


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("box", range(3))
def test_count_shape_dtype_and_every_particle_inside_the_box(d, box):
    a, b, dx = BOXES[d][box]
    lo, hi = _axes(a, b, d)
    n = _n(lo, hi, dx)
    for layout, params in CASES[d]:
        x, vol = sphconv.make_particles(layout, a, b, dx, dim=d, seed=1, **params)
        what = f"{layout} {params} on {a}..{b}"
        assert x.dtype == np.float64 and vol.dtype == np.float64, what
        assert x.flags.c_contiguous and x.ndim == 2 and x.shape[1] == d, what
        assert x.shape[0] == vol.shape[0] == _expected_count(layout, params, n), what
        entry = sphconv.LAYOUTS_ND[layout]
        assert entry.count(tuple(n), entry.check_params(params)) == x.shape[0], what
        assert np.all(np.isfinite(x)) and np.all(vol > 0), what
        assert np.all(x >= np.array(lo)) and np.all(x <= np.array(hi)), (
            f"{what}: outside the box by {max(np.max(lo - x), np.max(x - hi))!r}")
        # No two particles coincide.
        assert np.unique(x, axis=0).shape[0] == x.shape[0], what


def test_parameters_are_layout_params_sharing_the_1d_names_and_defaults():
    # A study file names a layout parameter once for every layout (one scene key), so an
    # nD parameter with a 1D name must keep the 1D default; the checks are the 1D ones.
    one_d = sphconv.particles.layout_param_defaults(1)
    for lay in sphconv.LAYOUTS_ND.values():
        for p in lay.params:
            assert isinstance(p, sphconv.particles.LayoutParam), (lay.name, p)
            assert one_d.get(p.name, p.default) == p.default, (lay.name, p.name)
    assert sphconv.LAYOUTS_ND["jittered"].check_params({}) == {"jitter": 0.25, "base": "nodes"}
    assert (sphconv.LAYOUTS_ND["jittered"].params_json(jitter=0.1, base="cells")
            == sphconv.LAYOUTS["jittered"].params_json(base="cells", jitter=0.1))


def test_scalar_ends_are_the_same_as_one_per_axis():
    for d in (2, 3):
        for layout, params in CASES[d]:
            x1, v1 = sphconv.make_particles(layout, 0.0, 1.0, 0.25, dim=d, seed=4, **params)
            x2, v2 = sphconv.make_particles(layout, [0.0] * d, np.ones(d), 0.25, dim=d,
                                            seed=4, **params)
            assert np.array_equal(x1, x2) and np.array_equal(v1, v2), (layout, params, d)


def test_per_axis_domain_spans_each_axis():
    a, b, dx = (-1.0, 0.0, 2.0), (1.0, 0.5, 3.0), 0.25
    x, _ = sphconv.make_particles("nodes", a, b, dx, dim=3)
    assert x.shape == (9 * 3 * 5, 3)
    assert np.array_equal(x.min(axis=0), a) and np.array_equal(x.max(axis=0), b)
    x, _ = sphconv.make_particles("random", a, b, dx, dim=3, seed=2)
    # 135 uniform draws per axis: each axis' spread must reach most of its own interval
    # (the chance that 135 draws miss 40% of an interval is below 0.8^135 ~ 1e-13).
    span = x.max(axis=0) - x.min(axis=0)
    assert np.all(span > 0.6 * (np.array(b) - np.array(a))), span
    assert np.all(span <= np.array(b) - np.array(a))


# ------------------------------------------------------------------ lattices


def _axis_nodes(lo, hi, n, dx):
    c = lo + dx * np.arange(n + 1, dtype=np.float64)
    c[-1] = hi
    return c


@pytest.mark.parametrize("d", [2, 3])
def test_nodes_and_cells_positions_are_exact_axis_0_fastest(d):
    a, b, dx = BOXES[d][2]  # the box where a + n dx rounds past b on an axis
    lo, hi = _axes(a, b, d)
    n = _n(lo, hi, dx)
    x, _ = sphconv.make_particles("nodes", a, b, dx, dim=d)
    xc, _ = sphconv.make_particles("cells", a, b, dx, dim=d)
    nodes = [_axis_nodes(lo[k], hi[k], n[k], dx) for k in range(d)]
    cells = [lo[k] + dx * (np.arange(n[k], dtype=np.float64) + 0.5) for k in range(d)]
    for pts, coords in ((x, nodes), (xc, cells)):
        shape = [c.size for c in coords]
        p = 0
        for idx in itertools.product(*(range(s) for s in reversed(shape))):
            idx = idx[::-1]  # axis 0 fastest
            want = [coords[k][idx[k]] for k in range(d)]
            assert pts[p].tolist() == want, (p, pts[p], want)
            p += 1
    # The last node of every axis is b_k exactly (0.1 + 3 * 0.2 would not be 0.7).
    assert np.array_equal(x.max(axis=0), hi)


def test_hex_rows_spacing_and_shifts():
    a, b, dx = (0.0, -1.0), (2.0, 1.0), 0.1
    x, vol = sphconv.make_particles("hex", a, b, dx, dim=2)
    dy = dx * math.sqrt(3.0) / 2.0
    ys = np.unique(x[:, 1])
    rows = _hex_rows_by_counting(20)
    assert ys.size == rows == 24  # 23 dy = 1.992 <= 2 < 24 dy
    assert np.array_equal(ys, a[1] + np.arange(rows) * dy), "rows y_j = a + j dy"
    assert ys[-1] < b[1], "the top row in general is not on the face"
    for j, y in enumerate(ys):
        xs = x[x[:, 1] == y, 0]
        if j % 2 == 0:
            assert np.array_equal(xs, _axis_nodes(0.0, 2.0, 20, dx)), j  # both x faces
        else:
            assert np.array_equal(xs, dx * (np.arange(20) + 0.5)), j  # shifted by dx/2
    # Hexagonal: every particle's nearest neighbours are dx away, and a particle away from
    # the box has exactly six of them (to round-off: 1e-12 relative of dx, far below the
    # next shell at sqrt(3) dx).
    dist = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(dist, np.inf)
    assert np.allclose(dist.min(axis=1), dx, rtol=1e-12, atol=0)
    inside = np.all((x > np.array(a) + 2 * dx) & (x < np.array(b) - 2 * dx), axis=1)
    assert inside.sum() > 100
    assert np.all((np.abs(dist[inside] - dx) < 1e-12 * dx).sum(axis=1) == 6)
    assert np.all(vol == dx * dy)


def test_hex_row_landing_on_the_top_face_within_1e_9_counts():
    # 2 * 51409 / sqrt(3) = 59361.99998: 3.8e-10 (relative) below a whole number, so row
    # J = 59362 lies on the top face to within 1e-9 and counts; it is set to b exactly.
    # One interval along x keeps the set small (89 044 particles).
    n_y = 51409
    ratio = 2 * n_y / math.sqrt(3)
    assert 0 < round(ratio) - ratio <= 1e-9 * ratio
    assert particles_nd.hex_rows(n_y) == round(ratio) + 1 == _hex_rows_by_counting(n_y)
    assert particles_nd.hex_rows(20) == 24 and particles_nd.hex_rows(1) == 2
    x, _ = sphconv.make_particles("hex", (0.0, 0.0), (1.0, float(n_y)), 1.0, dim=2)
    ys = np.unique(x[:, 1])
    assert ys.size == round(ratio) + 1
    assert ys[-1] == n_y and np.all(x[:, 1] <= n_y)
    assert x.shape[0] == sphconv.LAYOUTS_ND["hex"].count((1, n_y), {})


# ------------------------------------------------------------------ jittered


def _jittered_against_nodes(d, jitter, seed, box=0):
    a, b, dx = BOXES[d][box]
    x, _ = sphconv.make_particles("jittered", a, b, dx, dim=d, seed=seed, jitter=jitter)
    nodes, _ = sphconv.make_particles("nodes", a, b, dx, dim=d)
    lo, hi = _axes(a, b, d)
    return x, nodes, np.array(lo), np.array(hi), dx


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("box", range(3))
def test_jittered_face_particles_stay_on_their_faces_and_move_along_them(d, box):
    jitter = 0.3
    x, nodes, lo, hi, dx = _jittered_against_nodes(d, jitter, seed=5, box=box)
    on_face = (nodes == lo) | (nodes == hi)  # per component
    assert np.array_equal(x[on_face], nodes[on_face]), "a normal component moved"
    free = ~on_face
    face = on_face.any(axis=1)
    # Every face particle with an axis it does not touch moved along every such axis
    # (a uniform draw is exactly 0 with probability 0); corners did not move at all.
    moved = x != nodes
    assert np.array_equal(moved[face] , free[face])
    corner = on_face.all(axis=1)
    assert corner.sum() == 2 ** d and np.array_equal(x[corner], nodes[corner])
    assert (face & ~corner).sum() > 0
    # Every displacement within jitter dx (plus the rounding of x + shift: a few ulp of
    # the coordinate).
    bound = jitter * dx + 4 * EPS * max(np.abs(lo).max(), np.abs(hi).max())
    assert np.all(np.abs(x - nodes) <= bound)


@pytest.mark.parametrize("d", [2, 3])
def test_jittered_interior_displacements_fill_the_jitter_range(d):
    # Negative control of the bound above: the largest shift reaches close to jitter dx,
    # so the bound is not met trivially by a tiny shift.  3D: 125 x 3 draws; 2D: 81 x 2
    # on a finer box.  P(max of m uniform |draws| < 0.9 j) = 0.9^m < 1e-7 for m >= 162.
    a, b, dx = (0.0, 1.0, 0.125) if d == 2 else (0.0, 1.0, 0.25)
    for jitter in (0.1, 0.45):
        x, _ = sphconv.make_particles("jittered", a, b, dx, dim=d, seed=9, jitter=jitter)
        nodes, _ = sphconv.make_particles("nodes", a, b, dx, dim=d)
        interior = np.all((nodes > a) & (nodes < b), axis=1)
        shift = np.abs(x - nodes)[interior] / dx
        assert np.all(shift <= jitter * (1 + 1e-12)) and shift.max() > 0.9 * jitter
    x0, _ = sphconv.make_particles("jittered", a, b, dx, dim=d, seed=9, jitter=0.0)
    assert np.array_equal(x0, nodes)


@pytest.mark.parametrize("d", [2, 3])
def test_jittered_cells_move_every_component_and_stay_inside(d):
    a, b, dx = BOXES[d][1]
    x, _ = sphconv.make_particles("jittered", a, b, dx, dim=d, seed=2, base="cells",
                                  jitter=0.45)
    cells, _ = sphconv.make_particles("cells", a, b, dx, dim=d)
    lo, hi = _axes(a, b, d)
    assert np.all(x != cells)
    assert np.all(np.abs(x - cells) <= 0.45 * dx * (1 + 1e-12))
    assert np.all((x > np.array(lo)) & (x < np.array(hi)))


# ------------------------------------------------------------------ seeds


@pytest.mark.parametrize("d", [2, 3])
def test_seeded_layouts_reproduce_and_depend_on_the_seed(d):
    for layout, params in CASES[d]:
        x1, _ = sphconv.make_particles(layout, 0.0, 1.0, 0.25, dim=d, seed=7, **params)
        x2, _ = sphconv.make_particles(layout, 0.0, 1.0, 0.25, dim=d, seed=7, **params)
        x3, _ = sphconv.make_particles(layout, 0.0, 1.0, 0.25, dim=d, seed=8, **params)
        assert np.array_equal(x1, x2), (layout, params)
        assert sphconv.LAYOUTS_ND[layout].seeded == (not np.array_equal(x1, x3)), (
            layout, params, "seeded layouts change with the seed, the others do not")
    assert {k for k, v in sphconv.LAYOUTS_ND.items() if v.seeded} == {"jittered", "random"}


# ------------------------------------------------------------------ volumes


@pytest.mark.parametrize("d", [2, 3])
def test_uniform_volumes_are_the_lattice_volume(d):
    dx = 0.25
    for layout, params in CASES[d]:
        for volumes in (None, "uniform"):
            _, vol = sphconv.make_particles(layout, 0.0, 1.0, dx, dim=d, seed=1,
                                            volumes=volumes, **params)
            want = dx * dx * math.sqrt(3.0) / 2.0 if layout == "hex" else dx ** d
            assert np.all(vol == want), (layout, params, volumes)


# Brute force W_d (docs/conventions.md, 11.3): sigma_d / h^d w(q); a kappa override
# stretches the shape, W = sigma_d s^d / h^d w(s q) with s = kappa / kappa_new.
def _cubic(q):
    return np.where(q < 1, 1 - 1.5 * q**2 + 0.75 * q**3, np.where(q < 2, 0.25 * (2 - q)**3, 0.0))


def _quintic(q):
    def t(c):
        return np.where(q < c, (c - q) ** 5, 0.0)
    return t(3) - 6 * t(2) + 15 * t(1)


def _wendland_c2(q):  # the d >= 2 form
    return np.where(q < 2, (1 - q / 2) ** 4 * (2 * q + 1), 0.0)


PI = math.pi
SHAPES = {"cubic_spline": (_cubic, 2.0, {1: 2 / 3, 2: 10 / (7 * PI), 3: 1 / PI}),
          "quintic_spline": (_quintic, 3.0, {1: 1 / 120, 2: 7 / (478 * PI),
                                              3: 1 / (120 * PI)}),
          "wendland_c2": (_wendland_c2, 2.0, {2: 7 / (4 * PI), 3: 21 / (16 * PI)})}


def brute_kernel_sums(x, h, kernel="cubic_spline", kappa=None):
    """sum_j W_ij over every pair, O(N^2), straight from docs/conventions.md, 11.3."""
    x = np.asarray(x, dtype=np.float64)
    pts = x[:, None] if x.ndim == 1 else x
    d = pts.shape[1]
    w, kap, sigma = SHAPES[kernel]
    s = 1.0 if kappa is None else kap / kappa
    q = np.sqrt(((pts[:, None, :] - pts[None, :, :]) ** 2).sum(-1)) / h
    return (sigma[d] * s ** d / h ** d * w(s * q)).sum(axis=1)


def _has_kernel_sums():
    try:
        import sphconv.api  # noqa: F401
    except ImportError:
        return hasattr(sphconv.api, "kernel_sums")
    return True


@pytest.fixture
def kernel_sums():
    """sphconv.api.kernel_sums."""
    ks = getattr(sphconv.api, "kernel_sums", None)
    if ks is None:
        ks = pytest.importorskip("sphconv.api").kernel_sums
    return ks


def test_shepard_volumes_are_one_over_the_kernel_sum(monkeypatch):
    # The wiring, with the brute-force sum standing in for sphconv.api.kernel_sums: V_i
    # = 1 / sum_j W_ij exactly, the arguments passed through, in 1D, 2D and 3D.
    calls = []

    def fake(x, h, kernel="cubic_spline", kappa=None):
        calls.append((np.shape(x), h, kernel, kappa))
        return brute_kernel_sums(x, h, kernel, kappa)

    monkeypatch.setattr(sphconv.api, "kernel_sums", fake)
    for d, layout, kw in ((1, "jittered", {}), (2, "hex", {"kernel": "quintic_spline"}),
                          (3, "random", {"kappa": 2.5})):
        x, vol = sphconv.make_particles(layout, 0.0, 1.0, 0.25, dim=d, seed=3,
                                        volumes="shepard", h=0.35, **kw)
        assert np.array_equal(vol, 1.0 / brute_kernel_sums(x, 0.35, **kw)), (d, layout)
        assert calls[-1] == (x.shape, 0.35, kw.get("kernel", "cubic_spline"),
                             kw.get("kappa"))
    x1, v1 = sphconv.make_particles("nodes", 0.0, 1.0, 0.25)
    x2, _ = sphconv.make_particles("nodes", 0.0, 1.0, 0.25, volumes="shepard", h=0.3)
    assert np.array_equal(x1, x2) and np.all(v1 == 0.25), "the 1D default stays uniform"


@pytest.mark.parametrize("d,kernel,kappa", [(1, "cubic_spline", None),
                                            (2, "cubic_spline", None),
                                            (2, "quintic_spline", None),
                                            (2, "wendland_c2", None),
                                            (2, "cubic_spline", 2.7),
                                            (3, "cubic_spline", None),
                                            (3, "wendland_c2", 1.5)])
def test_shepard_volumes_match_a_brute_force_sum(kernel_sums, d, kernel, kappa):
    # Small sets (<= 216 particles), jittered and random, so that pairs sit at every
    # distance.  A sum of at most N positive terms: relative error below N eps, 1e-12.
    for layout in ("jittered", "random"):
        x, vol = sphconv.make_particles(layout, 0.0, 1.0, 0.2, dim=d, seed=11,
                                        volumes="shepard", h=0.27, kernel=kernel,
                                        kappa=kappa)
        want = 1.0 / brute_kernel_sums(x, 0.27, kernel, kappa)
        np.testing.assert_allclose(vol, want, rtol=1e-12, atol=0,
                                   err_msg=f"{layout} d={d} {kernel} kappa={kappa}")


# The number density of an infinite lattice differs from 1 / dx^d by the lattice sum's
# quadrature error.  Scanning eta = h / dx over [1.3, 3] in steps of 0.01 (brute force, as
# below) gives at most 3.5e-3 for the cubic spline in 2D (at eta = 1.52) and 2.8e-3 in 3D
# (at eta = 1.31); 1.6e-4 for the quintic spline.  (Wendland C2 reaches 1.0e-2 at eta =
# 1.3: it is not a partition of unity on a lattice.)  So 5e-3 bounds the cubic spline for
# every eta >= 1.3; below 1.3 it need not hold.
LATTICE_TOL = 5e-3


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("eta", [1.3, 1.52, 2.0])
def test_shepard_volume_of_an_interior_node_is_close_to_dx_d(d, eta):
    # The centre node of 9 per axis is 4 dx from every face, and its support radius
    # kappa h = 2 eta dx <= 4 dx: it sees the whole infinite-lattice sum.
    dx = 0.125
    x = np.stack(np.meshgrid(*[np.arange(-4, 5) * dx] * d, indexing="ij"), -1).reshape(-1, d)
    centre = int(np.argmin((x ** 2).sum(1)))
    dev = brute_kernel_sums(x, eta * dx)[centre] * dx ** d - 1
    assert abs(dev) < LATTICE_TOL, dev
    assert abs(dev) > 1e-6, "a lattice sum is not exact: a zero here means a wrong sum"
    if _has_kernel_sums():  # the same through make_particles, on [0, 1]
        pts, vol = sphconv.make_particles("nodes", 0.0, 1.0, dx, dim=d, volumes="shepard",
                                          h=eta * dx)
        mid = int(np.argmin(((pts - 0.5) ** 2).sum(1)))
        assert abs(vol[mid] / dx ** d - 1) < LATTICE_TOL
        np.testing.assert_allclose(vol[mid], 1 / (dev + 1) * dx ** d, rtol=1e-12)


def test_shepard_needs_a_positive_h():
    for h, match in ((None, "needs h"), (0.0, "h must be a positive"),
                     (-1.0, "h must be a positive"), (math.inf, "h must be a positive"),
                     ("0.1", "h must be a positive")):
        with pytest.raises(ValueError, match=match):
            sphconv.make_particles("nodes", 0.0, 1.0, 0.25, dim=2, volumes="shepard", h=h)


# ------------------------------------------------------------------ limits


def test_particle_count_is_capped_before_anything_is_built():
    # 2^11 intervals per axis: 2049^3 = 8.6e9 nodes > MAX_PARTICLES = 2^31 (each axis is
    # far below MAX_INTERVALS); refused arithmetically, so this returns at once.
    dx = 1.0 / 2**11
    for layout in ("nodes", "random", "jittered"):
        with pytest.raises(SpacingTooFine, match="MAX_PARTICLES"):
            sphconv.make_particles(layout, 0.0, 1.0, dx, dim=3)
    entry = sphconv.LAYOUTS_ND["cells"]
    entry.check_size((2**10, 2**10, 2**11), {})  # exactly 2^31 cells: allowed
    with pytest.raises(SpacingTooFine, match="MAX_PARTICLES"):
        entry.check_size((2**10, 2**10, 2**11 + 1), {})
    assert MAX_PARTICLES == 2**31
    # One axis beyond MAX_INTERVALS is refused per axis, naming it.
    with pytest.raises(SpacingTooFine, match="axis 1"):
        sphconv.make_particles("nodes", (0.0, 0.0), (1.0, 2.0**32), 1.0, dim=2)
    with pytest.raises(ValueError, match="supports dim 2 only"):
        sphconv.LAYOUTS_ND["hex"].check_size((4, 4, 4), {})


# ------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    "args,kwargs,match",
    [
        (("nodes", 0.0, 1.0, 0.25), {"dim": 4}, r"dim must be one of 1, 2, 3; got 4"),
        (("nodes", 0.0, 1.0, 0.25), {"dim": 0}, r"dim must be one of 1, 2, 3"),
        (("nodes", 0.0, 1.0, 0.25), {"dim": 2.0}, r"dim must be one of 1, 2, 3"),
        (("nodes", 0.0, 1.0, 0.25), {"dim": True}, r"dim must be one of 1, 2, 3"),
        (("nodes", [0.0, 0.0, 0.0], 1.0, 0.25), {"dim": 2},
         r"a must be a number or a sequence of 2 numbers"),
        (("nodes", 0.0, [1.0], 0.25), {"dim": 3}, r"b must be a number or a sequence of 3"),
        (("nodes", 0.0, [[1.0, 1.0]], 0.25), {"dim": 2}, r"b must be a number or a sequence"),
        (("nodes", "0", 1.0, 0.25), {"dim": 2}, r"a must be a real number"),
        (("nodes", (0.0, math.nan), 1.0, 0.25), {"dim": 2}, r"a\[1\] must be finite"),
        (("nodes", (0.0, 2.0), (1.0, 1.0), 0.25), {"dim": 2},
         r"empty or reversed on axis 1: a\[1\] = 2.0, b\[1\] = 1.0; need a\[1\] < b\[1\]"),
        (("nodes", 1.0, 1.0, 0.25), {"dim": 3}, r"empty or reversed on axis 0"),
        (("nodes", (0.0, 0.0), (1.0, 0.9), 0.25), {"dim": 2}, r"axis 1 .*whole number"),
        (("nodes", 0.0, 1.0, 0.0), {"dim": 2}, r"axis 0 .*dx must be positive"),
        (("nodes", 0.0, 1.0, 2.0), {"dim": 2}, r"larger than the domain"),
        (("hex", 0.0, 1.0, 0.25), {"dim": 3},
         r"layout 'hex' supports dim 2 only; got dim=3 \(layouts for dim 3: nodes, cells, "
         r"jittered, random, ball, stretched, pinched\)"),
        (("hex", 0.0, 1.0, 0.25), {}, r"layout 'hex' supports dim 2 only; got dim=1 "
                                      r"\(layouts for dim 1: nodes, cells, jittered, graded"),
        (("graded", 0.0, 1.0, 0.25), {"dim": 2}, r"layout 'graded' is 1D only; got dim=2 "
                                                 r"\(layouts for dim 2: nodes, cells, hex"),
        (("graded", 0.0, 1.0, 0.25), {"dim": 3}, r"'graded' is 1D only"),
        (("hexx", 0.0, 1.0, 0.25), {"dim": 2}, r"unknown layout .*did you mean 'hex'.*"
                                               r"allowed: nodes, cells, hex, jittered, random"),
        (("nodes", 0.0, 1.0, 0.25), {"dim": 2, "jitter": 0.1},
         r"layout 'nodes' takes no parameter 'jitter'; it takes: none"),
        (("jittered", 0.0, 1.0, 0.25), {"dim": 2, "jiter": 0.1},
         r"takes no parameter 'jiter' \(did you mean 'jitter'\?\); it takes: jitter, base"),
        (("jittered", 0.0, 1.0, 0.25), {"dim": 3, "jitter": 0.5}, r"jitter must be in \[0, 0.5\)"),
        (("jittered", 0.0, 1.0, 0.25), {"dim": 2, "base": "hex"},
         r"jitter base must be one of 'nodes', 'cells'"),
        (("random", 0.0, 1.0, 0.25), {"dim": 2, "seed": -1}, r"seed must be a whole number"),
        (("nodes", 0.0, 1.0, 0.25), {"dim": 2, "volumes": "voronoi"},
         r"volumes='voronoi' is not available in dim 2.*'uniform', 'shepard'"),
        (("nodes", 0.0, 1.0, 0.25), {"dim": 3, "volumes": "shepherd"},
         r"volumes must be one of 'uniform', 'shepard' .*did you mean 'shepard'"),
        (("nodes", 0.0, 1.0, 0.25), {"volumes": "equal"},
         r"volumes must be one of 'uniform', 'voronoi', 'shepard'"),
        (("nodes", 0.0, 1.0, 0.25), {"dim": 2, "h": 0.3},
         r"h, kernel and kappa are used only by volumes='shepard'"),
        (("nodes", 0.0, 1.0, 0.25), {"kappa": 2.0},
         r"h, kernel and kappa are used only by volumes='shepard'"),
        (("nodes", 0.0, 1.0, 0.25), {"dim": 2, "volumes": "shepard", "h": 0.3,
                                     "kernel": "cubic"}, r"unknown kernel 'cubic'"),
        (("nodes", 0.0, 1.0, 0.25), {"dim": 2, "volumes": "shepard", "h": 0.3,
                                     "kappa": -2.0}, r"kappa must be a positive finite"),
    ],
)
def test_bad_arguments_raise_value_error_naming_the_problem(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        sphconv.make_particles(*args, **kwargs)


# ------------------------------------------------------------------ dim = 1 unchanged


# sha256 (first 16 hex digits) of x.tobytes() + volume.tobytes() from make_particles of
# sphconv/particles/line.py as it was before issue 13 (commit 35e2ade), seed=3.
OLD_1D = {
    ("nodes", (), (0.0, 2.0, 0.02)): "d3f9bb126d924725",
    ("nodes", (), (0.1, 0.7, 0.2)): "fa65793758f5ea13",
    ("cells", (), (0.0, 2.0, 0.02)): "463b28ed36378ff1",
    ("jittered", (("jitter", 0.3),), (0.0, 2.0, 0.02)): "7ce45bf3e4739fcb",
    ("jittered", (("jitter", 0.3),), (0.1, 0.7, 0.2)): "dcaef9bdbf9e57a4",
    ("jittered", (("base", "cells"),), (0.0, 2.0, 0.02)): "d534917c8454a5f7",
    ("graded", (("ratio", 1.05),), (0.0, 2.0, 0.02)): "af66a2a745dbca6c",
    ("random", (), (0.0, 2.0, 0.02)): "c006fe7b00bef30f",
    ("random", (), (0.1, 0.7, 0.2)): "de7aeb11987e5f0d",
    ("pinched", (("gap", 1e-06),), (0.0, 2.0, 0.02)): "1fccee7a27fd53f1",
    ("random", (("volumes", "uniform"),), (0.0, 2.0, 0.02)): "9e5bab4a80162154",
    ("nodes", (("volumes", "voronoi"),), (0.1, 0.7, 0.2)): "7921136eefd4d582",
}


@pytest.mark.parametrize("key", list(OLD_1D), ids=lambda k: f"{k[0]}{dict(k[1])}{k[2]}")
def test_dim_1_gives_the_numbers_of_the_old_call(key):
    layout, params, (a, b, dx) = key
    for kw in ({}, {"dim": 1}):
        x, vol = sphconv.make_particles(layout, a, b, dx, seed=3, **dict(params), **kw)
        assert x.shape == vol.shape and x.ndim == 1
        assert hashlib.sha256(x.tobytes() + vol.tobytes()).hexdigest()[:16] == OLD_1D[key]
