"""The public API (sphconv.gradient / prepare): validation, results, thread invariance."""
from __future__ import annotations

import doctest
import math
import re
from pathlib import Path

import numba
import numpy as np
import pytest

import reference as ref
import sphconv
import sphconv.api
import sphconv.api.evaluate
import sphconv.api.prepared

METHODS = sphconv.METHODS


@pytest.fixture
def case():
    x, vol = sphconv.make_particles("nodes", 0.0, 2.0, 0.1)
    return x, vol, (x - 1.0) ** 2, 0.2


# ------------------------------------------------------------------ validation


def _bad(case, match, **changes):
    x, vol, f, h = case
    kwargs = dict(method="rk2", x=x, volume=vol, f=f, h=h)
    kwargs.update(changes)
    with pytest.raises(ValueError, match=match):
        sphconv.gradient(**kwargs)


def test_unknown_method_suggests_close_name(case):
    _bad(case, r"unknown method 'rk22'.*did you mean 'rk2'", method="rk22")
    _bad(case, r"unknown method 'kcg'.*did you mean 'kgc'", method="kcg")
    _bad(case, r"unknown method.*allowed: .*rk2", method="no_such_method")


def test_unknown_kernel_suggests_close_name(case):
    _bad(case, r"unknown kernel 'cubic'.*did you mean 'cubic_spline'", kernel="cubic")
    _bad(case, r"unknown kernel 'wendland_c3'.*did you mean 'wendland_c", kernel="wendland_c3")


@pytest.mark.parametrize("name", ["volume", "f"])
def test_length_mismatch(case, name):
    x, vol, f, h = case
    arr = {"volume": vol, "f": f}[name][:-1]
    _bad(case, rf"{name} has {x.size - 1} values but x has {x.size}", **{name: arr})


@pytest.mark.parametrize("name", ["x", "volume", "f"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_values(case, name, value):
    x, vol, f, h = case
    arr = {"x": x, "volume": vol, "f": f}[name].copy()
    arr[3] = value
    _bad(case, rf"{name} must be finite; {name}\[3\]", **{name: arr})


def test_unsorted_x(case):
    x, vol, f, h = case
    xs = x.copy()
    xs[4], xs[5] = xs[5], xs[4]
    _bad(case, r"x must be strictly increasing; x\[4\]", x=xs)


def test_duplicate_x(case):
    x, vol, f, h = case
    xd = x.copy()
    xd[6] = xd[5]
    _bad(case, r"strictly increasing.*coincident", x=xd)


@pytest.mark.parametrize("h", [0.0, -0.1, math.nan, math.inf, "0.2", None])
def test_bad_h(case, h):
    _bad(case, r"h must be a positive finite number", h=h)


@pytest.mark.parametrize("kappa", [0.0, -2.0, math.nan, math.inf])
def test_bad_kappa(case, kappa):
    _bad(case, r"kappa must be a positive finite number", kappa=kappa)


@pytest.mark.parametrize("cond_limit", [0.0, -1.0, math.nan, math.inf, True, "1e12", None])
def test_bad_cond_limit(case, cond_limit):  # inf: one rule for every validator (sphconv.values)
    _bad(case, r"cond_limit must be a positive finite number", cond_limit=cond_limit)


@pytest.mark.parametrize("name", ["x", "volume", "f"])
def test_non_1d_arrays(case, name):
    x, vol, f, h = case
    arr = {"x": x, "volume": vol, "f": f}[name]
    if name == "x":  # a 2D x is a d-dimensional particle set (the cells engine): (1, n) has d = n
        _bad(case, rf"x must have shape \(N,\) or \(N, d\) with d = 1, 2 or 3; got shape "
             rf"\(1, {x.size}\)", x=arr[None, :])
        return
    if name == "f":  # a 2D f is m fields at once: (n, 1) is fine, (1, n) is not
        _bad(case, rf"f must have shape \({x.size},\) or \({x.size}, m\)", f=arr[None, :])
        return
    _bad(case, rf"{name} must be a 1D array; got shape \(1, {x.size}\)", **{name: arr[None, :]})
    _bad(case, rf"{name} must be a 1D array; got shape \({x.size}, 1\)", **{name: arr[:, None]})


def test_empty_x(case):
    e = np.array([])
    _bad(case, r"x is empty", x=e, volume=e, f=e)


@pytest.mark.parametrize("value", [0.0, -0.1])
def test_non_positive_volume(case, value):
    x, vol, f, h = case
    v = vol.copy()
    v[2] = value
    _bad(case, r"volume must be positive", volume=v)


def test_numpy_scalars_are_accepted_for_h_and_cond_limit(case):
    # h and cond_limit often come out of NumPy arithmetic; a positive NumPy integer is a
    # valid value, not "not a positive finite number".
    x, vol, f, _ = case
    ref_res = sphconv.gradient("rk2", x, vol, f, 1.0, cond_limit=1e12)
    for h in (np.float64(1.0), np.float32(1.0), np.int64(1), 1):
        res = sphconv.gradient("rk2", x, vol, f, h)
        assert np.array_equal(res.grad, ref_res.grad), type(h)
    res = sphconv.gradient("rk2", x, vol, f, 1.0, cond_limit=np.int64(10 ** 12))
    assert np.array_equal(res.grad, ref_res.grad)


# ------------------------------------------------------------------ results


def test_docstring_example_runs():
    # the package's examples (both engines) and prepare's
    for mod in (sphconv.api, sphconv.api.prepared):
        failures, tried = doctest.testmod(mod, verbose=False)
        assert tried >= 1 and failures == 0, mod.__name__


def test_result_fields_and_counts(case):
    x, vol, f, h = case
    for method in METHODS:
        res = sphconv.gradient(method, x, vol, f, h)
        for arr in (res.grad, res.cond, res.flag, res.n_neighbours):
            assert arr.shape == x.shape
        assert res.grad.dtype == np.float64 and res.flag.dtype == np.int8
        lo, hi = sphconv.windows(x, 2.0 * h)
        assert np.array_equal(res.n_neighbours, hi - lo)
        assert res.n_singular == int(np.count_nonzero(res.flag))
        counts = res.flag_counts()
        assert set(counts) == {"too_few_neighbours", "singular", "ill_conditioned", "overflow"}
        assert sum(counts.values()) == res.n_singular
        assert np.array_equal(np.isnan(res.grad), res.flag != 0)


def test_prepare_and_run_prepared_equal_gradient(case):
    x, vol, f, h = case
    prepared = sphconv.prepare(x, vol, h)
    for method in METHODS:
        a = sphconv.api.run_prepared(method, prepared, f)
        b = sphconv.gradient(method, x, vol, f, h)
        assert np.array_equal(a.grad, b.grad, equal_nan=True)
        assert np.array_equal(a.flag, b.flag)


def test_prepare_returns_the_prepared_state(case):
    x, vol, f, h = case
    for kernel, kappa in (("cubic_spline", None), ("quintic_spline", 2.5)):
        prep = sphconv.prepare(list(x), list(vol), h, kernel, kappa)
        assert isinstance(prep, sphconv.api.Prepared)
        assert prep.x.dtype == np.float64 and prep.x.shape == x.shape == prep.volume.shape
        assert np.array_equal(prep.x, x) and np.array_equal(prep.volume, vol)
        kern = sphconv.get_kernel(kernel)
        assert prep.kernel is kern and type(prep.h) is float and prep.h == h
        assert prep.kappa == (kern.kappa if kappa is None else kappa)
        assert prep.radius == prep.kappa * h
        assert (prep.qscale, prep.norm) == kern.scaled(kappa)
        lo, hi = sphconv.windows(x, prep.radius)
        assert np.array_equal(prep.neighbours.lo, lo) and np.array_equal(prep.neighbours.hi, hi)
        assert np.array_equal(prep.neighbours.n_neighbours, hi - lo)
        assert prep.neighbours.n_pairs == int((hi - lo).sum()) and prep.n == x.size
    with pytest.raises(AttributeError):  # frozen: a Prepared cannot drift from its arrays
        prep.h = 1.0


def test_one_prepared_serves_every_method_field_and_cond_limit(case):
    x, vol, f, h = case
    prep = sphconv.prepare(x, vol, h)
    for g in (f, np.sin(3.0 * x)):
        for method in ("sph", "kgc", "rk2", "rk4"):
            for cond_limit in (1e12, 10.0):
                a = sphconv.api.run_prepared(method, prep, g, cond_limit)
                b = sphconv.gradient(method, x, vol, g, h, cond_limit=cond_limit)
                for name in ("grad", "cond", "flag", "n_neighbours"):
                    assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True)
    # cond_limit=10 flags rk4 particles that 1e12 does not: the limit really reaches the call
    assert sphconv.api.run_prepared("rk4", prep, f, 10.0).n_singular > \
        sphconv.api.run_prepared("rk4", prep, f).n_singular


def test_bind_call_rewrites_its_result_and_bind_validates(case):
    x, vol, f, h = case
    prep = sphconv.prepare(x, vol, h)
    call, res = sphconv.api.bind("rk2", prep, f)
    call()
    first = res.grad.copy()
    res.grad[:] = 0.0
    call()
    assert np.array_equal(res.grad, first)
    with pytest.raises(ValueError, match=r"f has 3 values but x has"):
        sphconv.api.bind("rk2", prep, f[:3])
    with pytest.raises(ValueError, match=r"cond_limit must be a positive finite number"):
        sphconv.api.bind("rk2", prep, f, 0.0)


def test_evaluate_into_is_the_only_caller_of_a_routine():
    # One place per engine spells the routine's arguments (_run: the line engine's 14,
    # _run_cells: the cells engine's 17); a second copy could pass them in another order and
    # still run.  (A textual check: it catches `.routine(` and a routine called with the
    # prepared positions first, the ways a caller would write it.)
    root = Path(sphconv.__file__).resolve().parent
    files = [*root.rglob("*.py"), *(root.parent / "benchmarks").glob("*.py")]
    pattern = r"\.routine\(|routine\(\s*prepared\.x"
    callers = sorted(str(p.relative_to(root.parent)) for p in files
                     if re.search(pattern, p.read_text()))
    assert callers == ["sphconv/api/evaluate.py"]
    assert len(re.findall(pattern, (root / "api" / "evaluate.py").read_text())) == 2


def test_inputs_are_not_modified(case):
    x, vol, f, h = case
    copies = [a.copy() for a in (x, vol, f)]
    for method in METHODS:
        sphconv.gradient(method, x, vol, f, h)
    for a, b in zip((x, vol, f), copies):
        assert np.array_equal(a, b)


def test_list_inputs_accepted(case):
    x, vol, f, h = case
    a = sphconv.gradient("kgc", list(x), list(vol), list(f), h)
    b = sphconv.gradient("kgc", x, vol, f, h)
    assert np.array_equal(a.grad, b.grad)


@pytest.mark.parametrize("kernel", list(sphconv.KERNELS))
@pytest.mark.parametrize("kappa", [None, 1.5, 3.0])
def test_support_radius_follows_kernel_and_kappa(kernel, kappa):
    x, vol = sphconv.make_particles("jittered", 0.0, 2.0, 0.05, seed=1)
    h = 0.1
    res = sphconv.gradient("rk1", x, vol, x, h, kernel=kernel, kappa=kappa)
    radius = ref.support_radius(kernel, h, kappa)
    brute = [nb.size for nb in ref.brute_neighbours(x, radius)]
    assert np.array_equal(res.n_neighbours, brute)


def test_single_particle():
    for method, meth in METHODS.items():
        res = sphconv.gradient(method, [0.5], [1.0], [2.0], 0.1)
        if meth.min_neighbours > 1:
            assert res.flag[0] == 1 and np.isnan(res.grad[0])
        else:
            assert res.flag[0] == 0 and res.grad[0] == 0.0


# ------------------------------------------------------------------ threads


@pytest.fixture
def restore_threads():
    before = numba.get_num_threads()
    yield
    numba.set_num_threads(before)


def test_thread_count_invariance(restore_threads):
    # Every particle is computed independently (no reductions across particles), so the
    # result must not depend on how prange splits the work: bit for bit, NaNs included.
    # 5001 particles = 20 chunks of rkp's 256 and ~2500 particles per thread.
    n_max = numba.config.NUMBA_NUM_THREADS
    assert n_max >= 2, "need >= 2 Numba threads to test invariance (conftest sets it)"
    x, vol = sphconv.make_particles("random", 0.0, 2.0, 2.0 / 5000, seed=3)
    h = 1.5 * 2.0 / 5000
    f = np.sin(5.0 * x) + x ** 3
    prepared = sphconv.prepare(x, vol, h)
    results = {}
    for threads in (1, n_max):
        numba.set_num_threads(threads)
        assert numba.get_num_threads() == threads
        results[threads] = {m: sphconv.api.run_prepared(m, prepared, f) for m in METHODS}
    n_flagged = 0
    for m in METHODS:
        a, b = results[1][m], results[n_max][m]
        assert np.array_equal(a.grad, b.grad, equal_nan=True), m
        assert np.array_equal(a.cond, b.cond, equal_nan=True), m
        assert np.array_equal(a.flag, b.flag), m
        n_flagged += a.n_singular
    assert n_flagged > 0, "the case should include flagged (NaN) particles"
