"""Batched small solves (sphconv.methods.linalg) against the per-matrix twins of
tests/reference.py, bit for bit.

The batched functions do the textbook operations in the textbook order for every
particle of a chunk (fastmath off), so they must equal the plain-Python twins exactly,
whatever the batch size, the row stride or the neighbours of a particle in the batch.
"""
from __future__ import annotations

import numpy as np
import pytest

import reference as ref
from sphconv.methods import linalg


def _spd_batch(rng, n, cnt, bad=()):
    """``cnt`` random symmetric positive definite n x n matrices (as lists), with the
    particles in ``bad`` made indefinite; condition numbers up to ~1e6."""
    mats = []
    for q in range(cnt):
        a = rng.standard_normal((n, n))
        m = a @ a.T + 10.0 ** rng.uniform(-6, 0) * np.eye(n)
        if q in bad:
            m[n - 1, n - 1] = -1.0
        mats.append(m.tolist())
    return mats


def _rows(mats, n, ld):
    """The chunk-row layout of a batch: entry (r, c) of particle q at (r n + c) ld + q."""
    out = np.full(n * n * ld, np.nan)
    for q, m in enumerate(mats):
        for r in range(n):
            for c in range(n):
                out[(r * n + c) * ld + q] = m[r][c]
    return out


def _entry(a, n, ld, q):
    return [[float(a[(r * n + c) * ld + q]) for c in range(n)] for r in range(n)]


@pytest.mark.parametrize("n", [1, 2, 3, 5, 7])
@pytest.mark.parametrize("cnt,ld", [(1, 1), (13, 16), (37, 45)])
def test_batched_cholesky_inverse_and_solve_match_the_twin(n, cnt, ld):
    rng = np.random.default_rng(100 * n + cnt)
    bad = {cnt // 2} if cnt > 2 and n > 1 else set()
    mats = _spd_batch(rng, n, cnt, bad)
    A = _rows(mats, n, ld)
    idx = linalg.dense_index(n)
    t1, t2 = np.empty(ld), np.empty(ld)
    nrm = np.empty(ld)
    linalg.norm1(A, idx, n, cnt, ld, nrm, t1)
    L = np.zeros(n * n * ld)
    ok = np.ones(ld, dtype=np.bool_)
    linalg.cholesky(A, idx, n, cnt, ld, L, ok, t1, t2)
    V = np.empty(n * n * ld)
    linalg.inverse(L, n, cnt, ld, V, t1)
    rhs = rng.standard_normal((n, ld))
    B = np.concatenate([np.full(3 * ld, np.nan), rhs.ravel()])  # rhs rows from row 3
    X = np.full(n * ld, np.nan)
    linalg.solve(L, n, cnt, ld, B, 3, -1, X, 0, 1, t1)
    E = np.empty(n * ld)
    linalg.solve(L, n, cnt, ld, B, 3, 0, E, 0, 1, t1)  # e0, B ignored
    for q, m in enumerate(mats):
        assert nrm[q] == ref.max_row_sum(m)
        low = ref.cholesky_lower(m)
        assert bool(ok[q]) == (low is not None) == (q not in bad), q
        if low is None:
            continue
        got = _entry(L, n, ld, q)
        assert all(got[r][c] == low[r][c] for r in range(n) for c in range(r + 1)), q
        assert _entry(V, n, ld, q) == ref.chol_inverse(low), q
        assert [float(X[r * ld + q]) for r in range(n)] == ref.chol_solve(low, list(rhs[:, q]))
        e0 = [1.0] + [0.0] * (n - 1)
        assert [float(E[r * ld + q]) for r in range(n)] == ref.chol_solve(low, e0)
    # Positions past cnt are never written.
    assert np.all(np.isnan(X.reshape(n, ld)[:, cnt:]))


def test_index_points_entries_at_shared_rows():
    # A Hankel matrix M_rc = m_{r+c} read in place from 2n - 1 moment rows gives the
    # same factor as the matrix written out densely.
    rng = np.random.default_rng(7)
    n, cnt, ld = 4, 9, 11
    pts = rng.uniform(-1.0, 1.0, (cnt, 12))
    moments = np.zeros((2 * n - 1) * ld)
    for q in range(cnt):
        for k in range(2 * n - 1):
            moments[k * ld + q] = float(np.sum(pts[q] ** k))
    hankel = np.array([[r + c for c in range(n)] for r in range(n)], dtype=np.uint64).ravel()
    t1, t2 = np.empty(ld), np.empty(ld)
    L = np.zeros(n * n * ld)
    ok = np.ones(ld, dtype=np.bool_)
    linalg.cholesky(moments, hankel, n, cnt, ld, L, ok, t1, t2)
    nrm = np.empty(ld)
    linalg.norm1(moments, hankel, n, cnt, ld, nrm, t1)
    for q in range(cnt):
        mat = [[float(moments[(r + c) * ld + q]) for c in range(n)] for r in range(n)]
        low = ref.cholesky_lower(mat)
        assert ok[q] and low is not None
        got = _entry(L, n, ld, q)
        assert all(got[r][c] == low[r][c] for r in range(n) for c in range(r + 1))
        assert nrm[q] == ref.max_row_sum(mat)


def test_dense_index():
    assert np.array_equal(linalg.dense_index(3), np.arange(9, dtype=np.uint64))
    assert linalg.dense_index(3).dtype == np.uint64
