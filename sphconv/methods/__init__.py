"""Gradient methods: the registry, the method contract and the engines that run them.

Modules
-------
* ``registry``     the ``Method`` entries, ``METHODS``, ``get_method``, ``MAX_ORDER``
                   and the method contract as numbered rules (read it first);
* ``line``         the 1D line engine: sorted windows swept pair-table by offset;
* ``line_plain``   sph, sph_diff, kgc, cgck on it;
* ``line_closed``  rk1, rk2: the paper's closed forms;
* ``line_rkp``     rk0 ... rk6 (and rk1_solve, rk2_solve): the moment system of order p;
* ``linalg``       batched small Cholesky factorisation, triangular solves, inverse and
                   1-norm on chunk rows (used by line_rkp; written for a d-dimensional
                   engine to reuse);
* ``basis``        monomial exponent and moment index tables per (dimension, order).

A d-dimensional engine is to be added beside ``line`` as its own modules, reusing
``linalg`` and ``basis``, with its methods registered in ``registry`` (``Method.engine``
and ``Method.dims`` say which engine runs a method and where).
"""
from __future__ import annotations

from sphconv.statuses import FLAG_NAMES
from sphconv.methods.registry import MAX_ORDER, METHODS, Method, get_method

__all__ = ["Method", "METHODS", "get_method", "FLAG_NAMES", "MAX_ORDER"]
