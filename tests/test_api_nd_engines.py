"""The cells engine's determinism (threads, input order) and its 1D cross-check against the
line engine.

Tolerances: the round-off budget of ``nd_cases`` (``n_i max(cond_i, 1) eps max|f_j| /
h``) times ``FACTOR = 10``; measured ratios are stated at each use.  Thread counts
and cell-order inputs are compared bit for bit (method contract, rule 8: every
particle's terms are summed in a fixed order, fastmath off).
"""
from __future__ import annotations

import functools

import numba
import numpy as np
import pytest

import sphconv
from nd_cases import (BOTH, CORE, EPS, FACTOR, ND_METHODS, assert_within,
                      check_flag_contract, particles, roundoff, smooth_field)
from sphconv.api import bind, prepare
from sphconv.api import kernel_sums
from sphconv.statuses import FLAG_FEW, FLAG_ILLCOND, FLAG_SINGULAR
from sphconv.threads import limit_threads

# ------------------------------------------------------------------ threads

#: Big enough for several chunks of the parallel loop (cells.CELL_CHUNK = 256 particles).
BIG = {2: 40, 3: 11}  # 1681 and 1728 particles


@functools.cache
def _big(d, eta):
    x, vol, dx = particles("jittered", d, BIG[d], seed=21)
    f, _ = smooth_field(x)
    return x, vol, f, eta * dx


def _run_with_threads(method, prep, f, threads):
    call, res = bind(method, prep, f)
    call.threads = threads  # force the choice sphconv.threads would make
    with limit_threads(threads):
        call()
    return res


# rk5 and rk6 need 21 and 28 neighbours in 2D: eta = 2.2 gives them ~60.  In 3D (56 and
# 84 neighbours, 10^2 x 10^2 systems) they would cost seconds and run the same routine
# as rk3 and rk4 (methods.cells.rk.rk_nd), which are covered.
THREAD_CASES = [(m, 2) for m in ND_METHODS] + [(m, 3) for m in ND_METHODS
                                                if sphconv.METHODS[m].order <= 4]


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
@pytest.mark.parametrize("method,d", THREAD_CASES)
def test_one_and_two_threads_give_bit_identical_results(method, d):
    x, vol, f, h = _big(d, 2.2 if sphconv.METHODS[method].order >= 5 else 1.3)
    prep = prepare(x, vol, h)
    assert prep.n > 4 * 256
    one = _run_with_threads(method, prep, f, 1)
    two = _run_with_threads(method, prep, f, 2)
    assert np.array_equal(one.grad, two.grad, equal_nan=True)
    assert np.array_equal(one.cond, two.cond, equal_nan=True)
    assert np.array_equal(one.flag, two.flag)
    check_flag_contract(two, method)
    assert (two.flag == 0).sum() > prep.n // 2


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
@pytest.mark.parametrize("d", [2, 3])
def test_kernel_sums_at_one_and_two_threads_are_bit_identical(d):
    x, _, _, h = _big(d, 1.3)
    with limit_threads(1):
        one = kernel_sums(x, h)
    assert numba.get_num_threads() >= 2
    assert np.array_equal(one, kernel_sums(x, h))


# ------------------------------------------------------------------ input order


@functools.cache
def _mid(d):
    x, vol, dx = particles("jittered", d, {2: 12, 3: 5}[d], seed=8)
    f, _ = smooth_field(x)
    return x, vol, f, 1.3 * dx


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("method", CORE)
def test_permuting_the_input_permutes_the_results_to_roundoff(method, d):
    # Not bit for bit: the counting sort is stable, so the particles of a cell are
    # visited in their input order and a permutation reorders each particle's sums
    # (docs/conventions.md 11.1).  The same neighbours and flags, the gradients within
    # the round-off budget (measured ratio <= 0.17), cond to relative round-off.
    x, vol, f, h = _mid(d)
    p = np.random.default_rng(1).permutation(x.shape[0])
    base = sphconv.gradient(method, x, vol, f, h)
    res = sphconv.gradient(method, x[p], vol[p], f[p], h)
    assert np.array_equal(res.n_neighbours, base.n_neighbours[p])
    assert np.array_equal(res.flag, base.flag[p])
    ok = res.flag == 0
    bound = FACTOR * roundoff(res, x[p], f[p], h)
    assert_within(res.grad, base.grad[p], bound, ok, method)
    if np.isfinite(base.cond).any():
        c = base.cond[p][ok]
        rel = np.abs(res.cond[ok] - c) / c
        assert (rel <= FACTOR * res.n_neighbours[ok] * c * EPS).all()


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("method", CORE)
def test_input_already_in_cell_order_gives_bit_identical_results(method, d):
    # Feeding the particles in the cell list's own order leaves every sum unchanged: the
    # results are the original ones permuted, bit for bit (the gather of f and the
    # scatter of the results at perm[i] are exact).
    x, vol, f, h = _mid(d)
    order = prepare(x, vol, h).neighbours.order
    base = sphconv.gradient(method, x, vol, f, h)
    res = sphconv.gradient(method, x[order], vol[order], f[order], h)
    assert np.array_equal(res.grad, base.grad[order], equal_nan=True)
    assert np.array_equal(res.cond, base.cond[order], equal_nan=True)
    assert np.array_equal(res.flag, base.flag[order])


# ------------------------------------------------------------------ 1D cross-check

LAYOUTS_1D = ["nodes", "jittered", "random"]
ETAS_1D = [1.3, 2.0, 3.0]


@pytest.mark.parametrize("eta", ETAS_1D)
@pytest.mark.parametrize("layout", LAYOUTS_1D)
@pytest.mark.parametrize("method", BOTH)
def test_cells_engine_agrees_with_the_line_engine_in_1d(method, layout, eta):
    # x of shape (N,) runs the line engine, (N, 1) the cells engine: the same neighbours
    # and flags (but see below), gradients within the round-off budget (measured ratio
    # <= 0.62), and cond related as documented: equal for the moment systems, and for
    # kgc and cgck, whose cells cond is max(cond_1(M), ||M^-1||_1) (1 x 1 in 1D: 1 and
    # 1 / |A|), max(1, the line cond).  The cond tolerance: relative round-off of a
    # condition number, FACTOR n_i cond_i eps (measured <= 0.05 of it).
    x, vol = sphconv.make_particles(layout, 0.0, 1.0, 1.0 / 40, seed=3)
    h = eta / 40
    f = np.sin(3.0 * x) + x
    line = sphconv.gradient(method, x, vol, f, h)
    cells = sphconv.gradient(method, x.reshape(-1, 1), vol, f, h)
    assert line.grad.shape == (x.size,) and cells.grad.shape == (x.size, 1)
    assert np.array_equal(line.n_neighbours, cells.n_neighbours)
    assert np.array_equal(line.flag == 0, cells.flag == 0)
    assert np.array_equal(line.flag == FLAG_FEW, cells.flag == FLAG_FEW)
    # The one licensed difference: a system beyond float64's resolution (a neighbour of
    # zero weight at the support's edge, rk6 on nodes at eta = 2) may come out with a
    # non-positive pivot on one engine (singular) and a huge cond on the other.
    differ = line.flag != cells.flag
    assert np.isin(line.flag[differ], [FLAG_SINGULAR, FLAG_ILLCOND]).all()
    assert np.isin(cells.flag[differ], [FLAG_SINGULAR, FLAG_ILLCOND]).all()
    assert (np.fmin(line.cond, cells.cond)[differ] > 1.0 / EPS).all()
    check_flag_contract(cells, method)
    ok = line.flag == 0
    # rk5 and rk6 at eta = 1.3 have fewer neighbours than they need at every particle
    assert ok.any() or line.n_neighbours.max() < sphconv.METHODS[method].min_neighbours
    bound = FACTOR * np.maximum(roundoff(line, x.reshape(-1, 1), f, h),
                                roundoff(cells, x.reshape(-1, 1), f, h))
    assert_within(cells.grad[:, 0], line.grad, bound, ok, method)
    if method in ("sph", "sph_diff"):
        assert np.isnan(line.cond).all() and np.isnan(cells.cond).all()
        return
    want = np.maximum(1.0, line.cond) if method in ("kgc", "cgck") else line.cond
    rel = np.abs(cells.cond[ok] - want[ok]) / want[ok]
    tol = FACTOR * line.n_neighbours[ok] * want[ok] * EPS
    assert (rel <= tol).all(), float(np.max(rel / tol))
    if method in ("kgc", "cgck") and layout != "nodes":
        assert (line.cond[ok] < 1.0).any()  # the max(1, .) branch is exercised
