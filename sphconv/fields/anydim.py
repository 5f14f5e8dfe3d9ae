"""Test functions of x in d = 1, 2 or 3 dimensions with exact gradients.

Contract
--------
Each function here is registered in :data:`sphconv.fields.registry.FIELDS` (the one registry:
config validation, ``sphconv list`` and the tests read it) with ``dims = (1, 2, 3)``,
from :data:`FIELDS`.
Its ``evaluate(x, **params)`` takes ``x`` of shape (N, d), float64, and returns
``(f, grad)`` of shapes (N,) and (N, d).  Which d a function accepts with given
parameters is fixed by their lengths (``FieldSpec.dims``): ``terms`` of ``mono`` with
two exponents accept only d = 2, a ``c`` of three numbers only d = 3; a function
whose parameters are all scalars (the default ``bump``) accepts every d.
``FieldSpec.__call__`` checks the shape of ``x`` against that and also takes d = 1 as
``x`` of shape (N,), returning ``grad`` of shape (N,) (the same values as (N, 1)).

A "vector" parameter is one number (the same on every axis) or a list of d numbers
(one per axis, axis order x, y, z); r_k = x_k - c_k below.

* ``mono``    sum_j coef_j prod_k (x_k - center_k)^p_jk: a polynomial given by its
  monomials, ``terms = [[coef, p_1, ..., p_d], ...]`` (at least one term; exponents
  whole numbers >= 0, total degree of a term <= ``sphconv.limits.MAX_DEGREE``; every
  term the same length, which fixes d), ``center`` a vector (default 1.0).  The
  default terms are the paper's 2D test 1, (x-1)^2 + (y-1)^2 + (x-1)(y-1).
* ``waves``   offset + sum_j scale_j sin(k_j . x + phase_j): plane waves, ``k`` a list
  of wave vectors (each d numbers: it fixes d), ``scale`` and ``phase`` one number for
  every wave or one per wave.
* ``sinexp``  scale * prod_k sin(k_k x_k + phase_k) * exp(sum_k rate_k (x_k - c_k))
  + offset: a product of per-axis sines with an exponential; ``k``, ``phase``,
  ``rate``, ``c`` vectors.
* ``front``   scale * tanh((nhat . (x - c)) / width) + offset: a tanh front through
  ``c`` (a vector) of the given ``width`` (> 0) across the unit normal nhat = n / |n|;
  ``n`` a list of d numbers, not all zero (it fixes d), normalised here.
* ``bump``    scale * exp(-|x - c|^2 / width^2) + offset: a radial Gaussian bump,
  ``c`` a vector, ``width`` > 0.

The same values on every machine
--------------------------------
As in :mod:`sphconv.fields.ops` (read its docstring): IEEE ``+ - * /`` one NumPy ufunc at a
time, whole powers by repeated multiplication (``ipow``), and sin, cos, exp, tanh only
through the C library (``libm``).  Sums over axes and terms run from the first to the
last, starting from the first summand; products likewise.  In detail:

* ``mono``: for each term in order, t = coef * r_1^p_1 * ... (factors with p = 0 left
  out), f = f + t from f = 0; d f/d x_a adds (coef * p_a) * r_a^(p_a - 1) * (the other
  factors in axis order).  Multiplication and addition only: **machine-independent**
  (and it takes complex x, for the complex-step test).
* ``waves``: a_j = k_j1 x_1 + ... + k_jd x_d + phase_j; f adds scale_j sin a_j, grad_k
  adds (scale_j k_jk) cos a_j; offset last.
* ``sinexp``: s_k = sin(k_k x_k + phase_k), P = s_1 s_2 ... ; u = sum_k rate_k r_k,
  E = exp u; f = (scale P) E + offset; grad_a = (scale (Q_a + rate_a P)) E with
  Q_a = (k_a cos(...)) times the other s_k.
* ``front``: |n| = m sqrt(sum (n_k / m)^2) with m = max |n_k| (no overflow; Python's
  sqrt is IEEE, correctly rounded), nhat_k = n_k / |n|; u = (sum nhat_k r_k) / width;
  f = scale tanh u + offset; grad_k = (scale (4 e / ((1 + e)(1 + e))) / width) nhat_k
  with e = exp(-2 |u|), as ``tanh`` of sphconv.fields.interval.
* ``bump``: q = sum r_k r_k, E = exp(-(q / (width width))); f = scale E + offset;
  grad_k = ((-2 scale) / (width width) r_k) E.

So ``mono`` gives the same bits on every IEEE-754 machine (the paper's 2D and 3D tests
use it); the others as ``sin``, ``exp`` and ``tanh`` of sphconv.fields.interval: the same C
library on CPUs with the same FMA support.  tests/test_fields_nd.py pins values.
"""
from __future__ import annotations

import math

import numpy as np

from sphconv.fields.ops import COS, EXP, SIN, TANH, ipow, libm
from sphconv.fields.registry import Field
from sphconv.limits import MAX_DEGREE
from sphconv.values import is_finite_real, is_whole

__all__ = ["FIELDS", "MAX_TERMS", "MAX_DIM", "check_param", "dims_of", "unit_normal"]

#: Largest dimension of a function here.
MAX_DIM = 3
#: Most terms of ``mono`` and waves of ``waves``: far beyond any test function, and
#: small enough that a mistyped table cannot make an evaluation run for hours.
MAX_TERMS = 1000

_PAPER_2D_TEST1 = [[1.0, 2, 0], [1.0, 0, 2], [1.0, 1, 1]]


# ------------------------------------------------------------------ helpers


def _axis(v, d: int) -> list:
    """A vector parameter as d floats (a scalar is the same on every axis)."""
    return list(v) if isinstance(v, list) else [v] * d


def _one(v, j: int):
    """The j-th of a per-wave parameter (a scalar is the same for every wave)."""
    return v[j] if isinstance(v, list) else v


def _zeros(x):
    return np.zeros(x.shape[0], dtype=x.dtype), np.zeros(x.shape, dtype=x.dtype)


def _prod(factors, first):
    """first * factors[0] * factors[1] ... from the left (IEEE products)."""
    out = first
    for fac in factors:
        out = out * fac
    return out


# ------------------------------------------------------------------ evaluators


def _mono(x, terms, center):
    d = x.shape[1]
    c = _axis(center, d)
    r = [x[:, a] - c[a] for a in range(d)]
    f, g = _zeros(x)
    for term in terms:
        coef, exps = term[0], term[1:]
        pw = [ipow(r[a], p) if p > 0 else None for a, p in enumerate(exps)]
        f = f + _prod([w for w in pw if w is not None], coef)
        for a, p in enumerate(exps):
            if p == 0:
                continue
            own = ipow(r[a], p - 1) if p > 1 else None
            facs = [own if b == a else pw[b] for b in range(d)]
            g[:, a] = g[:, a] + _prod([w for w in facs if w is not None], coef * p)
    return f, g


def _waves(x, k, scale, phase, offset):
    f, g = _zeros(x)
    for j, kv in enumerate(k):
        a = kv[0] * x[:, 0]
        for b in range(1, len(kv)):
            a = a + kv[b] * x[:, b]
        a = a + _one(phase, j)
        s_j = _one(scale, j)
        f = f + s_j * libm(SIN, a)
        co = libm(COS, a)
        for b in range(len(kv)):
            g[:, b] = g[:, b] + (s_j * kv[b]) * co
    return f + offset, g


def _sinexp(x, k, phase, rate, c, scale, offset):
    d = x.shape[1]
    k, phase, rate, c = (_axis(v, d) for v in (k, phase, rate, c))
    args = [k[a] * x[:, a] + phase[a] for a in range(d)]
    s = [libm(SIN, v) for v in args]
    u = rate[0] * (x[:, 0] - c[0])
    for a in range(1, d):
        u = u + rate[a] * (x[:, a] - c[a])
    e = libm(EXP, u)
    p = _prod(s[1:], s[0])
    f = (scale * p) * e + offset
    g = np.empty(x.shape)
    for a in range(d):
        q = _prod([s[b] for b in range(d) if b != a], k[a] * libm(COS, args[a]))
        g[:, a] = (scale * (q + rate[a] * p)) * e
    return f, g


def unit_normal(n) -> list:
    """n / |n| as floats, |n| = m sqrt(sum (n_k / m)^2) with m = max |n_k| (so that no
    square overflows or underflows); ValueError for a zero normal."""
    m = max(abs(float(v)) for v in n)
    if not m > 0:
        raise ValueError(f"the normal n = {list(n)!r} is zero; give a direction")
    norm = m * math.sqrt(sum((float(v) / m) * (float(v) / m) for v in n))
    return [float(v) / norm for v in n]


def _front(x, n, c, width, scale, offset):
    d = x.shape[1]
    nh, c = unit_normal(n), _axis(c, d)
    u = nh[0] * (x[:, 0] - c[0])
    for a in range(1, d):
        u = u + nh[a] * (x[:, a] - c[a])
    u = u / width
    t = libm(TANH, u)
    e = libm(EXP, -2.0 * np.abs(u))
    slope = scale * (4.0 * e / ((1.0 + e) * (1.0 + e))) / width
    return scale * t + offset, np.stack([slope * nh[a] for a in range(d)], axis=1)


def _bump(x, c, width, scale, offset):
    d = x.shape[1]
    c = _axis(c, d)
    r = [x[:, a] - c[a] for a in range(d)]
    q = r[0] * r[0]
    for a in range(1, d):
        q = q + r[a] * r[a]
    w2 = width * width
    e = libm(EXP, -(q / w2))
    coef = (-2.0 * scale) / w2
    return scale * e + offset, np.stack([(coef * r[a]) * e for a in range(d)], axis=1)


# ------------------------------------------------------------------ parameter checks



def _real(where, v):
    if not is_finite_real(v):
        raise ValueError(f"{where} must be a finite real number; got {v!r:.80}")
    return float(v)


def _vector(where, v, *, scalar_ok=True, lo=1, hi=MAX_DIM):
    """A number (if ``scalar_ok``) or a list of lo..hi finite real numbers."""
    if scalar_ok and is_finite_real(v):
        return float(v)
    items = (list(v) if isinstance(v, (list, tuple))
             or isinstance(v, np.ndarray) and v.ndim == 1 else None)
    if (items is None or not lo <= len(items) <= hi
            or not all(is_finite_real(u) for u in items)):
        what = "a finite real number or " if scalar_ok else ""
        raise ValueError(f"{where} must be {what}a list of {lo} to {hi} finite real numbers"
                         f"{' (one per axis)' if hi == MAX_DIM else ''}; got {v!r:.80}")
    return [float(u) for u in items]


def _whole(v) -> bool:
    """A whole number >= 0: an int, or a finite float of whole value (``2.0``)."""
    if is_whole(v):
        return v >= 0
    return is_finite_real(v) and v >= 0 and v == int(v)


def _terms(where, v):
    """``mono``'s terms: [[coef, p_1, ..., p_d], ...], as [float, int, ...] lists."""
    form = "a non-empty list of terms [coef, p_1, ..., p_d] (d = 1, 2 or 3)"
    if not isinstance(v, (list, tuple)) or not v:
        raise ValueError(f"{where} must be {form}; got {v!r:.80}")
    if len(v) > MAX_TERMS:
        raise ValueError(f"{where} has {len(v)} terms; at most {MAX_TERMS}")
    out = []
    for j, term in enumerate(v):
        w = f"term {j} of {where}"
        if not isinstance(term, (list, tuple)) or not 2 <= len(term) <= MAX_DIM + 1:
            raise ValueError(f"{w} must be a list [coef, p_1, ..., p_d] of 2 to "
                             f"{MAX_DIM + 1} numbers; got {term!r:.80}")
        if len(term) != len(v[0]):
            raise ValueError(f"{w} has {len(term) - 1} exponents but term 0 has "
                             f"{len(v[0]) - 1}: every term needs one exponent per axis")
        coef = _real(f"the coefficient of {w}", term[0])
        if not all(_whole(p) for p in term[1:]):
            raise ValueError(f"the exponents of {w} must be whole numbers >= 0; got "
                             f"{list(term[1:])!r:.80}")
        exps = [int(p) for p in term[1:]]
        if sum(exps) > MAX_DEGREE:
            raise ValueError(f"{w} has total degree {sum(exps)}; at most {MAX_DEGREE}")
        out.append([coef, *exps])
    return out


def _wavevectors(where, v):
    if not isinstance(v, (list, tuple)) or not v or len(v) > MAX_TERMS:
        raise ValueError(f"{where} must be a non-empty list of at most {MAX_TERMS} wave "
                         f"vectors, each a list of d numbers; got {v!r:.80}")
    out = [_vector(f"wave vector {j} of {where}", kv, scalar_ok=False)
           for j, kv in enumerate(v)]
    if len({len(kv) for kv in out}) > 1:
        raise ValueError(f"{where}: every wave vector needs the same number of components "
                         f"(d); got lengths {[len(kv) for kv in out]}")
    return out


def _positive(where, v):
    v = _real(where, v)
    if not v > 0:
        raise ValueError(f"{where} must be positive; got {v!r}")
    return v


def _normal(where, v):
    v = _vector(where, v, scalar_ok=False)
    if not any(u != 0 for u in v):
        raise ValueError(f"{where} must be a direction (not all zero); got {v!r}")
    return v


def _per_wave(where, v):
    if is_finite_real(v):
        return float(v)
    return _vector(where, v, hi=MAX_TERMS)


_CHECKS = {"terms": _terms, "center": _vector, "c": _vector, "k": _vector, "phase": _vector,
           "rate": _vector, "n": _normal, "width": _positive, "scale": _real,
           "offset": _real}
_WAVE_CHECKS = {"k": _wavevectors, "scale": _per_wave, "phase": _per_wave}
#: The vector parameters of each function: a list holds one number per axis.
_AXIS_KEYS = {"mono": ("center",), "waves": (), "sinexp": ("k", "phase", "rate", "c"),
              "front": ("n", "c"), "bump": ("c",)}


def check_param(name: str, key: str, value, where: str):
    """One parameter of the function ``name`` of this module (a known key), checked and normalised:
    numbers as float, vectors as lists of float, terms as [float, int, ...] lists.
    ValueError starting with ``where`` (e.g. "parameter 'n' of 'front'")."""
    fn = (_WAVE_CHECKS.get(key) if name == "waves" else None) or _CHECKS[key]
    return fn(where, value)


def dims_of(name: str, params: dict) -> tuple[tuple, str]:
    """(the dimensions ``name`` accepts with these checked parameters, why: "" or e.g.
    "its terms have 2 exponents"); ValueError when their lengths disagree."""
    said = {}  # key -> (d, what fixes it)
    if name == "mono":
        d = len(params["terms"][0]) - 1
        said["terms"] = (d, f"terms have {d} exponent{'s' * (d > 1)}")
    if name == "waves":
        d = len(params["k"][0])
        said["k"] = (d, f"wave vectors k have {d} component{'s' * (d > 1)}")
        for key in ("scale", "phase"):
            v = params[key]
            if isinstance(v, list) and len(v) != len(params["k"]):
                raise ValueError(f"parameter {key!r} of 'waves' lists {len(v)} values for "
                                 f"{len(params['k'])} waves; give one per wave or one number")
    for key in _AXIS_KEYS[name]:
        if isinstance(params[key], list):
            d = len(params[key])
            said[key] = (d, f"{key} lists {d} number{'s' * (d > 1)}")
    found = {d for d, _ in said.values()}
    if len(found) > 1:
        raise ValueError(f"the parameters of {name!r} disagree on the dimension: "
                         + ", ".join(text for _, text in said.values()))
    if not found:
        return (1, 2, 3), ""
    d, text = next(iter(said.values()))
    return (d,), f"its {text}"


def _field(name, evaluate, params, formula) -> Field:
    return Field(name, evaluate, params, formula, dims=(1, 2, 3), check=check_param,
                 dims_of=dims_of)


#: The functions of x in d = 1, 2, 3, in registry order.
FIELDS = (
    _field("mono", _mono, {"terms": _PAPER_2D_TEST1, "center": 1.0},
           "sum_j coef_j prod_k (x_k - center_k)^p_jk"),
    _field("waves", _waves, {"k": [[1.0, 1.0]], "scale": 1.0, "phase": 0.0, "offset": 0.0},
           "offset + sum_j scale_j sin(k_j . x + phase_j)"),
    _field("sinexp", _sinexp, {"k": 1.0, "phase": 0.0, "rate": 0.0, "c": 0.0, "scale": 1.0,
                               "offset": 0.0},
           "scale prod_k sin(k_k x_k + phase_k) exp(rate . (x - c)) + offset"),
    _field("front", _front, {"n": [1.0, 1.0], "c": 1.0, "width": 0.1, "scale": 1.0,
                             "offset": 0.0},
           "scale * tanh((n/|n|) . (x - c) / width) + offset"),
    _field("bump", _bump, {"c": 1.0, "width": 0.5, "scale": 1.0, "offset": 0.0},
           "scale * exp(-|x - c|^2 / width^2) + offset"),
)
