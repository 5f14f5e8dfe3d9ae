"""Monomial bases and moment index tables per (dimension, order), in plain NumPy.

The polynomial basis of order p in d dimensions holds the monomials
``s^e = s_1^e_1 ... s_d^e_d`` with ``|e| = e_1 + ... + e_d <= p``; there are
``C(p + d, d)`` of them (3 / 6 / 10 for p = 2 in d = 1 / 2 / 3).

Fixed order of the terms (what every table here and every engine uses)
---------------------------------------------------------------------
Graded, then lexicographic: by total degree ``|e|`` ascending, and within one degree
by the exponent tuple in descending lexicographic order, so the first coordinate's
power falls first.  For d = 2, p = 2: ``1, s1, s2, s1^2, s1 s2, s2^2``; for d = 1
term k is simply ``s^k``, the trivial table the line engine (``methods.line.rkp``) uses
implicitly: its moment matrix ``M_ab = M_{a+b}`` is the Hankel matrix that
``pair_index(1, p)`` describes.

Tables
------
* ``exponents(d, p)``: int64 ``(n_terms(d, p), d)``, row a the exponent tuple of
  term a;
* ``pair_index(d, p)``: int64 ``(n, n)``, entry (a, b) the index of the term
  ``e_a + e_b`` in ``exponents(d, 2 p)``: where the moment matrix entry
  ``M_ab = sum V W s^(e_a + e_b)`` is found among the ``n_terms(d, 2 p)`` moments;
* ``derivative_index(d, p, axis)``: ``(coef, index)``, int64 ``(n,)`` each:
  ``d/ds_axis s^e_a = coef[a] s^(e_a - unit_axis)`` with that term at
  ``index[a]`` of the same basis (``coef = 0, index = -1`` for a constant in that
  axis).

Every table is computed once per argument tuple and returned read-only.
"""
from __future__ import annotations

from functools import cache
from math import comb

import numpy as np

__all__ = ["MAX_DIM", "n_terms", "exponents", "term_index", "pair_index",
           "derivative_index"]

#: Largest spatial dimension the tables are defined for.
MAX_DIM = 3


def _check(dim: int, order: int) -> None:
    if not (isinstance(dim, (int, np.integer)) and 1 <= dim <= MAX_DIM):
        raise ValueError(f"dimension must be 1, 2 or 3; got {dim!r}")
    if not (isinstance(order, (int, np.integer)) and order >= 0):
        raise ValueError(f"order must be a non-negative integer; got {order!r}")


def n_terms(dim: int, order: int) -> int:
    """Number of monomials of total degree <= order in ``dim`` variables."""
    _check(dim, order)
    return comb(order + dim, dim)


def _compositions(dim: int, degree: int):
    """Exponent tuples of total ``degree``, descending lexicographic."""
    if dim == 1:
        yield (degree,)
        return
    for first in range(degree, -1, -1):
        for rest in _compositions(dim - 1, degree - first):
            yield (first, *rest)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@cache
def exponents(dim: int, order: int) -> np.ndarray:
    """Exponent tuples of the basis, graded then lexicographic (module docstring)."""
    _check(dim, order)
    rows = [e for deg in range(order + 1) for e in _compositions(dim, deg)]
    return _frozen(np.array(rows, dtype=np.int64).reshape(len(rows), dim))


def term_index(dim: int, order: int) -> dict:
    """``{exponent tuple: position}`` of the basis of ``exponents(dim, order)``."""
    return {tuple(int(v) for v in e): a for a, e in enumerate(exponents(dim, order))}


@cache
def pair_index(dim: int, order: int) -> np.ndarray:
    """Entry (a, b): index of ``e_a + e_b`` in ``exponents(dim, 2 order)``."""
    exps = exponents(dim, order)
    where = term_index(dim, 2 * order)
    n = exps.shape[0]
    out = np.empty((n, n), dtype=np.int64)
    for a in range(n):
        for b in range(n):
            out[a, b] = where[tuple(int(v) for v in exps[a] + exps[b])]
    return _frozen(out)


@cache
def derivative_index(dim: int, order: int, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """``(coef, index)`` of ``d/ds_axis`` on each term of the basis (module docstring)."""
    exps = exponents(dim, order)
    if not (isinstance(axis, (int, np.integer)) and 0 <= axis < dim):
        raise ValueError(f"axis must be in 0..{dim - 1}; got {axis!r}")
    where = term_index(dim, order)
    coef = exps[:, axis].copy()
    index = np.full(exps.shape[0], -1, dtype=np.int64)
    for a, e in enumerate(exps):
        if e[axis] > 0:
            lowered = e.copy()
            lowered[axis] -= 1
            index[a] = where[tuple(int(v) for v in lowered)]
    return _frozen(coef), _frozen(index)
