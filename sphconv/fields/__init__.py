"""Analytic test functions with exact gradients, in 1, 2 and 3 dimensions: the fields a
study differentiates.

Contract
--------
:data:`FIELDS` is the one registry: name -> :class:`Field` (``params`` with their
defaults, ``dims``, ``formula``, ``evaluate``).  It is filled here, in this order, from
:data:`sphconv.fields.interval.FIELDS` (``power``, ``poly``, ``sin``, ``exp``,
``tanh``: functions of one variable, element by element) and
:data:`sphconv.fields.anydim.FIELDS` (``mono``, ``waves``, ``sinexp``, ``front``,
``bump``: functions of x in d = 1, 2, 3, x of shape (N, d)).

``make_field(name, *, label=None, **params)`` checks the parameters and returns a
:class:`FieldSpec`; calling it evaluates ``(f, gradient)`` at x, checked (finite real
numbers, a shape the function accepts).  ``name`` may also be a user's
``"package.module:function"`` (:mod:`sphconv.fields.user`, whose ``check_function``
verifies such a function's shapes, finiteness and gradient).

Every built-in function keeps to the operations of :mod:`sphconv.fields.ops`, so that
its values are the same on every machine: bit for bit everywhere for ``power``,
``poly`` and ``mono``, for a given C library and FMA support for the others (that
module's docstring).

Modules
-------
* :mod:`~sphconv.fields.registry`: :class:`Field`, :class:`FieldSpec`, :data:`FIELDS`,
  :func:`make_field`, :func:`check_field_param`, :func:`check_label`.
* :mod:`~sphconv.fields.ops`: ``ipow`` and ``libm``, the machine-independent operations.
* :mod:`~sphconv.fields.interval`, :mod:`~sphconv.fields.anydim`: the functions.
* :mod:`~sphconv.fields.user`: the user's functions.

Imports run one way: ops, user <- registry <- interval, anydim <- this package.
"""
from sphconv.fields import anydim, interval
from sphconv.fields.registry import (FIELDS, MAX_LABEL, Field, FieldSpec, check_field_param,
                                     check_label, make_field, register)

__all__ = ["FIELDS", "Field", "FieldSpec", "make_field", "check_field_param", "check_label",
           "MAX_LABEL"]

for _entry in (*interval.FIELDS, *anydim.FIELDS):
    register(_entry)
del _entry
