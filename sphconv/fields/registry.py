"""Analytic test functions with exact derivatives, and their registry.

Contract
--------
``FIELDS[name]`` is a ``Field`` with ``params`` (the allowed parameters and their
defaults), ``dims`` (the dimensions it accepts) and ``evaluate(x, **params)``.  The
functions below have ``dims = (1,)``: ``evaluate`` returns ``(f, dfdx)``, two float64
arrays of the shape of ``x`` (any shape, element by element).  The functions of x in
d = 1, 2, 3 (``mono``, ``waves``, ``sinexp``, ``front``, ``bump``) have
``dims = (1, 2, 3)`` and live in :mod:`sphconv.fields.functions` (their formulas, parameters
and order of operations are in its docstring): ``evaluate`` takes x of shape (N, d)
and returns f (N,) and the gradient (N, d).  ``make_field(name, label=None, **params)``
validates the parameters and returns a ``FieldSpec`` whose ``label`` is stable (it
names the case in tables and figures; a ``label`` given replaces the generated one),
whose ``dims`` are the dimensions it accepts with these parameters and whose call
checks the shape of x.  A ``name`` of the form ``"package.module:function"`` is a
user's function instead (contract, check and label: :mod:`sphconv.fields.user`).

* ``power``  scale * (x - c)^p + offset        p a whole number >= 0
* ``poly``   sum_k coeffs[k] (x - c)^k
* ``sin``    scale * sin(k x + phase) + offset
* ``exp``    scale * exp(k (x - c)) + offset
* ``tanh``   scale * tanh((x - c) / width) + offset, a front of the given width

To add a function, write its evaluator and add one ``Field`` line to ``FIELDS``.  Use
only the operations listed below, so that its values stay the same on every machine.

The same values on every machine
--------------------------------
NumPy picks SIMD code for many float64 ufuncs at run time from the CPU's instruction
sets (``np.power``, ``np.sin``, ``np.cos``, ``np.exp``, ``np.tanh`` among them; AVX-512
CPUs get their own versions), and those are not the C library's functions: on an
AVX-512 CPU ``np.power(x - 1, 3)`` differed from ``pow`` in 488 of the 20481 values of
the paper's finest level, and ``np.exp`` / ``np.tanh`` from ``exp`` / ``tanh`` in 5% /
27% of random arguments in [-5, 5].  The evaluators here therefore use only:

* IEEE-754 float64 ``+ - * /``, one NumPy ufunc each (never fused into an FMA).  Each
  is correctly rounded, so its result does not depend on the CPU, the SIMD width, the
  compiler or the library: **machine-independent**.
* Whole-number powers by repeated multiplication from the left (``_ipow``):
  ``r^0 = 1``, ``r^1 = r``, ``r^p = (((r * r) * r) ...) * r`` with p - 1 products.
  ``power`` evaluates ``r = x - c``, f as ``scale * r^p + offset`` and f' as
  ``(scale * p) * r^(p-1)``, in that order; ``poly`` evaluates f and f' together by
  Horner's scheme (``d = d * r + f; f = f * r + coeffs[k]`` from the top coefficient).
  Multiplication and addition only: **machine-independent**.
* ``sin``, ``cos``, ``exp``, ``tanh`` through the C library's scalar functions, one call
  per element (``_libm``: a jitted loop over ``math.sin`` etc., which Numba compiles to
  calls of libm with fastmath off; the same loop run by the interpreter if Numba uses
  Intel SVML, which would vectorise it into SVML's own functions, see ``_SVML``).  The
  arguments (``k x + phase``, ``k (x - c)``, ``(x - c) / width``) and everything after
  the call are IEEE arithmetic as above.  These values are **the same for the same C
  library on CPUs with the same FMA support**, not beyond: libm's functions are not
  correctly rounded everywhere (glibc 2.36's tanh is not in 5% of arguments in
  [-10, 10]), another libm or version may round differently, and glibc chooses at load time
  between builds of sin, cos, exp and expm1 (behind tanh) for CPUs with and without
  FMA + AVX2 -- with that choice forced to the non-FMA build, glibc 2.36 gave different
  sin, cos, exp and tanh in 170 to 296 of 400000 arguments.  The manifest records the
  C library (``libc``), the CPU's flags (``cpu_flags``, ``fma`` and ``avx2`` among them)
  and ``numba_svml``, see ``sphconv.results.machine``.

So ``power`` and ``poly`` -- every function of the paper study -- give the same bits on
every IEEE-754 machine; ``sin``, ``exp`` and ``tanh`` give the same bits for a given C
library on x86-64 CPUs with FMA and AVX2 (most made since 2015, every AVX-512 CPU).  tests/test_fields.py pins values of each.
"""
from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field

import numpy as np

from sphconv._jit import jit
from sphconv.limits import MAX_DEGREE
from sphconv.results.machine import numba_svml
from sphconv.util import did_you_mean, lookup
from sphconv.values import is_finite_real, is_whole

__all__ = ["Field", "FieldSpec", "FIELDS", "make_field", "check_field_param", "check_label",
           "MAX_LABEL"]

#: Longest ``label`` a function table may give (it names the case in legends).
MAX_LABEL = 40

#: True when Numba vectorises loops of math functions with Intel SVML (its ``_ha``
#: variants with fastmath off), which are not libm; ``_libm`` then runs its loop in
#: the interpreter, which calls libm once per element.
_SVML = numba_svml()

_SIN, _COS, _EXP, _TANH = 0, 1, 2, 3


def _ipow(r, p: int):
    """``r**p`` for a whole number ``p >= 0``: ``1``, ``r``, or ``(((r * r) * r) ...) * r``
    (p - 1 products from the left, each correctly rounded), never ``np.power``."""
    if p == 0:
        return np.ones_like(r)
    out = r
    for _ in range(p - 1):
        out = out * r
    return out


@jit
def _libm_one(kind, v):
    """sin, cos, exp or tanh (``kind`` 0, 1, 2, 3) of one float64: one C-library call."""
    if kind == 0:
        return math.sin(v)
    if kind == 1:
        return math.cos(v)
    if kind == 2:
        return math.exp(v)
    if kind == 3:
        return math.tanh(v)
    raise ValueError("unknown function index (0 sin, 1 cos, 2 exp, 3 tanh)")


@jit
def _libm_loop(kind, a, out):
    """``out[i] = g(a[i])`` for the function ``kind`` of ``_libm_one``, element by element."""
    for i in range(a.size):
        out[i] = _libm_one(kind, a[i])


def _libm(kind: int, a):
    """Apply sin, cos, exp or tanh (``_SIN`` ... ``_TANH``) element by element through
    the C library; returns a new float64 array of the shape of ``a``."""
    a = np.asarray(a, dtype=np.float64)
    flat = np.ascontiguousarray(a).reshape(-1)
    out = np.empty_like(flat)
    loop = getattr(_libm_loop, "py_func", _libm_loop) if _SVML else _libm_loop
    loop(kind, flat, out)
    return out.reshape(a.shape)


def _power(x, p, c, scale, offset):
    r = x - c
    f = scale * _ipow(r, p) + offset
    d = (scale * p) * _ipow(r, p - 1) if p > 0 else np.zeros_like(r)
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
    return scale * _libm(_SIN, a) + offset, (scale * k) * _libm(_COS, a)


def _exp(x, k, c, scale, offset):
    e = _libm(_EXP, k * (x - c))
    return scale * e + offset, (scale * k) * e


def _tanh(x, c, width, scale, offset):
    u = (x - c) / width
    t = _libm(_TANH, u)
    # d tanh/du = sech^2 u = 4 e / (1 + e)^2 with e = exp(-2 |u|): no overflow, and
    # accurate to a few ulp in the tails, where 1 - t^2 loses every digit as t -> +-1.
    e = _libm(_EXP, -2.0 * np.abs(u))
    return scale * t + offset, scale * (4.0 * e / ((1.0 + e) * (1.0 + e))) / width


@dataclass(frozen=True)
class Field:
    """A registry entry: ``evaluate(x, **params) -> (f, dfdx)``, the parameters it
    takes with their defaults, and ``dims``: (1,) for a function of one variable
    (``x`` any shape, element by element), (1, 2, 3) for one of sphconv.fields.functions
    (``x`` of shape (N, d), gradient (N, d)).

    ``evaluate`` is the function given, wrapped so that its parameters are checked as
    :func:`make_field` checks them (a missing one takes its default; an unknown or bad
    one is a ValueError naming it and the function).  ``x`` is passed on unchecked (the
    products of ``power`` and ``poly`` take complex ``x``, for the complex-step test);
    ``FieldSpec.__call__`` is the checked way to evaluate a field.
    """

    name: str
    evaluate: object
    params: dict
    formula: str
    dims: tuple = (1,)

    def __post_init__(self):
        raw = self.evaluate

        @functools.wraps(raw)
        def evaluate(x, **params):
            return raw(x, **_checked_params(self.name, params))

        object.__setattr__(self, "evaluate", evaluate)


@dataclass(frozen=True)
class FieldSpec:
    """A field with its parameters fixed; ``label`` names it in tables.

    Made by :func:`make_field`; made directly, ``name`` must be a registered function,
    ``params`` may hold only its parameters and ``given_label`` is None or passes
    :func:`check_label` (ValueError otherwise).  Calling it evaluates the field at
    ``x``: an array of real numbers, finite (ValueError naming ``x`` otherwise: a complex
    ``x`` is refused, not cast), of any shape for a function of ``dims`` (1,), of shape
    (N, d) with d in ``dims`` -- or (N,) when 1 is in ``dims``, the gradient then of
    shape (N,) -- for a function of sphconv.fields.functions (ValueError naming the shapes
    allowed otherwise).
    """

    name: str
    params: dict = field(default_factory=dict)
    given_label: str | None = None

    def __post_init__(self):
        if _is_spec(self.name):  # a user's "module:function" (sphconv.fields.user)
            user_fields.check_params(self.name, self.params)
            if self.given_label is not None:
                check_label(self.given_label)
            return
        spec = lookup(FIELDS, self.name, "function")
        for key in self.params:
            if key not in spec.params:
                raise ValueError(_unknown_param(self.name, key))
        if self.given_label is not None:
            check_label(self.given_label)

    @property
    def dims(self) -> tuple:
        """The dimensions this function accepts with these parameters."""
        return self._dims()[0]

    def _dims(self) -> tuple[tuple, str]:
        if _is_spec(self.name):
            return user_fields.declared_dims(self.name), ""
        spec = FIELDS[self.name]
        if spec.dims == (1,):
            return (1,), ""
        return fields_nd.dims_of(self.name, {**spec.params, **self.params})

    def dims_text(self) -> str:
        """The dimensions accepted and why, e.g. "2 (its terms have 2 exponents per term)"."""
        dims, why = self._dims()
        return ", ".join(map(str, dims)) + (f" ({why})" if why else "")

    @property
    def label(self) -> str:
        if self.given_label is not None:
            return self.given_label
        if _is_spec(self.name):
            return user_fields.label_of(self.name, self.params, _fmt)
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

    def __call__(self, x):
        if _is_spec(self.name):
            return self._call_user(_real_array(x))
        spec = FIELDS[self.name]
        if spec.dims == (1,):
            return spec.evaluate(_real_array(x), **self.params)
        arr = _real_array(x)
        dims = self.dims
        if arr.ndim == 1 and 1 in dims:
            f, g = spec.evaluate(arr.reshape(-1, 1), **self.params)
            return f, g.reshape(-1)
        if arr.ndim != 2 or arr.shape[1] not in dims:
            shapes = " or ".join(["(N,)"] * (1 in dims) + [f"(N, {d})" for d in dims])
            raise ValueError(f"function {self.name!r} takes x of shape {shapes}: it accepts "
                             f"dim {self.dims_text()}; got x of shape {arr.shape}")
        return spec.evaluate(arr, **self.params)

    def _call_user(self, arr):
        """A user's function (sphconv.fields.user): x (N,) in 1D or (N, d) with d in its
        dims; its output checked there."""
        dims = self.dims
        if not (arr.ndim == 1 and 1 in dims or arr.ndim == 2 and arr.shape[1] in dims
                and arr.shape[1] > 1):
            shapes = " or ".join(["(N,)"] * (1 in dims) + [f"(N, {d})" for d in dims if d > 1])
            raise ValueError(f"test function {self.name!r} takes x of shape {shapes}; got x "
                             f"of shape {arr.shape}")
        return user_fields.evaluate(self.name, self.params, arr)


def _is_spec(name) -> bool:
    """Whether ``name`` is a user's ``"module:function"`` rather than a registry name."""
    return isinstance(name, str) and ":" in name and plugins.is_spec(name)


def check_label(label) -> str:
    """A label given for a function: a non-empty string of at most :data:`MAX_LABEL`
    characters, not only spaces, without a newline or other control character;
    ValueError saying which rule it breaks."""
    if not isinstance(label, str) or not label.strip():
        raise ValueError(f"a label must be a non-empty string; got {label!r:.80}")
    if len(label) > MAX_LABEL:
        raise ValueError(f"a label may have at most {MAX_LABEL} characters (it names the "
                         f"case in legends); got {len(label)}: {label!r:.80}")
    if any(ch.isspace() and ch != " " or not ch.isprintable() for ch in label):
        raise ValueError(f"a label may not hold a newline, tab or other control character; "
                         f"got {label!r:.80}")
    return label


def _real_array(x) -> np.ndarray:
    """``x`` as float64 if it holds finite real numbers; ValueError naming ``x`` otherwise."""
    arr = np.asarray(x)
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"x must be an array of real numbers; got {x!r:.80} (dtype "
                         f"{arr.dtype})")
    arr = np.asarray(arr, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError("x must be finite; it holds NaN or inf")
    return arr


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
# The functions of x in d = 1, 2, 3 (sphconv.fields.functions uses _ipow and _libm above).
from sphconv.fields import functions as fields_nd  # noqa: E402
from sphconv.plugin import discover as plugins  # noqa: E402
from sphconv.fields import user as user_fields

FIELDS.update((e[0], Field(*e, dims=(1, 2, 3))) for e in fields_nd.ENTRIES)


def make_field(name: str, *, label: str | None = None, **params) -> FieldSpec:
    """Validate ``params`` against the registry and return a ``FieldSpec``.

    Parameters
    ----------
    name : str
        A name of :data:`FIELDS` (``sphconv list`` prints them with their parameters),
        or a user's ``"package.module:function"`` (:mod:`sphconv.fields.user`), whose
        parameters are passed on as given (JSON values) and not checked against the
        function (the study loader checks it: ``user_fields.check_function``).
    label : str, optional
        Replaces the generated label (checked by :func:`check_label`); no function has a
        parameter of that name.
    **params
        The function's parameters; a missing one takes its default.

    Returns
    -------
    FieldSpec
        With every parameter: numbers as float, ``p`` as int, ``coeffs`` as a list of
        floats (the nD functions: see :func:`check_field_param`).

    Raises
    ------
    ValueError
        Naming the parameter, the value given and what is allowed (see
        :func:`check_field_param`), or the parameters of an nD function whose lengths
        disagree on the dimension; or the label breaks :func:`check_label`.
    """
    if _is_spec(name):  # a user's function: its parameters are passed on as given
        return FieldSpec(name, user_fields.check_params(name, params), label)
    lookup(FIELDS, name, "function")
    return FieldSpec(name, _checked_params(name, params), label)


def _checked_params(name: str, params: dict) -> dict:
    """Every parameter of the function ``name``, checked, a missing one its default."""
    out = dict(FIELDS[name].params)
    for key, value in params.items():
        out[key] = check_field_param(name, key, value)
    if FIELDS[name].dims != (1,):
        fields_nd.dims_of(name, out)
    return out


def _unknown_param(name, key) -> str:
    allowed = FIELDS[name].params
    return (f"unknown parameter {key!r} for function {name!r}{did_you_mean(key, allowed)}; "
            f"allowed: {', '.join(allowed)}")


def check_field_param(name: str, key: str, value):
    """One parameter of the function ``name``, checked and normalised.

    Parameters
    ----------
    name : str
        A registered function.
    key : str
        The parameter.
    value
        What was given: a real number (not a bool, not complex), finite; ``p`` of
        ``power`` a whole number in [0, :data:`sphconv.limits.MAX_DEGREE`]; ``width``
        of ``tanh`` positive; ``coeffs`` of ``poly`` a non-empty list (or tuple or 1D
        array) of at most ``MAX_DEGREE + 1`` finite real numbers.  The parameters of the
        nD functions as the docstring of sphconv.fields.functions says (``terms``, vectors:
        one number or a list of 1 to 3, ``n`` not all zero, ``width`` positive).

    Returns
    -------
    float, int or list of float

    Raises
    ------
    ValueError
        ``"parameter 'key' of 'name' must be ...; got ..."``, or "unknown parameter".
    """
    spec = lookup(FIELDS, name, "function")
    if key not in spec.params:
        raise ValueError(_unknown_param(name, key))
    where = f"parameter {key!r} of {name!r}"
    if spec.dims != (1,):
        return fields_nd.check_param(name, key, value, where)
    if isinstance(spec.params[key], list):
        items = list(value) if isinstance(value, (list, tuple, np.ndarray)) else None
        if (not items or np.ndim(value) != 1 or len(items) > MAX_DEGREE + 1
                or not all(_is_number(v) for v in items)):
            raise ValueError(f"{where} must be a non-empty list of at most {MAX_DEGREE + 1} "
                             f"finite real numbers; got {value!r:.80}")
        return [float(v) for v in items]
    if key == "p":
        if not is_whole(value) or not 0 <= value <= MAX_DEGREE:
            raise ValueError(f"{where} must be a whole number in [0, {MAX_DEGREE}]; "
                             f"got {value!r:.80}")
        return int(value)
    if not _is_number(value):
        raise ValueError(f"{where} must be a finite real number; got {value!r:.80}")
    value = float(value)
    if key == "width" and not value > 0:
        raise ValueError(f"{where} must be positive; got {value!r}")
    return value


def _is_number(v) -> bool:
    return is_finite_real(v)  # the one rule of sphconv.values
