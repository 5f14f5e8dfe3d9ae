"""The one registry of analytic test functions, in every dimension, and its lookups.

Contract
--------
``FIELDS[name]`` is a :class:`Field` with ``params`` (the allowed parameters and their
defaults), ``dims`` (the dimensions it accepts), ``formula`` and ``evaluate(x,
**params) -> (f, gradient)``.  The package fills it (``sphconv/fields/__init__.py``),
in this order, with the functions of one variable (:mod:`sphconv.fields.interval`:
``power``, ``poly``, ``sin``, ``exp``, ``tanh``; ``dims = (1,)``, ``x`` of any shape,
element by element) and those of x in d = 1, 2, 3 (:mod:`sphconv.fields.anydim`:
``mono``, ``waves``, ``sinexp``, ``front``, ``bump``; ``x`` of shape (N, d), f (N,) and
the gradient (N, d)).  Each entry brings its own parameter check (``Field.check``) and,
when the lengths of its parameters fix the dimension, ``Field.dims_of``.

``make_field(name, label=None, **params)`` validates the parameters and returns a
:class:`FieldSpec` whose ``label`` is stable (it names the case in tables and figures; a
``label`` given replaces the generated one), whose ``dims`` are the dimensions it
accepts with these parameters and whose call checks x.  A ``name`` of the form
``"package.module:function"`` is a user's function instead (contract, check and label:
:mod:`sphconv.fields.user`; told apart by ``sphconv.plugin.discover.is_spec``).

Every function keeps to the operations of :mod:`sphconv.fields.ops`, so that its values
are the same on every machine (that module's docstring says how far).

Imports run one way: this module imports :mod:`sphconv.fields.user` and
:mod:`sphconv.plugin.discover` (neither imports sphconv.fields); the modules of the
functions import this one.
"""
from __future__ import annotations

import functools
import json
from dataclasses import dataclass, field
from collections.abc import Callable

import numpy as np

from sphconv.fields import user as user_fields
from sphconv.plugin import discover as plugins
from sphconv.util import did_you_mean, lookup

__all__ = ["Field", "FieldSpec", "FIELDS", "register", "make_field", "check_field_param",
           "check_label", "MAX_LABEL"]

#: Longest ``label`` a function table may give (it names the case in legends).
MAX_LABEL = 40


@dataclass(frozen=True)
class Field:
    """A registry entry: ``evaluate(x, **params) -> (f, dfdx)``, the parameters it
    takes with their defaults, and ``dims``: (1,) for a function of one variable
    (``x`` any shape, element by element), (1, 2, 3) for one of sphconv.fields.anydim
    (``x`` of shape (N, d), gradient (N, d)).

    ``check(name, key, value, where)`` returns one parameter normalised, or raises
    ValueError starting with ``where``; ``dims_of(name, params)`` (None: always
    ``dims``) returns ``(dims, why)``, the dimensions accepted with these checked
    parameters and why (e.g. "its terms have 2 exponents"), or raises ValueError when
    their lengths disagree.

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
    check: Callable[[str, str, object, str], object] | None = None
    dims_of: Callable[[str, dict], tuple[tuple, str]] | None = None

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
    shape (N,) -- for a function of sphconv.fields.anydim (ValueError naming the shapes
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
        if spec.dims_of is None:
            return spec.dims, ""
        return spec.dims_of(self.name, {**spec.params, **self.params})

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


#: name -> Field, every test function (filled by sphconv.fields, see the module docstring).
FIELDS: dict[str, Field] = {}


def register(entry: Field) -> None:
    """Add ``entry`` to :data:`FIELDS`; ValueError if its name is taken or it has no
    parameter check."""
    if entry.name in FIELDS:
        raise ValueError(f"a test function named {entry.name!r} is already registered")
    if entry.check is None:
        raise ValueError(f"test function {entry.name!r} needs a parameter check")
    FIELDS[entry.name] = entry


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
    if FIELDS[name].dims_of is not None:
        FIELDS[name].dims_of(name, out)
    return out


def _unknown_param(name, key) -> str:
    allowed = FIELDS[name].params
    return (f"unknown parameter {key!r} for function {name!r}{did_you_mean(key, allowed)}; "
            f"allowed: {', '.join(allowed)}")


def check_field_param(name: str, key: str, value):
    """One parameter of the function ``name``, checked and normalised by its entry's
    ``check``.

    Parameters
    ----------
    name : str
        A registered function.
    key : str
        The parameter.
    value
        What was given: for the functions of one variable see
        :func:`sphconv.fields.interval.check_param` (finite real numbers, ``p`` a whole
        number in [0, MAX_DEGREE], ``coeffs`` a list, ``width`` positive); for the
        functions of x in d dimensions :func:`sphconv.fields.anydim.check_param`
        (``terms``, vectors: one number or a list of 1 to 3, ``n`` not all zero,
        ``width`` positive).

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
    return spec.check(name, key, value, f"parameter {key!r} of {name!r}")
