"""Analytic test functions with exact derivatives, and their registry.

Contract
--------
``FIELDS[name]`` is a ``Field`` with ``params`` (the allowed parameters and their
defaults) and ``evaluate(x, **params) -> (f, dfdx)``, two float64 arrays.
``make_field(name, **params)`` validates the parameters and returns a ``FieldSpec``
whose ``label`` is stable (it names the case in tables and figures).

* ``power``  scale * (x - c)^p + offset        p a whole number >= 0
* ``poly``   sum_k coeffs[k] (x - c)^k
* ``sin``    scale * sin(k x + phase) + offset
* ``exp``    scale * exp(k (x - c)) + offset
* ``tanh``   scale * tanh((x - c) / width) + offset, a front of the given width

To add a function, write its evaluator and add one ``Field`` line to ``FIELDS``.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from .util import did_you_mean

__all__ = ["Field", "FieldSpec", "FIELDS", "make_field"]


def _power(x, p, c, scale, offset):
    r = x - c
    f = scale * r ** p + offset
    d = scale * p * r ** (p - 1) if p > 0 else np.zeros_like(x)
    return f, d


def _poly(x, coeffs, c):
    r = x - c
    f = np.zeros_like(x)
    d = np.zeros_like(x)
    for k in range(len(coeffs) - 1, -1, -1):  # Horner for f and f'
        d = d * r + f
        f = f * r + coeffs[k]
    return f, d


def _sin(x, k, phase, scale, offset):
    return scale * np.sin(k * x + phase) + offset, scale * k * np.cos(k * x + phase)


def _exp(x, k, c, scale, offset):
    e = np.exp(k * (x - c))
    return scale * e + offset, scale * k * e


def _tanh(x, c, width, scale, offset):
    t = np.tanh((x - c) / width)
    return scale * t + offset, scale * (1.0 - t * t) / width


@dataclass(frozen=True)
class Field:
    name: str
    evaluate: object
    params: dict
    formula: str
    degree: int | None = None  # polynomial degree, or None when not a polynomial


@dataclass(frozen=True)
class FieldSpec:
    """A field with its parameters fixed; ``label`` names it in tables."""

    name: str
    params: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        base = FIELDS[self.name].params
        shown = {k: v for k, v in self.params.items() if v != base[k]}
        if self.name == "power":
            shown.setdefault("p", self.params["p"])
        if not shown:
            return self.name
        inner = ",".join(f"{k}={_fmt(v)}" for k, v in sorted(shown.items()))
        return f"{self.name}({inner})"

    @property
    def params_json(self) -> str:
        return json.dumps(self.params, sort_keys=True)

    @property
    def degree(self):
        if self.name == "power":
            return int(self.params["p"])
        if self.name == "poly":
            return len(self.params["coeffs"]) - 1
        return None

    def __call__(self, x):
        return FIELDS[self.name].evaluate(np.asarray(x, dtype=np.float64), **self.params)


def _fmt(v):
    if isinstance(v, (list, tuple)):
        return "[" + ";".join(_fmt(u) for u in v) + "]"
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(v) if isinstance(v, float) else str(v)


FIELDS: dict[str, Field] = {
    f.name: f
    for f in (
        Field("power", _power, {"p": 2, "c": 1.0, "scale": 1.0, "offset": 0.0},
              "scale * (x - c)^p + offset"),
        Field("poly", _poly, {"coeffs": [0.0, 1.0], "c": 0.0}, "sum_k coeffs[k] (x - c)^k"),
        Field("sin", _sin, {"k": 1.0, "phase": 0.0, "scale": 1.0, "offset": 0.0},
              "scale * sin(k x + phase) + offset"),
        Field("exp", _exp, {"k": 1.0, "c": 0.0, "scale": 1.0, "offset": 0.0},
              "scale * exp(k (x - c)) + offset"),
        Field("tanh", _tanh, {"c": 1.0, "width": 0.1, "scale": 1.0, "offset": 0.0},
              "scale * tanh((x - c) / width) + offset"),
    )
}


def make_field(name: str, **params) -> FieldSpec:
    """Validate ``params`` against the registry and return a ``FieldSpec``.

    ValueError messages name the parameter, the value given and what is allowed.
    """
    if name not in FIELDS:
        raise ValueError(f"unknown function {name!r}{did_you_mean(name, FIELDS)}; "
                         f"allowed: {', '.join(FIELDS)}")
    spec = FIELDS[name]
    out = dict(spec.params)
    for key, value in params.items():
        if key not in spec.params:
            raise ValueError(f"unknown parameter {key!r} for function {name!r}"
                             f"{did_you_mean(key, spec.params)}; allowed: {', '.join(spec.params)}")
        default = spec.params[key]
        if isinstance(default, list):
            if not (isinstance(value, (list, tuple)) and value
                    and all(_is_number(v) for v in value)):
                raise ValueError(f"parameter {key!r} of {name!r} must be a non-empty list of "
                                 f"finite numbers; got {value!r}")
            value = [float(v) for v in value]
        elif key == "p":
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"parameter 'p' of 'power' must be a whole number >= 0; got {value!r}")
        else:
            if not _is_number(value):
                raise ValueError(f"parameter {key!r} of {name!r} must be a finite number; got {value!r}")
            value = float(value)
            if key == "width" and not value > 0:
                raise ValueError(f"parameter 'width' of 'tanh' must be positive; got {value!r}")
        out[key] = value
    return FieldSpec(name, out)


def _is_number(v) -> bool:
    return (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v))
