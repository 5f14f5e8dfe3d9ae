"""The test functions of one variable, with exact derivatives: ``power``, ``poly``,
``sin``, ``exp``, ``tanh``.

Contract
--------
:data:`FIELDS` lists their :class:`sphconv.fields.registry.Field` entries, ``dims =
(1,)``, which the package registers.  ``evaluate(x, **params)`` returns ``(f,
dfdx)``, two float64 arrays of the shape of ``x`` (any shape, element by element; the
products of ``power`` and ``poly`` also take complex ``x``, for the complex-step test).

* ``power``  scale * (x - c)^p + offset        p a whole number >= 0
* ``poly``   sum_k coeffs[k] (x - c)^k
* ``sin``    scale * sin(k x + phase) + offset
* ``exp``    scale * exp(k (x - c)) + offset
* ``tanh``   scale * tanh((x - c) / width) + offset, a front of the given width

Every evaluator uses only the operations of :mod:`sphconv.fields.ops` (whose docstring
says why, and the order of operations of ``power`` and ``poly``), so that its values
stay the same on every machine.  To add a function, write its evaluator and add one
``Field`` line to :data:`FIELDS`.  tests/test_fields.py pins values of each.
"""
from __future__ import annotations


import numpy as np

from sphconv.fields.ops import COS, EXP, SIN, TANH, ipow, libm
from sphconv.fields.registry import Field
from sphconv.limits import MAX_DEGREE
from sphconv.values import is_finite_real, is_whole

__all__ = ["FIELDS", "check_param"]


def _power(x, p, c, scale, offset):
    r = x - c
    f = scale * ipow(r, p) + offset
    d = (scale * p) * ipow(r, p - 1) if p > 0 else np.zeros_like(r)
    return f, d


def _poly(x, coeffs, c):
    r = x - c
    f = np.zeros_like(r)
    d = np.zeros_like(r)
    for k in range(len(coeffs) - 1, -1, -1):  # Horner for f and f'
        d = d * r + f
        f = f * r + coeffs[k]
    return f, d


def _sin(x, k, phase, scale, offset):
    a = k * x + phase
    return scale * libm(SIN, a) + offset, (scale * k) * libm(COS, a)


def _exp(x, k, c, scale, offset):
    e = libm(EXP, k * (x - c))
    return scale * e + offset, (scale * k) * e


def _tanh(x, c, width, scale, offset):
    u = (x - c) / width
    t = libm(TANH, u)
    # d tanh/du = sech^2 u = 4 e / (1 + e)^2 with e = exp(-2 |u|): no overflow, and
    # accurate to a few ulp in the tails, where 1 - t^2 loses every digit as t -> +-1.
    e = libm(EXP, -2.0 * np.abs(u))
    return scale * t + offset, scale * (4.0 * e / ((1.0 + e) * (1.0 + e))) / width



def check_param(name: str, key: str, value, where: str):
    """One parameter (a known ``key``) of the function ``name`` of this module, checked
    and normalised: a finite real number (not a bool, not complex) as float; ``p`` of
    ``power`` a whole number in [0, :data:`sphconv.limits.MAX_DEGREE`] as int; ``width``
    of ``tanh`` positive; ``coeffs`` of ``poly`` a non-empty list (or tuple or 1D array)
    of at most ``MAX_DEGREE + 1`` finite real numbers, as a list of float.  ValueError
    starting with ``where`` (e.g. "parameter 'p' of 'power'") otherwise."""
    if key == "coeffs":
        items = list(value) if isinstance(value, (list, tuple, np.ndarray)) else None
        if (not items or np.ndim(value) != 1 or len(items) > MAX_DEGREE + 1
                or not all(is_finite_real(v) for v in items)):
            raise ValueError(f"{where} must be a non-empty list of at most {MAX_DEGREE + 1} "
                             f"finite real numbers; got {value!r:.80}")
        return [float(v) for v in items]
    if key == "p":
        if not is_whole(value) or not 0 <= value <= MAX_DEGREE:
            raise ValueError(f"{where} must be a whole number in [0, {MAX_DEGREE}]; "
                             f"got {value!r:.80}")
        return int(value)
    if not is_finite_real(value):
        raise ValueError(f"{where} must be a finite real number; got {value!r:.80}")
    value = float(value)
    if key == "width" and not value > 0:
        raise ValueError(f"{where} must be positive; got {value!r}")
    return value


def _field(name, evaluate, params, formula) -> Field:
    return Field(name, evaluate, params, formula, dims=(1,), check=check_param)


#: The functions of one variable, in registry order.
FIELDS = (
    _field("power", _power, {"p": 2, "c": 1.0, "scale": 1.0, "offset": 0.0},
           "scale * (x - c)^p + offset"),
    _field("poly", _poly, {"coeffs": [0.0, 1.0], "c": 0.0}, "sum_k coeffs[k] (x - c)^k"),
    _field("sin", _sin, {"k": 1.0, "phase": 0.0, "scale": 1.0, "offset": 0.0},
           "scale * sin(k x + phase) + offset"),
    _field("exp", _exp, {"k": 1.0, "c": 0.0, "scale": 1.0, "offset": 0.0},
           "scale * exp(k (x - c)) + offset"),
    _field("tanh", _tanh, {"c": 1.0, "width": 0.1, "scale": 1.0, "offset": 0.0},
           "scale * tanh((x - c) / width) + offset"),
)
