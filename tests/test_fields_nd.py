"""The test functions of x in d = 1, 2, 3 (sphconv/fields/anydim.py): exact gradients, the
documented order of operations bit for bit, pinned values, parameter and shape checks,
labels, and the scene setting that refuses a function of the wrong dimension."""
import math
import subprocess
import sys

import numpy as np
import pytest

from sphconv.errors import ConfigError
from sphconv.fields.anydim import unit_normal
from sphconv.fields.ops import ipow as _ipow
from sphconv.fields.registry import FIELDS, make_field
from sphconv.config.scene import functions

EPS = np.finfo(np.float64).eps
ND = ("mono", "waves", "sinexp", "front", "bump")
Q2 = [[1.0, 2, 0], [1.0, 0, 2], [1.0, 1, 1]]                      # paper 2D test 1
Q3 = [[1.0, 2, 0, 0], [1.0, 0, 2, 0], [1.0, 1, 1, 0], [1.0, 0, 0, 2], [1.0, 0, 1, 1]]
C2 = [[1.0, 3, 0], [1.0, 0, 3], [1.0, 2, 1]]                      # paper 2D test 2
C3 = [[1.0, 3, 0, 0], [1.0, 0, 3, 0], [1.0, 2, 1, 0], [1.0, 0, 0, 3]]


def _points(d, n=40, seed=1):
    """n points of [0, 2]^d on the binary grid i / 64: exact, and so are x +- 2^-17."""
    return np.random.default_rng(seed).integers(3, 126, (n, d)) / 64.0


# ------------------------------------------------- the documented order, bit for bit
# Python floats and the math module (the same C library _libm calls), one operation
# at a time in the order the docstring of sphconv/fields/anydim.py gives.

def _ref_pow(r, p):
    out = 1.0 if p == 0 else r
    for _ in range(p - 1):
        out = out * r
    return out


def _ref_mono(x, terms, center):
    c = center if isinstance(center, list) else [center] * len(x)
    r = [x[a] - c[a] for a in range(len(x))]
    f, g = 0.0, [0.0] * len(x)
    for coef, *exps in terms:
        t = coef
        for a, p in enumerate(exps):
            if p:
                t = t * _ref_pow(r[a], p)
        f = f + t
        for a, p in enumerate(exps):
            if p:
                u = coef * p
                for b, q in enumerate(exps):
                    if b == a and p > 1:
                        u = u * _ref_pow(r[a], p - 1)
                    elif b != a and q:
                        u = u * _ref_pow(r[b], q)
                g[a] = g[a] + u
    return f, g


def _ref_front(x, n, c, width, scale, offset):
    nh = unit_normal(n)
    c = c if isinstance(c, list) else [c] * len(x)
    u = nh[0] * (x[0] - c[0])
    for a in range(1, len(x)):
        u = u + nh[a] * (x[a] - c[a])
    u = u / width
    e = math.exp(-2.0 * abs(u))
    slope = scale * (4.0 * e / ((1.0 + e) * (1.0 + e))) / width
    return scale * math.tanh(u) + offset, [slope * v for v in nh]


def _ref_bump(x, c, width, scale, offset):
    c = c if isinstance(c, list) else [c] * len(x)
    r = [x[a] - c[a] for a in range(len(x))]
    q = r[0] * r[0]
    for a in range(1, len(x)):
        q = q + r[a] * r[a]
    w2 = width * width
    e = math.exp(-(q / w2))
    return scale * e + offset, [((-2.0 * scale) / w2 * v) * e for v in r]


def _ref_waves(x, k, scale, phase, offset):
    f, g = 0.0, [0.0] * len(x)
    for j, kv in enumerate(k):
        s = scale[j] if isinstance(scale, list) else scale
        a = kv[0] * x[0]
        for b in range(1, len(kv)):
            a = a + kv[b] * x[b]
        a = a + (phase[j] if isinstance(phase, list) else phase)
        f = f + s * math.sin(a)
        g = [g[b] + (s * kv[b]) * math.cos(a) for b in range(len(kv))]
    return f + offset, g


def _ref_sinexp(x, k, phase, rate, c, scale, offset):
    d = len(x)
    k, phase, rate, c = ([v] * d if not isinstance(v, list) else v for v in (k, phase, rate, c))
    args = [k[a] * x[a] + phase[a] for a in range(d)]
    s = [math.sin(v) for v in args]
    u = rate[0] * (x[0] - c[0])
    for a in range(1, d):
        u = u + rate[a] * (x[a] - c[a])
    e, p = math.exp(u), s[0]
    for v in s[1:]:
        p = p * v
    g = []
    for a in range(d):
        q = k[a] * math.cos(args[a])
        for b in range(d):
            if b != a:
                q = q * s[b]
        g.append((scale * (q + rate[a] * p)) * e)
    return (scale * p) * e + offset, g


REF = {"mono": _ref_mono, "front": _ref_front, "bump": _ref_bump, "waves": _ref_waves,
       "sinexp": _ref_sinexp}

CASES = [  # (name, params): every function in 2D and 3D, some in 1D
    ("mono", {"terms": Q2}), ("mono", {"terms": Q3}), ("mono", {"terms": C2}),
    ("mono", {"terms": C3}),
    ("mono", {"terms": [[2.5, 1, 3], [-0.5, 4, 0], [3.0, 0, 0]], "center": [0.75, 1.25]}),
    ("mono", {"terms": [[1.0, 5], [-2.0, 1]], "center": 0.5}),
    ("waves", {"k": [[1.0, 2.0], [-3.0, 0.5]], "scale": [1.0, 0.5], "phase": [0.3, -1.0],
               "offset": 2.0}),
    ("waves", {"k": [[1.0, -1.0, 2.0]], "scale": 2.0}),
    ("sinexp", {"k": [1.0, 2.0], "phase": 0.25, "rate": [0.5, -1.0], "c": 1.0}),
    ("sinexp", {"k": 1.5, "rate": 0.3, "c": [1.0, 0.5, 1.5], "scale": -2.0, "offset": 1.0}),
    ("sinexp", {"k": 3.0, "rate": 0.5}),
    ("front", {"n": [1.0, 2.0], "width": 0.25}),
    ("front", {"n": [1.0, -1.0, 0.5], "c": [1.0, 0.9, 1.1], "width": 0.5, "scale": 2.0}),
    ("front", {"n": [-3.0], "width": 0.2}),
    ("bump", {"c": [1.0, 0.5], "width": 0.4, "scale": 3.0, "offset": -1.0}),
    ("bump", {"width": 0.7}),
]
DIM_OF = {0: 2, 1: 3, 2: 2, 3: 3, 4: 2, 5: 1, 6: 2, 7: 3, 8: 2, 9: 3, 10: 2, 11: 2, 12: 3,
          13: 1, 14: 2, 15: 3}


@pytest.mark.parametrize("i", range(len(CASES)))
def test_evaluation_is_the_documented_order_of_operations(i):
    name, params = CASES[i]
    spec = make_field(name, **params)
    d = DIM_OF[i]
    assert d in spec.dims
    x = _points(d, 60, seed=i)
    f, g = spec(x)
    assert f.shape == (60,) and g.shape == (60, d) and f.dtype == g.dtype == np.float64
    for row, fv, gv in zip(x.tolist(), f.tolist(), g.tolist()):
        fr, gr = REF[name](row, **spec.params)
        assert (fv, gv) == (fr, gr)  # bit for bit (== on floats, no tolerance)


def test_the_paper_polynomials_are_the_issue_formulas():
    # the documented order is one rounding per product and sum: a few ulp of the value
    # and gradient scale (|r| <= 1, 5 terms of 2 to 3 factors: 16 eps bounds it)
    x = _points(3, 200)
    r = x - 1.0
    X, Y, Z = r[:, 0], r[:, 1], r[:, 2]
    want = {
        "Q2": (X * X + Y * Y + X * Y, [2 * X + Y, 2 * Y + X]),
        "Q3": (X * X + Y * Y + X * Y + Z * Z + Y * Z, [2 * X + Y, 2 * Y + X + Z, 2 * Z + Y]),
        "C2": (X ** 3 + Y ** 3 + X * X * Y, [3 * X * X + 2 * X * Y, 3 * Y * Y + X * X]),
        "C3": (X ** 3 + Y ** 3 + X * X * Y + Z ** 3,
               [3 * X * X + 2 * X * Y, 3 * Y * Y + X * X, 3 * Z * Z]),
    }
    for key, terms in (("Q2", Q2), ("Q3", Q3), ("C2", C2), ("C3", C3)):
        d = len(terms[0]) - 1
        f, g = make_field("mono", terms=terms)(x[:, :d])
        fw, gw = want[key]
        assert np.all(np.abs(f - fw) <= 16 * EPS * 8), key
        assert np.all(np.abs(g - np.stack(gw, axis=1)) <= 16 * EPS * 8), key
    assert make_field("mono").params["terms"] == Q2  # the default is the paper's test 1


# ------------------------------------------------------------ exact gradients
H = 2.0 ** -17
# (case index, M3, S): M3 bounds every third derivative along one axis on [0, 2]^d (the
# central difference's truncation is H^2/6 M3); S bounds the magnitude of every
# intermediate of f (arguments of sin/exp/tanh times the factor they are multiplied by,
# and the partial sums), so f's rounding, <= 32 roundings of <= eps/2 S each, is at most
# 16 eps S and the difference quotient's 16 eps S / H.
FD_CASES = [
    (5, 5 * 4 * 3 * 1.5 ** 2, 20.0),                     # (x-1/2)^5: 60 |r|^2, r <= 1.5
    (6, 8.0 + 0.5 * 27.0, 2.0 + 1.5 * (7.0 + 1.0)),       # sum |s_j| |k_jb|^3
    (7, 2.0 * 8.0, 2.0 * 9.0),
    (8, (4.0 + 1.0) ** 1.5 * math.exp(1.5), 10.0 * math.exp(1.5)),  # (k^2+r^2)^1.5 max E
    (9, 2.0 * (1.5 ** 2 + 0.09) ** 1.5 * math.exp(0.9), 2.0 * 4.0 * math.exp(0.9) + 1.0),
    (11, 2.0 / 0.25 ** 3, 40.0),                           # |tanh'''| <= 2, |nhat_a| <= 1
    (12, 2.0 * 2.0 / 0.5 ** 3, 20.0),
    (14, 3.0 * 4.0 / 0.4 ** 3, 60.0),                      # |d^3/ds^3 e^(-s^2)| < 4
    (15, 4.0 / 0.7 ** 3, 30.0),
]


@pytest.mark.parametrize("i,m3,s", FD_CASES)
def test_gradient_matches_central_difference(i, m3, s):
    name, params = CASES[i]
    spec = make_field(name, **params)
    d = DIM_OF[i]
    x = _points(d, 80, seed=10 + i)
    xs = x if d > 1 else x[:, 0]
    _, g = spec(xs)
    g = g.reshape(len(x), d)
    for a in range(d):
        step = np.zeros(d)
        step[a] = H
        fp, _ = spec((x + step) if d > 1 else (x + step)[:, 0])
        fm, _ = spec((x - step) if d > 1 else (x - step)[:, 0])
        fd = (fp - fm) / (2 * H)
        tol = m3 * H ** 2 / 6 + 16 * EPS * s / H + 8 * EPS * np.abs(g[:, a])
        assert np.all(np.abs(fd - g[:, a]) <= tol), (name, a)
        assert np.any(np.abs(fd - g[:, a] * (1 + 1e-6)) > tol)  # a 1e-6 error is caught


@pytest.mark.parametrize("i", [0, 1, 2, 3, 4, 5])
def test_mono_gradient_matches_complex_step(i):
    # Im f(x + i h e_a) / h = df/dx_a + O(h^2) without a subtraction; h = 1e-20 leaves
    # only rounding: each of the n <= 40 products and sums of a term rounds by eps/2 of
    # its magnitude, bounded by D = sum |coef| p_max |r|^(deg-1) <= sum |coef| deg 1.5^deg.
    name, params = CASES[i]
    spec = make_field(name, **params)
    d = DIM_OF[i]
    x = _points(d, 50, seed=20 + i)
    _, g = spec(x)
    D = sum(abs(t[0]) * sum(t[1:]) * 1.5 ** max(sum(t[1:]) - 1, 0)
            for t in spec.params["terms"])
    for a in range(d):
        z = x.astype(complex)
        z[:, a] += 1e-20j
        f, _ = FIELDS["mono"].evaluate(z, **spec.params)
        assert np.all(np.abs(f.imag / 1e-20 - g[:, a]) <= 40 * EPS * D)


# ---------------------------------------------------------------- pinned values
# (name, params, x, f, grad) as float.hex: mono is IEEE products and sums only (the same
# on every machine); the others call the C library (the same for glibc on CPUs with
# FMA and AVX2, see the docstring of sphconv/fields/ops.py).  Do not edit them to pass: a
# change moves every nD table.
PINNED = [
    ("mono", {"terms": C3}, [0.3, 1.7, 1.1],
     "0x1.604189374bc69p-2", ["0x1.f5c28f5c28f5ap-2",
                              "0x1.f5c28f5c28f5bp+0", "0x1.eb851eb851ec8p-6"]),
    ("mono", {"terms": Q2}, [0.1, 1.9],
     "0x1.9eb851eb851ebp-1", ["-0x1.ccccccccccccep-1", "0x1.ccccccccccccbp-1"]),
    ("front", {"n": [1.0, 2.0], "width": 0.25}, [0.95, 1.2],
     "0x1.1c582dc27597ap-1", ["0x1.3cb45a25faa8ep+0", "0x1.3cb45a25faa8ep+1"]),
    ("bump", {"width": 0.7}, [0.9, 1.05, 1.3],
     "0x1.9f5baa0ac5a9fp-1", ["0x1.53115bca19858p-2", "-0x1.53115bca1985fp-3",
                              "-0x1.fc9a09af26487p-1"]),
    ("waves", {"k": [[1.0, 2.0], [-3.0, 0.5]], "phase": [0.3, -1.0]}, [0.9, 1.05],
     "-0x1.fd50b90cd152ep-4", ["0x1.016369707c792p+1", "-0x1.3cc25515bc79bp+1"]),
    ("sinexp", {"k": [1.0, 2.0], "rate": [0.5, -1.0], "c": 1.0}, [0.9, 1.05],
     "0x1.394197a2ab6dfp-1", ["0x1.9536836e5cef8p-1", "-0x1.53d5d7bcf25cep+0"]),
]


@pytest.mark.parametrize("name,params,x,f,g", PINNED)
def test_pinned_values_bit_for_bit(name, params, x, f, g):
    spec = make_field(name, **params)
    xs = np.tile(x, (37, 1))  # alone or in a longer array: the same bits
    fv, gv = spec(xs)
    assert {v.hex() for v in fv} == {f}
    for a in range(len(x)):
        assert {v.hex() for v in gv[:, a]} == {g[a]}


# ------------------------------------------------------------------ dimensions


def test_dims_follow_the_parameters():
    assert all(FIELDS[n].dims == (1, 2, 3) for n in ND)
    assert all(FIELDS[n].dims == (1,) for n in ("power", "poly", "sin", "exp", "tanh"))
    assert make_field("mono", terms=Q3).dims == (3,)
    assert make_field("mono", terms=[[1.0, 4]]).dims == (1,)
    assert make_field("bump").dims == (1, 2, 3)            # every parameter a scalar
    assert make_field("bump", c=[1.0, 1.0]).dims == (2,)
    assert make_field("front", n=[0.0, 0.0, 1.0]).dims == (3,)
    assert make_field("waves", k=[[1.0], [2.0]]).dims == (1,)
    assert make_field("sinexp", rate=[1.0, 0.0]).dims == (2,)
    assert make_field("power").dims == (1,)


def test_dim_one_takes_x_of_shape_n_and_returns_the_gradient_of_shape_n():
    x = _points(1, 30)
    for spec in (make_field("bump", width=0.3), make_field("mono", terms=[[1.0, 3], [2.0, 1]]),
                 make_field("front", n=[-1.0]), make_field("sinexp", k=2.0, rate=0.5)):
        f1, g1 = spec(x[:, 0])
        f2, g2 = spec(x)
        assert f1.shape == g1.shape == (30,) and g2.shape == (30, 1)
        assert np.array_equal(f1, f2) and np.array_equal(g1, g2[:, 0])
    # the 1D monomial is the 1D polynomial (same value to rounding: Horner vs products)
    f, g = make_field("mono", terms=[[1.0, 3], [2.0, 1]], center=0.5)(x[:, 0])
    fp, gp = make_field("poly", coeffs=[0.0, 2.0, 0.0, 1.0], c=0.5)(x[:, 0])
    assert np.allclose(f, fp, rtol=8 * EPS, atol=8 * EPS)  # |f| <= 6: a few roundings
    assert np.allclose(g, gp, rtol=8 * EPS, atol=8 * EPS)


@pytest.mark.parametrize("spec,x,match", [
    (("mono", {}), np.zeros((4, 3)), r"takes x of shape \(N, 2\): it accepts dim 2 "
                                     r"\(its terms have 2 exponents\); got x of shape \(4, 3\)"),
    (("mono", {}), np.zeros(4), r"shape \(N, 2\).*got x of shape \(4,\)"),
    (("front", {"n": [1.0, 0.0, 0.0]}), np.zeros((4, 2)), r"its n lists 3 numbers"),
    (("bump", {}), np.zeros((4, 4)), r"\(N,\) or \(N, 1\) or \(N, 2\) or \(N, 3\)"),
    (("bump", {}), np.zeros((2, 2, 2)), r"got x of shape \(2, 2, 2\)"),
    (("bump", {}), np.array([[0.0, np.nan]]), "finite"),
    (("bump", {}), np.array([[0.0, 1j]]), "real numbers"),
])
def test_a_wrong_shape_of_x_is_refused(spec, x, match):
    with pytest.raises(ValueError, match=match):
        make_field(spec[0], **spec[1])(x)


# --------------------------------------------------------- parameter checks


@pytest.mark.parametrize("name,params,match", [
    ("mono", {"terms": []}, "non-empty list of terms"),
    ("mono", {"terms": [[1.0]]}, "term 0 of parameter 'terms' of 'mono' must be a list"),
    ("mono", {"terms": [[1.0, 1, 1, 1, 1]]}, "2 to 4 numbers"),
    ("mono", {"terms": [[1.0, 2, 0], [1.0, 2]]}, "term 1 .* has 1 exponents but term 0 has 2"),
    ("mono", {"terms": [[1.0, 2.5, 0]]}, "whole numbers >= 0"),
    ("mono", {"terms": [[1.0, -1, 0]]}, "whole numbers >= 0"),
    ("mono", {"terms": [[1.0, True, 0]]}, "whole numbers >= 0"),
    ("mono", {"terms": [["a", 1, 0]]}, "the coefficient of term 0 .* finite real number"),
    ("mono", {"terms": [[1.0, 600, 401]]}, "total degree 1001; at most 1000"),
    ("mono", {"terms": [[1.0, 1, 0]] * 1001}, "1001 terms; at most 1000"),
    ("mono", {"center": [1.0, 1.0, 1.0]}, "disagree on the dimension: terms have 2 exponents, "
                                          "center lists 3 numbers"),
    ("mono", {"center": "x"}, "parameter 'center' of 'mono' must be a finite real number or "
                              "a list of 1 to 3"),
    ("front", {"n": [0.0, 0.0]}, "parameter 'n' of 'front' must be a direction"),
    ("front", {"n": 1.0}, "parameter 'n' of 'front' must be a list of 1 to 3"),
    ("front", {"width": -1.0}, "parameter 'width' of 'front' must be positive"),
    ("front", {"n": [1.0, 1.0], "c": [1.0, 1.0, 1.0]}, "disagree on the dimension"),
    ("waves", {"k": [[1.0, 2.0], [1.0]]}, "same number of components"),
    ("waves", {"k": [1.0, 2.0]}, "wave vector 0 of parameter 'k' of 'waves'"),
    ("waves", {"scale": [1.0, 2.0]}, "lists 2 values for 1 waves"),
    ("sinexp", {"k": [1.0, 2.0], "rate": [1.0, 2.0, 3.0]}, "k lists 2 numbers, rate lists 3"),
    ("sinexp", {"kk": 1.0}, "unknown parameter 'kk' for function 'sinexp'.*did you mean 'k'"),
    ("bump", {"width": 0.0}, "parameter 'width' of 'bump' must be positive"),
    ("bump", {"scale": float("inf")}, "parameter 'scale' of 'bump' must be a finite real"),
    ("bump", {"c": [1.0, [1.0]]}, "parameter 'c' of 'bump'"),
])
def test_bad_parameters_are_refused_with_a_message_naming_them(name, params, match):
    with pytest.raises(ValueError, match=match):
        make_field(name, **params)


def test_every_bad_kind_of_value_is_a_value_error_naming_the_parameter():
    bad = ["abc", 1j, float("nan"), float("inf"), True, [1.0, "x"], {"a": 1}, None]
    for name in ND:
        for key in FIELDS[name].params:
            for v in bad:
                with pytest.raises(ValueError, match=f"'{key}' of '{name}'"):
                    make_field(name, **{key: v})


def test_parameters_are_normalised_and_the_normal_is_normalised_at_evaluation():
    spec = make_field("mono", terms=[[2, 1.0, 0], [1.5, 0, 2]], center=[1, 0])
    assert spec.params["terms"] == [[2.0, 1, 0], [1.5, 0, 2]]
    assert spec.params["center"] == [1.0, 0.0]
    assert all(type(p) is int for t in spec.params["terms"] for p in t[1:])
    assert make_field("front", n=[3, 4]).params["n"] == [3.0, 4.0]  # kept as given
    assert unit_normal([3.0, 4.0]) == [0.6, 0.8]
    big = unit_normal([1e300, 1e300])  # no overflow of the squares
    assert big == unit_normal([1.0, 1.0]) and abs(math.hypot(*big) - 1.0) <= EPS
    x = _points(2, 10)
    assert np.array_equal(make_field("front", n=[3.0, 4.0])(x)[0],
                          make_field("front", n=[0.6, 0.8])(x)[0])


# ------------------------------------------------------------------ labels


def test_labels_generated_and_given():
    assert make_field("mono").label == "mono"  # the defaults: the paper's 2D test 1
    assert make_field("mono", terms=C2).label == "mono(terms=[[1;3;0];[1;0;3];[1;2;1]])"
    assert make_field("front", n=[1.0, 0.0], width=0.05).label == "front(n=[1;0],width=0.05)"
    assert make_field("mono", terms=C2, label="cubic").label == "cubic"
    assert make_field("mono", terms=C2, label="cubic").params_json == \
        make_field("mono", terms=C2).params_json  # a label is not a parameter
    # the 1D labels do not change
    assert [make_field(n).label for n in ("power", "poly", "sin", "exp", "tanh")] == \
        ["power(p=2)", "poly", "sin", "exp", "tanh"]
    assert make_field("power", p=3, c=0.5).label == "power(c=0.5,p=3)"


@pytest.mark.parametrize("label,match", [
    ("", "non-empty"), ("   ", "non-empty"), (3, "non-empty string"), ("x" * 41, "at most 40"),
    ("a\nb", "newline"), ("a\tb", "newline, tab"),
])
def test_a_bad_label_is_refused(label, match):
    with pytest.raises(ValueError, match=match):
        make_field("mono", label=label)


# -------------------------------------------------- the scene setting `functions`


def test_scene_functions_take_a_label_and_check_the_dim():
    specs = functions([{"name": "mono", "terms": Q3, "label": "quadratic"},
                       {"name": "mono", "terms": C3, "label": "cubic"}, "bump"], "s.functions",
                      dim=3)
    assert [s.label for s in specs] == ["quadratic", "cubic", "bump"]
    assert [s.label for s in functions(["power", {"name": "power", "p": 3}], "f")] == \
        ["power(p=2)", "power(p=3)"]  # dim 1 is the default; 1D labels unchanged


@pytest.mark.parametrize("items,dim,key,match", [
    (["power"], 2, "f[0]", "function 'power' does not accept dim = 2: it accepts dim 1"),
    ([{"name": "mono", "terms": Q3}], 2, "f[0]",
     "function 'mono' does not accept dim = 2: it accepts dim 3 .its terms have 3 exponents"),
    (["front"], 3, "f[0]", "does not accept dim = 3: it accepts dim 2 .its n lists 2 numbers"),
    ([{"name": "mono", "terms": Q2, "label": ""}], 2, "f[0].label", "non-empty"),
    ([{"name": "mono", "terms": Q2, "label": "a\nb"}], 2, "f[0].label", "newline"),
    ([{"name": "mono", "terms": Q2, "label": "q"}, {"name": "bump", "label": "q"}], 2,
     "f[0].label", "label 'q' also names f\\[1\\]"),
    ([{"name": "bump", "label": "mono"}, "mono"], 2, "f[0].label", "also names f\\[1\\] .mono"),
    ([{"name": "mono", "terms": [[1.0, 2.5]]}], 1, "f[0].terms", "whole numbers"),
    ([{"name": "mono", "center": [1.0, 1.0, 1.0]}], 2, "f[0]", "disagree on the dimension"),
])
def test_scene_functions_refuse_with_the_key(items, dim, key, match):
    with pytest.raises(ConfigError, match=match) as err:
        functions(items, "f", dim=dim)
    assert err.value.key == key


# ---------------------------------------------------------- registry, imports


def test_sphconv_list_shows_the_nd_functions():
    from click.testing import CliRunner

    from sphconv.cli.main import main

    out = CliRunner().invoke(main, ["list"]).output
    assert all(f"  {n} " in out for n in ND)


@pytest.mark.parametrize("first", ["sphconv.fields.anydim", "sphconv.fields.interval",
                                   "sphconv.fields.registry", "sphconv.fields.ops"])
def test_any_fields_module_imported_first_fills_the_one_registry(first):
    code = (f"import {first}; import sphconv.fields.anydim as nd, sphconv.fields.interval as one; "
            "from sphconv.fields.registry import FIELDS; "
            "assert [f.name for f in (*one.FIELDS, *nd.FIELDS)] == list(FIELDS); "
            "assert all(FIELDS[f.name] is f for f in (*one.FIELDS, *nd.FIELDS)); print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.stdout.strip() == "ok", out.stderr
    assert _ipow(np.array([2.0]), 3)[0] == 8.0


def test_every_field_declares_its_dims_and_checks():
    from sphconv.fields.registry import register
    for name, f in FIELDS.items():
        assert f.dims in ((1,), (1, 2, 3)) and f.check is not None, name
        assert (f.dims_of is None) == (f.dims == (1,)), name
    with pytest.raises(ValueError, match="already registered"):
        register(FIELDS["mono"])


def test_scene_functions_dim_none_skips_the_dim_check():
    specs = functions(["power", {"name": "mono", "terms": Q3}], "defaults.functions", dim=None)
    assert [s.dims for s in specs] == [(1,), (3,)]
