"""Cell lists (sphconv.neighbours.cells) against brute force, in d = 1, 2, 3.

The brute force is a NumPy all-pairs distance matrix with the membership expression of
the module: per-axis differences, squares summed in axis order, sqrt, strict ``< R``.
Every check is exact (sets of indices and integer counts), so there is no tolerance.
Sizes stay small so that the file also runs under NUMBA_DISABLE_JIT=1.
"""
from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from sphconv.neighbours.cells import CellList, grid_for, stencil_runs

DIMS = (1, 2, 3)


def _member(xp, xq, radius):
    """Membership matrix of rows xp against rows xq, the module's expression."""
    diff = xp[:, None, :] - xq[None, :, :]
    with np.errstate(over="ignore"):  # far outliers: inf squared distance, not a member
        s = diff[..., 0] * diff[..., 0]
        for k in range(1, xp.shape[1]):
            s = s + diff[..., k] * diff[..., k]
    return np.sqrt(s) < radius


def _runs(cl, c):
    m = 3 ** (cl.dim - 1)
    lo = np.full(m, -7, dtype=np.int64)
    hi = np.full(m, -7, dtype=np.int64)
    nr = stencil_runs(cl.start, cl.shape, c, lo, hi)
    return [(int(a), int(b)) for a, b in zip(lo[:nr], hi[:nr])]


def _drop_one_run(cl, c):
    """A deliberately broken stencil: the last run is lost."""
    return _runs(cl, c)[:-1]


def _mismatches(cl, x0, runs=_runs):
    """Original indices of the particles whose neighbours, found by scanning their
    cell's stencil runs with the membership rule, differ from the brute-force set."""
    brute = _member(x0, x0, cl.radius)
    bad = []
    for c in range(cl.n_cells):
        p0, p1 = int(cl.start[c]), int(cl.start[c + 1])
        if p0 == p1:
            continue
        rs = runs(cl, c)
        cand = np.concatenate([np.arange(a, b) for a, b in rs] + [np.zeros(0, np.int64)])
        inside = _member(cl.x[p0:p1], cl.x[cand], cl.radius)
        for row, p in enumerate(range(p0, p1)):
            found = np.sort(cl.order[cand[inside[row]]])
            if not np.array_equal(found, np.flatnonzero(brute[cl.order[p]])):
                bad.append(int(cl.order[p]))
    return bad


def _cell_of_particles(cl):
    """Cell coordinates (N, d) of the sorted particles, from the formula of the module,
    and the cell index each one is stored under (from ``start``)."""
    shape = np.array(cl.shape)
    coords = np.minimum(((cl.x - cl.origin) / cl.size).astype(np.int64), shape - 1)
    stored = np.searchsorted(cl.start, np.arange(cl.n), side="right") - 1
    return coords, stored


def _check_structure(cl, x0):
    n, d = x0.shape
    assert cl.n == n and cl.dim == d and len(cl.shape) == d
    assert all(type(m) is int and m >= 1 for m in cl.shape)
    assert cl.n_cells == math.prod(cl.shape) <= max(4 * n, 64)
    assert np.all(cl.size >= cl.radius)
    assert np.array_equal(cl.origin, x0.min(axis=0) if n else np.zeros(d))
    assert cl.x.dtype == np.float64 and cl.x.flags.c_contiguous and cl.x.shape == (n, d)
    assert cl.order.dtype == np.int64 and cl.start.dtype == np.int64
    assert np.array_equal(np.sort(cl.order), np.arange(n)), "order is not a permutation"
    assert np.array_equal(cl.x, x0[cl.order])
    assert cl.start[0] == 0 and cl.start[-1] == n and np.all(np.diff(cl.start) >= 0)
    coords, stored = _cell_of_particles(cl)
    assert np.array_equal(np.ravel_multi_index(coords.T, cl.shape), stored)
    # stable: within a cell, input order
    same = stored[1:] == stored[:-1]
    assert np.all(cl.order[1:][same] > cl.order[:-1][same])
    # the runs are exactly the particles of the clipped 3^d neighbouring cells, in order
    for c in range(cl.n_cells):
        cc = np.array(np.unravel_index(c, cl.shape))
        rs = _runs(cl, c)
        lead = [min(cc[k] + 1, cl.shape[k] - 1) - max(cc[k] - 1, 0) + 1 for k in range(d - 1)]
        assert len(rs) == math.prod(lead)
        flat = [p for a, b in rs for p in range(a, b)]
        assert all(a <= b for a, b in rs)
        assert all(rs[r][1] <= rs[r + 1][0] for r in range(len(rs) - 1))
        near = np.flatnonzero(np.all(np.abs(coords - cc) <= 1, axis=1))
        assert np.array_equal(np.array(flat, dtype=np.int64), near), c


def _check(x0, radius):
    x0 = np.ascontiguousarray(x0, dtype=np.float64)
    cl = CellList.build(x0, radius)
    _check_structure(cl, x0)
    assert _mismatches(cl, x0) == []
    brute = _member(x0, x0, cl.radius)
    assert np.array_equal(cl.n_neighbours, brute.sum(axis=1))
    assert cl.n_pairs == int(brute.sum())
    assert cl.n_pairs_estimate >= cl.n_pairs
    return cl


def _lattice(d, m, dx, offset=0.0):
    axes = [offset + np.arange(m) * dx] * d
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grid], axis=1)


@pytest.mark.parametrize("d", DIMS)
@pytest.mark.parametrize("seed", range(3))
def test_random_clouds(d, seed):
    rng = np.random.default_rng(seed)
    for n in (2, 7, 150):
        x = rng.uniform(-3.0, 5.0, (n, d))
        for radius in (1e-3, 0.4, 1.7, 30.0):
            _check(x, radius)


@pytest.mark.parametrize("d", DIMS)
@pytest.mark.parametrize("dx, offset", [(0.25, 0.0), (0.1, 0.0), (0.1, 1.0), (0.3, -2.0)])
def test_lattices_with_pairs_exactly_at_the_radius(d, dx, offset):
    # R = k dx exactly: many offsets equal R up to rounding (and exactly, for dx = 0.25,
    # where the brute force excludes them), and nodes sit on cell faces.
    m = {1: 40, 2: 12, 3: 6}[d]
    x = _lattice(d, m, dx, offset)
    for k in (1, 2, 3):
        cl = _check(x, k * dx)
        if dx == 0.25 and offset == 0.0:
            # exact arithmetic: the neighbours of an interior node are those within
            # k - 1 steps on each axis combination with |offset| < k
            steps = np.arange(-k + 1, k)
            grid = np.stack(np.meshgrid(*[steps] * d, indexing="ij"), -1).reshape(-1, d)
            expected = int(np.sum(np.sum(grid * grid, axis=1) < k * k))
            centre = np.ravel_multi_index([m // 2] * d, [m] * d)
            assert cl.n_neighbours[centre] == expected


@pytest.mark.parametrize("d", DIMS)
def test_anisotropic_lattice_spacing(d):
    spacing = np.array([0.1, 0.37, 0.05][:d])
    m = {1: 30, 2: 12, 3: 6}[d]
    x = _lattice(d, m, 1.0) * spacing
    for radius in (0.1, 0.37, 0.5):
        _check(x, radius)


@pytest.mark.parametrize("d", DIMS)
def test_particles_exactly_on_cell_faces(d):
    # box [0, 1]^d with R = 0.3: 3 cells of edge 1/3 per axis; faces at fl(j / 3)
    faces = np.array([j / 3.0 for j in range(4)])
    near = np.concatenate([faces, np.nextafter(faces[1:], 0.0), np.nextafter(faces[:-1], 2.0)])
    rng = np.random.default_rng(4)
    on_faces = rng.choice(near, size=(120, d))
    x = np.concatenate([np.zeros((1, d)), np.ones((1, d)), on_faces,
                        rng.uniform(0.0, 1.0, (40, d))])
    for radius in (0.3, 1.0 / 3.0, 0.2):
        cl = _check(x, radius)
        if radius == 0.3:
            assert cl.shape == (3,) * d and np.array_equal(cl.size, np.full(d, 1.0 / 3.0))


@pytest.mark.parametrize("d", DIMS)
def test_one_particle_and_empty_set(d):
    cl = _check(np.full((1, d), 2.5), 0.1)
    assert cl.shape == (1,) * d and list(cl.n_neighbours) == [1] and cl.n_pairs == 1
    empty = CellList.build(np.zeros((0, d)), 1.0)
    assert empty.n == 0 and empty.n_pairs == 0 and empty.n_pairs_estimate == 0
    assert list(empty.start) == [0, 0]


@pytest.mark.parametrize("d", DIMS)
def test_all_particles_in_one_cell(d):
    rng = np.random.default_rng(5)
    x = rng.uniform(0.0, 0.5, (60, d))
    cl = _check(x, 0.5)
    assert cl.n_cells == 1
    same = _check(np.full((30, d), -1.25), 0.5)
    assert np.array_equal(same.n_neighbours, np.full(30, 30))
    assert np.array_equal(same.order, np.arange(30))


@pytest.mark.parametrize("d", DIMS)
@pytest.mark.parametrize("far", [1e6, 1e300])
def test_far_outlier_coarsens_the_grid(d, far):
    rng = np.random.default_rng(6)
    radius = 1e-2 if far < 1e10 else 1e-300
    x = np.concatenate([rng.uniform(0.0, 1.0, (50, d)), np.full((1, d), far)])
    if far > 1e10:  # a pair of particles inside the radius, far below the cloud's scale
        x = np.concatenate([x, x[:1] + 0.5e-300])
    cl = _check(x, radius)
    # floor(E / R) cells per axis would be 1e8 or more: the grid was coarsened
    assert cl.n_cells <= 4 * x.shape[0] and np.all(cl.size > 1e3 * radius)


@pytest.mark.parametrize("d", (2, 3))
def test_zero_extent_on_some_axes(d):
    rng = np.random.default_rng(7)
    for flat in range(1, d):  # a line or a plane in 2D/3D
        x = rng.uniform(0.0, 2.0, (150, d))
        x[:, :flat] = 0.75
        cl = _check(x, 0.3)
        assert all(cl.shape[k] == 1 for k in range(flat))
        assert np.all(cl.size[:flat] == 0.3)


@pytest.mark.parametrize("d", (2, 3))
def test_strongly_anisotropic_boxes(d):
    rng = np.random.default_rng(8)
    box = np.array([50.0, 0.2, 0.05][:d])
    x = rng.uniform(0.0, 1.0, (200, d)) * box
    for radius in (0.1, 0.03, 2.0):
        _check(x, radius)


def test_sorted_1d_input_keeps_its_order():
    rng = np.random.default_rng(9)
    x = np.sort(rng.uniform(-1.0, 1.0, 300))[:, None]
    for radius in (1e-4, 0.05, 0.5, 5.0):
        cl = _check(x, radius)
        assert np.array_equal(cl.order, np.arange(x.shape[0]))


def test_grid_rule():
    one = np.zeros(1)
    # floor(E / R) cells of edge E / n ...
    assert grid_for(one, np.array([1.0]), 0.3, 100) == ((3,), pytest.approx([1 / 3]))
    shape, size = grid_for(np.zeros(3), np.array([10.0, 0.0, 0.5]), 0.7, 1000)
    assert shape == (14, 1, 1) and size[0] == 10.0 / 14 and size[1] == 0.7 and size[2] == 0.7
    # ... lowered by one where E / R is an integer (the rounding margin) ...
    assert grid_for(one, np.array([1.0]), 0.25, 100)[0] == (3,)
    # ... and coarsened to at most max(4 N, 64) cells, with no overflow for huge boxes
    for n in (1, 10, 1000):
        shape, size = grid_for(np.zeros(3), np.full(3, 1e300), 1e-300, n)
        assert math.prod(shape) <= max(4 * n, 64) and np.all(size >= 1e-300)


def test_deterministic_and_independent_of_threads():
    rng = np.random.default_rng(10)
    x = rng.uniform(0.0, 1.0, (3000, 2))
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = CellList.build(x, 0.05)
        counts_one = one.n_neighbours.copy()
        numba.set_num_threads(before)
        other = CellList.build(x, 0.05)
    finally:
        numba.set_num_threads(before)
    for name in ("x", "order", "start", "origin", "size"):
        assert np.array_equal(getattr(one, name), getattr(other, name))
    assert np.array_equal(counts_one, other.n_neighbours)


def test_n_neighbours_is_read_only_and_x_a_copy():
    x = np.random.default_rng(11).uniform(0.0, 1.0, (20, 2))
    cl = CellList.build(x, 0.3)
    with pytest.raises(ValueError):
        cl.n_neighbours[0] = 0
    x[:] = 0.0
    assert not np.all(cl.x == 0.0)


@pytest.mark.parametrize("d", DIMS)
def test_negative_control_broken_stencil_is_detected(d):
    rng = np.random.default_rng(12)
    x = rng.uniform(0.0, 1.0, (150, d))
    cl = CellList.build(x, 0.15)
    assert _mismatches(cl, x) == []
    assert len(_mismatches(cl, x, runs=_drop_one_run)) > 0


@pytest.mark.parametrize("x, radius, name", [
    (np.zeros(5), 1.0, "x"),
    (np.zeros((2, 2, 2)), 1.0, "x"),
    (np.zeros((4, 4)), 1.0, "x"),
    (np.array([[0.0, np.nan]]), 1.0, "x"),
    (np.array([[0.0], [np.inf]]), 1.0, "x"),
    (np.array([[-1.7e308], [1.7e308]]), 1.0, "x"),
    (np.zeros((3, 2), dtype=complex), 1.0, "x"),
    (np.zeros((3, 2)), 0.0, "radius"),
    (np.zeros((3, 2)), -1.0, "radius"),
    (np.zeros((3, 2)), float("nan"), "radius"),
    (np.zeros((3, 2)), float("inf"), "radius"),
    (np.zeros((3, 2)), "big", "radius"),
])
def test_bad_input_names_the_argument(x, radius, name):
    with pytest.raises(ValueError, match=f"^{name}: "):
        CellList.build(x, radius)


def test_rounding_margin_keeps_neighbours_within_one_cell():
    # Found by a random search: E / R rounds to the integer n = 55 and E / n == R, so the
    # plain rule would use cells of edge exactly R; xi and xj are neighbours (offset
    # just below R) but their rounded cell coordinates are two cells apart, where no
    # 3-cell stencil looks.  The margin of the grid rule lowers n to 54.
    o, radius, top = -6.222700392751257, 0.28826404530270416, 9.631822098897471
    xi, xj = -1.6104756679079908, -1.322211622605287
    e = top - o
    assert math.floor(e / radius) == 55 and e / 55 == radius and abs(xj - xi) < radius
    assert int((xj - o) / radius) - int((xi - o) / radius) == 2
    x = np.array([[o], [xi], [xj], [top]])
    cl = _check(x, radius)
    assert cl.shape == (54,) and cl.n_neighbours[1] == 2


@pytest.mark.parametrize("d", (1, 2))
def test_underflowing_squares(d):
    # Offsets of 1e-170 square to 0.0: by the rule every pair of this cloud is a member
    # of radius 1e-300 although 1e130 radii apart; the cells must still hold them.
    x = np.linspace(0.0, 1e-168, 100 * d).reshape(-1, d)
    cl = _check(x, 1e-300)
    assert np.all(cl.n_neighbours == x.shape[0])
