"""Monomial bases and moment index tables (sphconv.methods.basis)."""
from __future__ import annotations

from math import comb

import numpy as np
import pytest

from sphconv.methods import basis
from sphconv.methods.line.rkp import _hankel_index


@pytest.mark.parametrize("dim,order,count", [(1, 2, 3), (2, 2, 6), (3, 2, 10), (1, 0, 1),
                                             (2, 0, 1), (3, 1, 4), (2, 3, 10), (3, 3, 20),
                                             (1, 6, 7), (2, 6, 28), (3, 6, 84)])
def test_number_of_terms(dim, order, count):
    assert basis.n_terms(dim, order) == count == basis.exponents(dim, order).shape[0]
    assert basis.exponents(dim, order).shape == (count, dim)


def test_documented_order():
    # Graded, then descending lexicographic: the docstring's examples, spelled out.
    assert basis.exponents(1, 3).tolist() == [[0], [1], [2], [3]]
    assert basis.exponents(2, 2).tolist() == [[0, 0], [1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]
    assert basis.exponents(3, 1).tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("order", [0, 1, 2, 4])
def test_exponents_are_every_monomial_once_graded_then_lexicographic(dim, order):
    e = basis.exponents(dim, order)
    assert e.dtype == np.int64 and np.all(e >= 0)
    tuples = [tuple(r) for r in e.tolist()]
    assert len(set(tuples)) == len(tuples) == comb(order + dim, dim)
    assert all(sum(t) <= order for t in tuples)
    keys = [(sum(t), tuple(-v for v in t)) for t in tuples]
    assert keys == sorted(keys)
    # A basis of order p is the head of the basis of order p + 1.
    assert np.array_equal(basis.exponents(dim, order + 1)[:len(tuples)], e)


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("order", [0, 1, 2, 3])
def test_pair_index_points_at_the_sum_of_exponents(dim, order):
    e = basis.exponents(dim, order)
    e2 = basis.exponents(dim, 2 * order)
    idx = basis.pair_index(dim, order)
    assert idx.shape == (e.shape[0], e.shape[0]) and np.array_equal(idx, idx.T)
    for a in range(e.shape[0]):
        for b in range(e.shape[0]):
            assert np.array_equal(e2[idx[a, b]], e[a] + e[b])


@pytest.mark.parametrize("order", range(7))
def test_line_engine_uses_the_1d_table(order):
    # The line engine's Hankel matrix M_rc = M_{r+c} is the 1D pair table.
    idx = basis.pair_index(1, order)
    assert np.array_equal(idx, np.add.outer(np.arange(order + 1), np.arange(order + 1)))
    assert np.array_equal(_hankel_index(order + 1, 0), idx.ravel().astype(np.uint64))
    assert np.array_equal(_hankel_index(order + 1, 5), idx.ravel().astype(np.uint64) + 5)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_derivative_index(dim):
    e = basis.exponents(dim, 3)
    for axis in range(dim):
        coef, index = basis.derivative_index(dim, 3, axis)
        for a in range(e.shape[0]):
            assert coef[a] == e[a, axis]
            if coef[a] == 0:
                assert index[a] == -1
            else:
                lowered = e[a].copy()
                lowered[axis] -= 1
                assert np.array_equal(e[index[a]], lowered)


def test_tables_are_read_only_and_arguments_checked():
    with pytest.raises(ValueError):
        basis.exponents(2, 2)[0, 0] = 5
    for bad in [(0, 1), (4, 1), (2, -1), (2, 1.5)]:
        with pytest.raises(ValueError):
            basis.n_terms(*bad)
    with pytest.raises(ValueError, match="axis"):
        basis.derivative_index(2, 1, 2)
