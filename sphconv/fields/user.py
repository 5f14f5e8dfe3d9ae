"""User test functions: a scene's function named ``"package.module:function"``.

Contract
--------
A study file names a user's test function by its spec (``sphconv.plugin.discover``: the module is
imported with the study file's folder on ``sys.path``), in a scene's ``functions``::

    functions = ["myfields:quadratic", { name = "myfields:wave", k = 3.0, label = "wave" }]

The function is called as ``fn(x, **params)`` and returns ``(f, grad)``:

* ``x``: float64, C-contiguous, a fresh copy on every call; shape (N,) in 1D and (N, d)
  in 2D and 3D (axis order x, y, z);
* ``params``: the keys of the function's table other than ``name`` and ``label``, as
  keyword arguments, as TOML gives them (numbers, strings, booleans, lists, tables);
  they name the case (its label and ``function_params``, JSON with sorted keys);
* ``f``: N real numbers, shape (N,); ``grad``: the exact gradient, the shape of ``x``
  ((N,) in 1D); both finite.  Any real dtype is taken and cast to float64; a complex,
  NaN or infinite value, or a wrong shape, is an error naming the function.
* optional attribute ``fn.dims``: the dimensions it accepts (a tuple of 1, 2, 3).  Without
  it every dimension is tried: a scene of dim d runs the function iff it passes the
  check below in d.

The function is checked when the study is loaded (:func:`check_function`): it is called
on :data:`N_CHECK` points of the scene's domain (fixed pseudo-random points of its inner
80% on each axis), its shapes and finiteness checked, and every gradient component
compared with a central finite difference of step ``h_k = STEP * L_k`` (``L_k`` the
domain's length on axis k).  A component is refused when

    |grad_k - (f(x + h_k e_k) - f(x - h_k e_k)) / (2 h_k)|  >  RTOL * scale_k,
    scale_k = max(max |grad_k|, max |difference_k|, COMPONENT_FLOOR * overall),
    overall = max(max |grad|, max |difference|, (max f - min f) / min_k L_k)

plus ``NOISE eps max|f| / h_k`` (the difference's round-off, allowing the function
:data:`NOISE` = 1000 ulps of rounding of its own); the message names the component, the
point, both values and the tolerance.  Why these numbers: the difference's truncation
error ``h_k^2 |f"'| / 6 = 1.7e-11 L_k^2 |f"'|`` is far below ``RTOL = 1e-4`` of the
scale for any function that varies on lengths above about 1/2000 of the domain (for
``sin(k x)`` it reaches 1e-4 of the scale only at ``k L = 2400``), and an exact gradient
passes with round-off to spare, while a wrong derivative (a missing term, a factor, a
sign) is wrong by a sizeable part of the scale.  Each component has its own scale, so a
wrong small component is not hidden by a large other one (``f = 1e5 x + y`` returning
``df/dy = 0`` is refused); ``COMPONENT_FLOOR = 1e-3`` of the whole gradient's scale keeps
a component that is zero everywhere from being judged on round-off alone.  A large offset (``f =
1e8 + x``) makes
the round-off term large and the check correspondingly weak.  A function much rougher than that, or not
differentiable at a check point, fails the check: say so in a smoother test function.

The spec, with its parameters, names the function in tables (``function_name`` holds
the spec, ``function`` the label: the given ``label`` or ``"spec(k=v,...)"``); the
cache key appends :func:`sphconv.plugin.discover.source_fingerprint` of the spec, so editing the
module recomputes its cases.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import json

import numpy as np

from sphconv.plugin.discover import load_object
from sphconv.values import is_whole

__all__ = ["N_CHECK", "STEP", "RTOL", "check_function", "check_params", "declared_dims",
           "evaluate", "label_of", "load"]

#: Points the registration check evaluates the function at.
N_CHECK = 7
#: Finite-difference step, as a fraction of the domain's length on the axis.
STEP = 1e-5
#: Tolerance of the gradient against the central difference, relative to the scale.
RTOL = 1e-4
#: Round-off allowance of the difference, in ulps of max |f| (a function's own rounding).
NOISE = 1000
#: The smallest scale of one component, as a fraction of the whole gradient's.
COMPONENT_FLOOR = 1e-3
_EPS = float(np.finfo(np.float64).eps)
_DIMS = (1, 2, 3)


def load(spec):
    """The callable behind ``spec`` (``sphconv.plugin.discover.load_object``; a callable is
    returned as it is); ValueError naming the spec when it does not load or is not
    callable."""
    if callable(spec):
        return spec
    fn = load_object(spec, "test function")
    if not callable(fn):
        raise ValueError(f"test function {spec!r} is not callable (got a "
                         f"{type(fn).__name__})")
    return fn


def check_params(spec: str, params: dict) -> dict:
    """``params`` if they can name a case: string keys, each a Python identifier other
    than ``name`` and ``label``, values JSON-serialisable without NaN or infinity (what a
    TOML table gives); ValueError naming the parameter otherwise."""
    for key, value in params.items():
        if not isinstance(key, str) or not key.isidentifier() or key in ("name", "label"):
            raise ValueError(f"parameter {key!r} of test function {spec!r} must be a Python "
                             "identifier (it is passed as a keyword argument)")
        try:
            json.dumps(value, allow_nan=False)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {key!r} of test function {spec!r} must be a number, "
                             f"string, boolean, list or table of them, finite; got "
                             f"{value!r:.80}") from None
    return dict(params)


def declared_dims(spec: str) -> tuple:
    """The dimensions the function declares (its ``dims`` attribute), or (1, 2, 3) when it
    declares none; ValueError for a ``dims`` that is not a tuple of 1, 2, 3."""
    dims = getattr(load(spec), "dims", None)
    spec = _name(spec)
    if dims is None:
        return _DIMS
    try:
        given = tuple(dims)
    except TypeError:
        given = ()
    # whole numbers only (sphconv.values): 1.5 is not truncated to 1, True is not 1
    out = tuple(int(d) for d in given if is_whole(d))
    if not out or len(out) != len(given) or any(d not in _DIMS for d in out):
        raise ValueError(f"test function {spec!r} declares dims = {dims!r:.80}; give a tuple "
                         "of dimensions from 1, 2, 3")
    return out


def label_of(spec: str, params: dict, fmt) -> str:
    """``spec`` or ``spec(k=v,...)`` with the parameters sorted (``fmt`` formats a value)."""
    if not params:
        return spec
    return f"{spec}(" + ",".join(f"{k}={fmt(v)}" for k, v in sorted(params.items())) + ")"


def evaluate(spec, params: dict, x: np.ndarray, name: str | None = None):
    """``(f, grad)`` of the function at ``x`` (float64, (N,) or (N, d), checked by the
    caller), each checked: float64, shapes (N,) and ``x.shape``, finite.  ValueError
    naming the function (``name``, default the spec) and what is wrong."""
    fn, spec = load(spec), name or _name(spec)
    arg = np.array(x, dtype=np.float64, order="C", copy=True)
    try:
        out = fn(arg, **params)
    except Exception as e:
        raise ValueError(f"test function {spec!r} raised {type(e).__name__}: {e}") from None
    return _checked_output(spec, out, x.shape)


def _checked_output(spec, out, shape):
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise ValueError(f"test function {spec!r} must return (f, grad); got "
                         f"{type(out).__name__}")
    arrays = []
    for what, v, want in (("f", out[0], shape[:1]), ("grad", out[1], shape)):
        arr = np.asarray(v)
        if arr.dtype.kind not in "iuf":
            raise ValueError(f"test function {spec!r} returned {what} of dtype {arr.dtype}; "
                             "it must hold real numbers")
        if arr.shape != want:
            raise ValueError(f"test function {spec!r} returned {what} of shape {arr.shape} "
                             f"for x of shape {shape}; it must have shape {want}")
        arr = np.ascontiguousarray(arr, dtype=np.float64)
        bad = np.flatnonzero(~np.isfinite(arr.reshape(shape[0], -1)).all(axis=1))
        if bad.size:
            raise ValueError(f"test function {spec!r} returned a non-finite {what} at "
                             f"{bad.size} of {shape[0]} points (the first: point {bad[0]})")
        arrays.append(arr)
    return arrays[0], arrays[1]


def _points(lo, hi, d: int) -> np.ndarray:
    """:data:`N_CHECK` fixed points in the inner 80% of the box, (N_CHECK, d)."""
    u = np.random.default_rng(20261215).uniform(0.1, 0.9, size=(N_CHECK, d))
    return np.asarray(lo) + u * (np.asarray(hi) - np.asarray(lo))


def _name(spec) -> str:
    return spec if isinstance(spec, str) else getattr(spec, "__qualname__", repr(spec))


def check_function(spec: str | Callable, dim: int, lo: float | Sequence[float],
                   hi: float | Sequence[float], params: dict | None = None) -> None:
    """Check the function ``spec`` (a ``"module:function"`` or the callable itself) with
    ``params`` in dimension ``dim`` on the box ``lo``,
    ``hi`` (numbers in 1D, sequences of ``dim`` numbers otherwise): it loads, accepts
    ``dim`` (its ``dims``), returns finite (f, grad) of the right shapes, and every
    gradient component agrees with a central difference (the module docstring gives the
    step, the tolerance and why).  ValueError naming what failed and where."""
    fn, spec = load(spec), _name(spec)
    params = check_params(spec, params or {})
    if dim not in declared_dims(fn):
        raise ValueError(f"test function {spec!r} declares dims = {declared_dims(fn)}, "
                         f"not dim {dim}")
    lo = np.atleast_1d(np.asarray(lo, dtype=np.float64))
    hi = np.atleast_1d(np.asarray(hi, dtype=np.float64))
    pts = _points(lo, hi, dim)
    steps = STEP * (hi - lo)
    shifted = [pts + s * np.where(np.arange(dim) == k, steps[k], 0.0)
               for k in range(dim) for s in (1.0, -1.0)]
    allx = np.concatenate([pts, *shifted])
    f, g = evaluate(fn, params, allx[:, 0] if dim == 1 else allx, spec)
    g = g.reshape(allx.shape[0], dim)
    g0 = g[:N_CHECK]
    fd = np.stack([(f[N_CHECK * (1 + 2 * k): N_CHECK * (2 + 2 * k)]
                    - f[N_CHECK * (2 + 2 * k): N_CHECK * (3 + 2 * k)]) / (2.0 * steps[k])
                   for k in range(dim)], axis=1)
    overall = max(float(np.max(np.abs(g0))), float(np.max(np.abs(fd))),
                  float(np.ptp(f)) / float(np.min(hi - lo)), np.finfo(float).tiny)
    for k in range(dim):
        # each component on its own scale (a small one is not hidden by a large other),
        # never below COMPONENT_FLOOR of the whole gradient's
        scale = max(float(np.max(np.abs(g0[:, k]))), float(np.max(np.abs(fd[:, k]))),
                    COMPONENT_FLOOR * overall)
        tol = RTOL * scale + NOISE * _EPS * float(np.max(np.abs(f))) / steps[k]
        err = np.abs(g0[:, k] - fd[:, k])
        i = int(np.argmax(err))
        if not err[i] <= tol:
            at = ", ".join(f"{v:.6g}" for v in pts[i])
            comp = f"component {k} (d f / d {'xyz'[k]})"
            raise ValueError(
                f"test function {spec!r}: gradient {comp} at x = ({at}) is {g0[i, k]:.10g} "
                f"but a central difference gives {fd[i, k]:.10g} (step {steps[k]:.3g}); the "
                f"difference {err[i]:.3g} exceeds the tolerance {tol:.3g} ({RTOL:g} of the "
                f"gradient's scale {scale:.3g}, plus the difference's round-off): return the "
                "exact gradient of f")
