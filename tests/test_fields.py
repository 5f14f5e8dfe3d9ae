"""The test functions: pinned values, exact derivatives, the same bits on every machine.

See the docstring of sphconv/fields/ops.py for which operations the evaluators use and
which of their results are machine-independent.
"""
import math
import os
import platform

import numpy as np
import pytest

from sphconv.fields.ops import ipow as _ipow, libm as _libm, libm_loop as _libm_loop
from sphconv.fields.registry import FIELDS, make_field
from sphconv.results.machine import machine_info

EPS = np.finfo(np.float64).eps

# ----------------------------------------------------------------- pinned values
# (function, parameters, x, f(x), f'(x)), all as float.hex.  These are the values the
# results in results/ are computed from, and they must be the same on every machine.
# Do not edit them to make the test pass: a change here moves every table, and needs
# results/ regenerated and the change reported.  Why each is expected to hold anywhere:
# * power and poly use IEEE multiplication and addition only (correctly rounded on every
#   CPU).  The x of the p = 3 rows are nodes of the paper's finest level (dx = 0.1/2^10)
#   where (r * r) * r is one ulp away from numpy's AVX-512 np.power(x - 1, 3), which
#   there equals libm's pow and the correctly rounded cube (f ends in ...49c, ...c68,
#   ...cb0, ...49f instead of ...49d, ...c69, ...cb1, ...4a0): the old evaluation.
# * sin, exp, tanh call the C library; at each x below glibc 2.36's sin, cos, exp and
#   tanh return the correctly rounded value (checked against mpmath at 200 bits), so a
#   C library that rounds correctly there gives the same bits.  The exp and tanh points
#   are ones where numpy's own SIMD exp / tanh (on an AVX-512 CPU) differ from libm.
PINNED = [
    ("power", {"p": 2}, "0x1.999999999999ap-12", "0x1.ff999eb851eb9p-1", "-0x1.ffccccccccccdp+0"),
    ("power", {"p": 2}, "0x1.5a1999999999ap-1", "0x1.ae0b3d70a3d6fp-4", "-0x1.4bcccccccccccp-1"),
    ("power", {"p": 2}, "0x1.ffe6666666667p+0", "0x1.ff999eb851ebbp-1", "0x1.ffccccccccccep+0"),
    ("power", {"p": 3}, "0x1.999999999999ap-12", "-0x1.ff6675c20c49dp-1", "0x1.7fb3370a3d70bp+1"),
    ("power", {"p": 3}, "0x1.5a1999999999ap-1", "-0x1.16b048b74bc69p-5", "0x1.42886e147ae13p-2"),
    ("power", {"p": 3}, "0x1.573999999999ap+0", "0x1.44092995a1cb1p-5", "0x1.64a26851eb855p-2"),
    ("power", {"p": 3}, "0x1.ffe6666666667p+0", "0x1.ff6675c20c4a0p-1", "0x1.7fb3370a3d70cp+1"),
    ("power", {"p": 6}, "0x1.999999999999ap-12", "0x1.fecd198f5cedap-1", "-0x1.7f4026628f8d6p+2"),
    ("power", {"p": 6}, "0x1.5a1999999999ap-1", "0x1.2f63575229430p-10", "-0x1.5f1e40f339799p-6"),
    ("poly", {"coeffs": [1.0, -2.0, 0.5, 3.0], "c": 0.25},
     "0x1.999999999999ap-12", "0x1.7bd4c852b020cp+0", "-0x1.b059828f5c290p+0"),
    ("poly", {"coeffs": [1.0, -2.0, 0.5, 3.0], "c": 0.25},
     "0x1.573999999999ap+0", "0x1.a731f4ede4dd5p+1", "0x1.3987a02e147afp+3"),
    ("sin", {"k": 3.0}, "0x1.060d7be6f245cp+0", "0x1.2131c77f7940bp-4", "-0x1.7f0aac8fd0844p+1"),
    ("sin", {"k": 3.0}, "0x1.e6a32d7782a55p+0", "-0x1.18c2c9110da6cp-1", "0x1.411de65fb3467p+1"),
    ("sin", {"k": 3.0}, "0x1.273d27b04760cp-2", "0x1.85aaae14ef689p-1", "0x1.f22e2b40c7504p+0"),
    ("exp", {"k": 1.5, "c": 0.5}, "0x1.8da968bee9443p+0", "0x1.36bb856237f54p+2", "0x1.d219481353efep+2"),
    ("exp", {"k": 1.5, "c": 0.5}, "0x1.c0c97865ae161p+0", "0x1.a342e516d751fp+2", "0x1.3a722bd1217d7p+3"),
    ("exp", {"k": 1.5, "c": 0.5}, "0x1.58cfbbfcfabd0p+0", "0x1.c7f653289d2c0p+1", "0x1.55f8be5e75e10p+2"),
    ("tanh", {"width": 0.1}, "0x1.060d7be6f245cp+0", "0x1.db6372346290ap-3", "0x1.2ec20d0dd05ddp+3"),
    ("tanh", {"width": 0.1}, "0x1.3f50be80ff35cp-1", "-0x1.ff72ea01e51ccp-1", "0x1.6086627dd7e11p-6"),
    ("tanh", {"width": 0.1}, "0x1.a30519310728ep-1", "-0x1.e599e7679f194p-1", "0x1.012eb7ab62549p+0"),
]


@pytest.mark.parametrize("name,params,x,f,d", PINNED)
def test_pinned_values_bit_for_bit(name, params, x, f, d):
    spec = make_field(name, **params)
    # The same value alone and inside a longer array (SIMD loops treat a remainder
    # element differently from a full vector: neither may change the bits here).
    xs = np.full(37, float.fromhex(x))
    fv, dv = spec(xs)
    assert {v.hex() for v in fv} == {f} and {v.hex() for v in dv} == {d}
    f1, d1 = spec(float.fromhex(x))
    assert (float(f1).hex(), float(d1).hex()) == (f, d)


def test_pinned_power_is_products_from_the_left():
    # The p = 3 pins are exactly Python's float arithmetic (IEEE, no numpy) in the
    # documented order: f = 1.0 * ((r * r) * r) + 0.0, f' = (1.0 * 3) * (r * r).
    for name, params, x, f, d in PINNED:
        if name == "power" and params["p"] == 3:
            r = float.fromhex(x) - 1.0
            assert (1.0 * ((r * r) * r) + 0.0).hex() == f
            assert ((1.0 * 3) * (r * r)).hex() == d


def test_ipow_is_repeated_multiplication():
    r = np.random.default_rng(3).uniform(-3.0, 3.0, 2001)
    for p in range(9):
        expect = []
        for v in r.tolist():  # Python floats: IEEE products, left to right
            acc = 1.0 if p == 0 else v
            for _ in range(p - 1):
                acc = acc * v
            expect.append(acc)
        np.testing.assert_array_equal(_ipow(r, p), np.array(expect))


def test_libm_loop_matches_the_c_library_bit_for_bit():
    # Python's math module calls the C library once per value: the jitted loop must give
    # the same bits at every point (a vectorised or SIMD substitute would not).
    rng = np.random.default_rng(4)
    a = np.concatenate([rng.uniform(-40.0, 40.0, 5000), rng.normal(0.0, 1.0, 3001),
                        [0.0, -0.0, 1e-300, 700.0, -745.0, 20.0, -20.0]])
    for kind, fn in enumerate((math.sin, math.cos, math.exp, math.tanh)):
        got = _libm(kind, a)
        expect = np.array([fn(v) for v in a.tolist()])
        assert np.array_equal(got.view(np.int64), expect.view(np.int64)), fn.__name__


def test_libm_keeps_shape_and_rejects_an_unknown_function():
    a = np.linspace(-1.0, 1.0, 12).reshape(3, 4)
    assert _libm(0, a).shape == (3, 4) and _libm(0, 0.5).shape == ()
    with pytest.raises(ValueError, match="unknown function index"):
        _libm_loop(4, a.ravel(), np.empty(12))


# --------------------------------------------------------- exact derivatives
# (name, params, M3): M3 bounds |f'''| on [0, 2], the error term of the central difference.
DERIVATIVE_CASES = [
    ("power", {"p": 0}, 0.0),
    ("power", {"p": 1, "scale": -2.5}, 0.0),
    ("power", {"p": 2}, 0.0),
    ("power", {"p": 3, "c": 0.7, "scale": -2.5, "offset": 0.5}, 2.5 * 6),
    ("power", {"p": 6}, 120.0),                                   # 120 |x - 1|^3 <= 120
    ("poly", {"coeffs": [1.0, -2.0, 0.5, 3.0], "c": 0.25}, 18.0),  # 3! * 3
    ("sin", {"k": 3.0, "phase": 0.4, "scale": 2.0, "offset": 1.0}, 2.0 * 27),
    ("exp", {"k": 1.5, "c": 0.5}, 1.5 ** 3 * math.exp(1.5 * 1.5)),
    ("tanh", {"width": 0.1}, 2.0 / 0.1 ** 3),                      # max |tanh'''| = 2
    ("tanh", {"width": 0.5, "c": 0.8, "scale": 3.0}, 3.0 * 2.0 / 0.5 ** 3),
]
# Points i / 64 and a step 2^-17: both are exact binary fractions, so x +- h are exact and
# the two sides of the difference are equal (no first-order term from a rounded step).
X = np.arange(3, 126) / 64.0
H = 2.0 ** -17


@pytest.mark.parametrize("name,params,m3", DERIVATIVE_CASES)
def test_derivative_matches_central_difference(name, params, m3):
    spec = make_field(name, **params)
    f_plus, _ = spec(X + H)
    f_minus, _ = spec(X - H)
    _, d = spec(X)
    fd = (f_plus - f_minus) / (2 * H)
    # Truncation h^2/6 |f'''|; round-off: every f value here is at most 8 roundings
    # (p = 6: 5 products, scale and offset; a libm call is < 1 ulp), each <= eps/2 of the
    # largest magnitude F, so the difference carries <= 8 eps F and the quotient
    # 4 eps F / h; the computed f' itself carries <= 4 eps |f'|.
    F = max(np.abs(f_plus).max(), np.abs(f_minus).max())
    tol = m3 * H ** 2 / 6 + 4 * EPS * F / H + 4 * EPS * np.abs(d)
    assert np.all(np.abs(fd - d) <= tol)
    if np.abs(d).max() > 0:  # the check discriminates: a 1e-6 relative error is caught
        assert np.any(np.abs(fd - d * (1 + 1e-6)) > tol)


@pytest.mark.parametrize("name,params", [
    ("power", {"p": 1}), ("power", {"p": 3, "c": 0.7, "scale": -2.5, "offset": 0.5}),
    ("power", {"p": 6}), ("poly", {"coeffs": [1.0, -2.0, 0.5, 3.0], "c": 0.25}),
])
def test_derivative_matches_complex_step(name, params):
    # Im f(x + i h) / h = f'(x) + O(h^2) with no subtraction, so with h = 1e-20 only
    # rounding is left.  power and poly are products and sums, which take complex x
    # (sin, exp and tanh go through the real C library and do not).  Each of the n
    # products and sums rounds the imaginary part by <= eps/2 of its terms, so the
    # error is <= n eps D with D = sum_k k |c_k| |x - c|^(k-1) (the terms of f');
    # the real f' carries as much again: tolerance 2 n eps D.
    spec = make_field(name, **params)
    h = 1e-20
    f, _ = FIELDS[name].evaluate(X + 1j * h, **spec.params)
    _, d = spec(X)
    p = spec.params
    if name == "power":
        n = 2 * p["p"]
        D = abs(p["scale"]) * p["p"] * np.abs(X - p["c"]) ** (p["p"] - 1)
    else:
        n = 2 * len(p["coeffs"])
        D = sum(k * abs(ck) * np.abs(X - p["c"]) ** (k - 1)
                for k, ck in enumerate(p["coeffs"]) if k > 0)
    assert np.all(np.abs(f.imag / h - d) <= 2 * n * EPS * D)


def test_fields_return_float64_of_the_input_shape():
    x = np.linspace(0.0, 2.0, 12).reshape(3, 4)
    for name in (n for n, fld in FIELDS.items() if fld.dims == (1,)):  # nD: test_fields_nd.py
        f, d = make_field(name)(x)
        assert f.dtype == d.dtype == np.float64 and f.shape == d.shape == (3, 4)


# ------------------------------------------------------------- the manifest
def test_machine_info_records_instruction_sets_and_c_library():
    info = machine_info()
    new = ("cpu_flags", "numpy_simd_baseline", "numpy_simd_dispatch", "numpy_cpu_features",
           "libc", "numba_svml")
    old = ("sphconv_version", "git_commit", "git_dirty", "python", "numpy", "numba", "llvmlite",
           "pandas", "pyarrow", "cpu", "cores", "threads", "threading_layer", "host", "platform")
    assert set(old + new) <= set(info)
    if hasattr(os, "confstr") and platform.system() == "Linux":
        try:  # glibc's own answer, independent of platform.libc_ver's parsing
            gnu = os.confstr("CS_GNU_LIBC_VERSION")  # e.g. "glibc 2.36"
        except (ValueError, OSError):
            gnu = None
        if gnu:
            assert info["libc"] == gnu, (info["libc"], gnu)
    assert isinstance(info["numba_svml"], bool)
    assert info["numpy_simd_baseline"]  # numpy is always built for some baseline
    if platform.machine() == "x86_64" and info["cpu_flags"] is not None:
        flags = info["cpu_flags"].split()
        assert "sse2" in flags  # every x86-64 CPU has SSE2
        assert flags == sorted(flags) and not {"fpu", "vme", "smep"} & set(flags)
        with open("/proc/cpuinfo") as fh:  # every kept flag is one the CPU reports
            line = next(ln for ln in fh if ln.startswith("flags"))
        assert set(flags) <= set(line.split(":", 1)[1].split())
