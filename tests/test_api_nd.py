"""The API on the cells engine (x of shape (N, d), sphconv.api): shapes, vector fields, validation, reuse.

x of shape (N, d) (d = 1, 2, 3) runs the cells engine; x of shape (N,) runs the line
engine unless the method has no line routine or f has components (the 1D-caller rule
of sphconv.api.evaluate's docstring), and then keeps the 1D shapes.
"""
from __future__ import annotations

import numpy as np
import pytest

import reference_nd as ref
import sphconv
from nd_cases import (BOTH, CORE, FACTOR, ND_METHODS, assert_within, check_flag_contract,
                      neighbour_mask, particles, roundoff, smooth_field)
from sphconv.api import GradientResult, bind, prepare, run_prepared
from sphconv.api import MAX_COORD, Prepared, kernel_sums


def _set(d, layout="jittered", n=None, seed=6):
    x, vol, dx = particles(layout, d, n or {1: 30, 2: 7, 3: 4}[d], seed=seed)
    f, _ = smooth_field(x)
    return x, vol, f, 1.3 * dx


def _fields(x, f):
    """Three components: f, a polynomial and a product."""
    return np.column_stack([f, x[:, 0] ** 2 - x[:, -1], np.cos(x[:, 0]) * x[:, -1]])


# ------------------------------------------------------------------ shapes


@pytest.mark.parametrize("d", [1, 2, 3])
def test_shapes_in_and_out(d):
    x, vol, f, h = _set(d)
    n = x.shape[0]
    res = sphconv.gradient("rk1", x, vol, f, h)
    assert res.grad.shape == (n, d)
    assert res.cond.shape == res.flag.shape == res.n_neighbours.shape == (n,)
    assert res.flag.dtype == np.int8 and res.n_neighbours.dtype == np.int64
    vec = sphconv.gradient("rk1", x, vol, _fields(x, f), h)
    assert vec.grad.shape == (n, 3, d)
    one = sphconv.gradient("rk1", x, vol, f.reshape(n, 1), h)
    assert one.grad.shape == (n, 1, d)
    line = sphconv.gradient("rk1", x[:, 0], vol, f, h) if d == 1 else None
    if line is not None:
        assert line.grad.shape == (n,)


def test_x_of_shape_n_by_d_always_runs_the_cells_engine():
    x, vol, f, h = _set(1)
    prep = prepare(x, vol, h)
    assert isinstance(prep, Prepared) and prep.engine == "cells"
    line = prepare(x[:, 0], vol, h)
    assert isinstance(line, Prepared) and line.engine == "line"
    assert line.as_cells.engine == "cells" and prep.as_cells is prep
    assert prep.dim == 1 and prep.n == x.shape[0] and prep.radius == 2.0 * h


# ------------------------------------------------------------------ vector fields


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("method", ND_METHODS)
def test_vector_field_equals_one_call_per_component_bit_for_bit(method, d):
    # One factorisation per particle serves every component: each component of an
    # (N, m) field gives exactly (bit for bit) what the scalar call gives, with the
    # same cond and flags.
    x, vol, f, h = _set(d)
    fs = _fields(x, f)
    vec = sphconv.gradient(method, x, vol, fs, h)
    check_flag_contract(vec, method)
    for c in range(fs.shape[1]):
        one = sphconv.gradient(method, x, vol, np.ascontiguousarray(fs[:, c]), h)
        assert np.array_equal(vec.grad[:, c, :], one.grad, equal_nan=True), c
        assert np.array_equal(vec.cond, one.cond, equal_nan=True)
        assert np.array_equal(vec.flag, one.flag)


@pytest.mark.parametrize("method", ["sph", "kgc", "cgck", "rk2", "rk3", "rk2_ig"])
def test_many_components_and_strided_fields(method):
    # 17 components (the per-chunk scratch grows with m), passed as a Fortran-ordered
    # array and as a strided view: each component bit for bit its scalar call.
    x, vol, f, h = _set(3)
    fs = np.column_stack([np.cos((c + 1) * x[:, c % 3]) + c for c in range(17)])
    want = [sphconv.gradient(method, x, vol, np.ascontiguousarray(fs[:, c]), h).grad
            for c in range(17)]
    wide = np.zeros((fs.shape[0], 34))
    wide[:, ::2] = fs
    for given in (np.asfortranarray(fs), wide[:, ::2]):
        vec = sphconv.gradient(method, x, vol, given, h)
        assert vec.grad.shape == (x.shape[0], 17, 3)
        for c in range(17):
            assert np.array_equal(vec.grad[:, c, :], want[c], equal_nan=True), c


@pytest.mark.parametrize("method", ND_METHODS)
def test_vector_field_on_1d_x_keeps_the_1d_shape(method):
    # x of shape (N,) with f of shape (N, m): the cells engine runs (as x of shape
    # (N, 1)) and grad has shape (N, m), bit for bit the (N, 1) result; where the line
    # engine also exists, within the round-off budget of its scalar calls (measured
    # ratio <= 0.34).
    x2, vol, f, h = _set(1)
    x = x2[:, 0].copy()
    fs = _fields(x2, f)
    vec = sphconv.gradient(method, x, vol, fs, h)
    assert vec.grad.shape == (x.size, 3)
    cells = sphconv.gradient(method, x2, vol, fs, h)
    assert np.array_equal(vec.grad, cells.grad[:, :, 0], equal_nan=True)
    assert np.array_equal(vec.flag, cells.flag)
    if method in BOTH:
        for c in range(3):
            fc = np.ascontiguousarray(fs[:, c])
            line = sphconv.gradient(method, x, vol, fc, h)
            bound = FACTOR * np.maximum(roundoff(line, x2, fc, h), roundoff(vec, x2, fc, h))
            assert_within(vec.grad[:, c], line.grad, bound, line.flag == 0, method)


@pytest.mark.parametrize("method", ["rk1_ig", "rk2_ig"])
def test_methods_without_a_line_routine_run_on_1d_x(method):
    # The implicit gradients have no line routine: x of shape (N,) runs them on the
    # cells engine and returns grad of shape (N,), equal to the (N, 1) result.
    x2, vol, f, h = _set(1)
    res = sphconv.gradient(method, x2[:, 0].copy(), vol, f, h)
    cells = sphconv.gradient(method, x2, vol, f, h)
    assert res.grad.shape == (x2.shape[0],)
    assert np.array_equal(res.grad, cells.grad[:, 0], equal_nan=True)
    assert np.array_equal(res.cond, cells.cond, equal_nan=True)


def test_a_1d_prepared_serves_the_cells_engine_too():
    # One Prepared of x of shape (N,) serves the line methods, the implicit gradients
    # and vector fields (through Prepared.as_cells, built once), and results can be
    # written into again.
    x2, vol, f, h = _set(1)
    x = x2[:, 0].copy()
    prep = prepare(x, vol, h)
    assert prep.as_cells is prep.as_cells
    a = run_prepared("rk1_ig", prep, f)
    assert np.array_equal(a.grad, sphconv.gradient("rk1_ig", x, vol, f, h).grad)
    b = run_prepared("rk2_ig", prep, np.cos(x), out=a)
    assert b is a
    assert np.array_equal(a.grad, sphconv.gradient("rk2_ig", x, vol, np.cos(x), h).grad)
    line = run_prepared("rk2", prep, f)
    assert line.work is None and line.grad.shape == (x.size,)
    vec = run_prepared("rk2", prep, _fields(x2, f))
    assert vec.grad.shape == (x.size, 3)


# ------------------------------------------------------------------ neighbours


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("layout", ["nodes", "jittered", "random"])
def test_n_neighbours_equals_brute_force(layout, d):
    # On nodes with dx = 1/8 and h = dx (radius exactly 2 dx in binary) many pairs lie
    # exactly at the support radius (excluded: |r| < R is strict) and on cell faces.
    x, vol, dx = particles(layout, d, {1: 64, 2: 8, 3: 8}[d], seed=2)
    for h in (dx, 1.3 * dx, 2.0 * dx):
        res = sphconv.gradient("sph", x, vol, np.ones(x.shape[0]), h)
        want = neighbour_mask(x, 2.0 * h).sum(axis=1)
        assert np.array_equal(res.n_neighbours, want), (layout, d, h)


def test_pairs_exactly_at_the_radius_are_excluded():
    # dx = 1/8 and h = dx: R = 2 dx exactly, so the centre particle's neighbours are the
    # i^2 + j^2 < 4 offsets (9); the four at distance exactly 2 dx join as soon as R is
    # one ulp larger.
    x, vol, dx = particles("nodes", 2, 8)
    centre = int(np.argmin(np.abs(x - 0.5).sum(axis=1)))
    for h, want in ((dx, 9), (dx * (1 + 2.0 ** -52), 13)):
        res = sphconv.gradient("sph", x, vol, np.ones(x.shape[0]), h)
        assert res.n_neighbours[centre] == want, h


@pytest.mark.parametrize("d", [1, 2, 3])
def test_far_apart_clusters_and_an_outlier(d):
    # A box a million supports wide holding two small clusters and a far outlier: the
    # cell grid is coarsened to O(N) cells (CellList), and the neighbours are still
    # exactly the brute-force ones; kgc still reproduces a linear field wherever it is
    # not flagged, and the outlier is alone.
    rng = np.random.default_rng(3)
    x = np.vstack([rng.random((120, d)), rng.random((120, d)) + 1e6, np.full((1, d), -3e7)])
    vol = np.full(x.shape[0], 0.01)
    f = 1.0 + x[:, 0] - 2.0 * x[:, -1]
    res = sphconv.gradient("kgc", x, vol, f, h=0.15)
    assert np.prod(prepare(x, vol, 0.15).neighbours.shape) <= max(4 * x.shape[0], 64)
    assert np.array_equal(res.n_neighbours, neighbour_mask(x, 0.3).sum(axis=1))
    assert res.n_neighbours[-1] == 1 and res.flag[-1] != 0
    check_flag_contract(res, "kgc")
    exact = np.zeros((x.shape[0], d))
    exact[:, 0] += 1.0
    exact[:, -1] -= 2.0
    ok = res.flag == 0
    assert ok.sum() > x.shape[0] // 2
    assert_within(res.grad, exact, FACTOR * roundoff(res, x, f, 0.15), ok, "kgc")


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("kernel,kappa", [("cubic_spline", None), ("quintic_spline", None),
                                          ("wendland_c2", None), ("gaussian", None),
                                          ("cubic_spline", 2.6)])
def test_kernel_sums_equal_brute_force(kernel, kappa, d):
    # sum_j W_ij over the brute-force neighbours, with the reference's kernel formulas
    # (independent of sphconv's); relative tolerance n eps x FACTOR (the sum's rounding).
    x, vol, f, h = _set(d, "random")
    got = kernel_sums(x, h, kernel, kappa)
    radius = ref.support_radius(kernel, h, kappa)
    mask = neighbour_mask(x, radius)
    want = np.array([sum(ref.W(x[i] - x[j], h, kernel, kappa) for j in np.flatnonzero(mask[i]))
                     for i in range(x.shape[0])])
    assert got.shape == (x.shape[0],)
    tol = FACTOR * mask.sum(axis=1) * np.finfo(float).eps * want
    assert (np.abs(got - want) <= tol).all(), float(np.max(np.abs(got - want) / want))
    if d == 1:
        assert np.array_equal(kernel_sums(x[:, 0], h, kernel, kappa), got)


# ------------------------------------------------------------------ reuse


def test_prepare_once_then_several_methods_and_fields():
    x, vol, f, h = _set(2)
    prep = prepare(x, vol, h)
    for method in CORE:
        for field in (f, _fields(x, f)):
            a = run_prepared(method, prep, field)
            b = sphconv.gradient(method, x, vol, field, h)
            assert np.array_equal(a.grad, b.grad, equal_nan=True), method
            assert np.array_equal(a.flag, b.flag) and np.array_equal(a.cond, b.cond,
                                                                     equal_nan=True)


def test_run_prepared_into_an_earlier_result():
    x, vol, f, h = _set(3)
    prep = prepare(x, vol, h)
    res = run_prepared("rk2", prep, f)
    g = np.cos(x[:, 1])
    again = run_prepared("kgc", prep, g, out=res)
    assert again is res
    assert np.array_equal(res.grad, sphconv.gradient("kgc", x, vol, g, h).grad, equal_nan=True)
    vec = run_prepared("rk1", prep, _fields(x, f))
    run_prepared("rk2_ig", prep, _fields(x, g), out=vec)
    assert np.array_equal(vec.grad, run_prepared("rk2_ig", prep, _fields(x, g)).grad,
                          equal_nan=True)
    call, out = bind("rk2", prep, f, out=res)
    call()
    assert out is res


def test_run_prepared_refuses_a_mismatched_out():
    x, vol, f, h = _set(2)
    prep = prepare(x, vol, h)
    other = prepare(x, vol, 1.1 * h)
    res = run_prepared("rk1", prep, f)
    with pytest.raises(ValueError, match="^out must be a GradientResult"):
        run_prepared("rk1", other, f, out=res)              # another Prepared
    with pytest.raises(ValueError, match="^out must be a GradientResult"):
        run_prepared("rk1", prep, _fields(x, f), out=res)   # another field shape
    x1 = np.linspace(0.0, 1.0, x.shape[0])
    line = sphconv.gradient("rk1", x1, vol, f, h)
    with pytest.raises(ValueError, match="^out must be a GradientResult"):
        run_prepared("rk1", prep, f, out=line)              # a line-engine result
    with pytest.raises(ValueError, match="^out must be a GradientResult"):
        run_prepared("rk1", prep, f, out="res")
    assert isinstance(res, GradientResult)


# ------------------------------------------------------------------ validation


def _raises(match, method="rk1", x=None, vol=None, f=None, h=None, **kw):
    x0, vol0, f0, h0 = _set(2)
    x = x0 if x is None else x
    vol = vol0 if vol is None else vol
    f = f0 if f is None else f
    h = h0 if h is None else h
    with pytest.raises(ValueError, match=match):
        sphconv.gradient(method, x, vol, f, h, **kw)


def _with(a, index, value):
    a = np.array(a, dtype=np.result_type(a, value))
    a[index] = value
    return a


X, V, F, H = _set(2)
N = X.shape[0]


def test_bad_positions_are_named():
    _raises(r"^x must have shape \(N,\) or \(N, d\) with d = 1, 2 or 3; got shape \(\d+, 4\)",
            x=np.zeros((N, 4)), vol=np.ones(N), f=np.ones(N))
    _raises(r"^x must ", x=np.zeros((N, 2, 1)))
    _raises(r"^x must have shape", x=np.zeros((N, 0)), vol=np.ones(N), f=np.ones(N))
    _raises(r"^x is empty", x=np.zeros((0, 2)), vol=np.ones(0), f=np.ones(0))
    _raises(r"^x must be finite; x\[3, 1\] = .*nan", x=_with(X, (3, 1), np.nan))
    _raises(r"^x must be finite; x\[0, 0\] = .*inf", x=_with(X, (0, 0), np.inf))
    _raises(r"^x must be real", x=X.astype(complex))
    _raises(r"^x must be an array of real numbers", x=[["a", "b"]] * N)
    _raises(r"^x has a coordinate of magnitude 2e\+150, beyond 1e\+150",
            x=_with(X, (5, 0), 2e150))


def test_x_with_three_axes_is_told_the_allowed_shapes():
    _raises(r"^x must have shape \(N,\) or \(N, d\)", x=np.zeros((N, 2, 1)))


def test_bad_volumes_are_named():
    _raises(rf"^volume must have shape \({N},\)", vol=V[:-1])
    _raises(rf"^volume must have shape \({N},\)", vol=V.reshape(N, 1))
    _raises(r"^volume must be finite; volume\[2\] = .*nan", vol=_with(V, 2, np.nan))
    _raises(r"^volume must be finite; volume\[0\] = .*inf", vol=_with(V, 0, np.inf))
    _raises(r"^volume must be positive at every particle; volume\[4\] = .*0\.0",
            vol=_with(V, 4, 0.0))
    _raises(r"^volume must be positive at every particle; volume\[1\] = .*-",
            vol=_with(V, 1, -V[1]))


def test_complex_volume_is_refused_naming_volume():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the ComplexWarning is not a refusal
        _raises(r"^volume must be real", vol=V.astype(complex) + 1e-3j)


def test_bad_fields_are_named():
    _raises(rf"^f must have shape \({N},\) or \({N}, m\)", f=F[:-1])
    _raises(rf"^f must have shape \({N},\) or \({N}, m\)", f=np.ones((N, 0)))
    _raises(rf"^f must have shape \({N},\) or \({N}, m\)", f=np.ones((N, 2, 2)))
    _raises(r"^f must be finite; f\[7\] = .*nan", f=_with(F, 7, np.nan))
    _raises(r"^f must be finite; f\[3, 1\] = .*-inf",
            f=_with(np.column_stack([F, F]), (3, 1), -np.inf))
    _raises(r"^f must be real", f=F.astype(complex))
    _raises(r"^f must be an array of real numbers", f=["x"] * N)


def test_bad_scalars_are_named():
    for h in (0.0, -1.0, np.nan, np.inf, "0.1", True, 1j):
        _raises(r"^h must be a positive finite number", h=h)
    for kappa in (0.0, -2.0, np.nan, "2"):
        _raises(r"^kappa must be a positive finite number", kappa=kappa)
    for limit in (0.0, -1.0, np.nan, np.inf, True):  # inf: one rule (sphconv.values)
        _raises(r"^cond_limit must be a positive finite number", cond_limit=limit)
    _raises(r"method", method="rk9_ig")
    _raises(r"kernel", kernel="cubic")


def test_support_radius_outside_float64s_range_is_named():
    _raises(r"^the support radius kappa h = 2e-160 must lie in \[1e-150, 1e\+150\]",
            h=1e-160)
    _raises(r"^the support radius kappa h = 2e\+151 must lie in", h=1e151)
    _raises(r"^the support radius kappa h", h=1.0, kappa=1e-151)


def test_max_coord_itself_is_accepted():
    # MAX_COORD is the largest allowed magnitude: squared offsets up to (2e150)^2 =
    # 4e300 stay finite.
    x = np.array([[MAX_COORD, 0.0], [MAX_COORD, 1.0], [-MAX_COORD, 0.0]])
    res = sphconv.gradient("sph_diff", x, np.ones(3), np.array([1.0, 2.0, 3.0]), h=1.0)
    assert res.n_neighbours.tolist() == [2, 2, 1]
    assert np.isfinite(res.grad).all()
