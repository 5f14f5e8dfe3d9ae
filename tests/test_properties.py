"""Property-based tests of the Python API on random particles (hypothesis)."""
import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

import sphconv
from sphconv.methods import METHODS

_METHODS = sorted(METHODS)


@st.composite
def problems(draw):
    n = draw(st.integers(min_value=1, max_value=40))
    gaps = np.array(draw(st.lists(st.floats(1e-6, 1.0), min_size=n, max_size=n)))
    x = np.cumsum(gaps) - gaps[0] + draw(st.floats(-5.0, 5.0))
    vol = np.array(draw(st.lists(st.floats(1e-3, 2.0), min_size=n, max_size=n)))
    h = draw(st.floats(1e-3, 5.0))
    degree = draw(st.integers(0, 3))
    coeffs = draw(st.lists(st.floats(-3.0, 3.0), min_size=degree + 1, max_size=degree + 1))
    kernel = draw(st.sampled_from(sorted(sphconv.KERNELS)))
    method = draw(st.sampled_from(_METHODS))
    return x, vol, h, np.array(coeffs), kernel, method


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_never_crashes_finite_or_flagged_and_reproduces_where_ok(prob):
    x, vol, h, coeffs, kernel, method = prob
    c = x.mean()
    f = np.polynomial.polynomial.polyval(x - c, coeffs)
    exact = np.polynomial.polynomial.polyval(x - c, np.polynomial.polynomial.polyder(coeffs))
    res = sphconv.gradient(method, x, vol, f, h, kernel=kernel)
    ok = res.flag == 0
    assert np.all(np.isfinite(res.grad[ok])), "an unflagged particle must be finite"
    assert np.all(np.isnan(res.grad[~ok])), "a flagged particle must be NaN"
    if len(coeffs) - 1 <= METHODS[method].degree and ok.any():
        # Round-off grows like cond * eps times the size of the sums f_j a_j / h; the
        # factor 1e3 covers the (p+1)^2 terms of the assembly and the Cholesky solve.
        scale = (np.abs(f).max() + np.abs(exact).max() * h + 1.0) / h
        cond = np.where(np.isnan(res.cond), 1.0, res.cond)[ok]
        tol = 1e3 * np.finfo(float).eps * cond * scale
        assert np.all(np.abs(res.grad[ok] - exact[ok]) <= tol), (method, kernel)
