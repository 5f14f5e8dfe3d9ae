"""Statistics of the slope fits: Student's t quantiles and a log-log least-squares fit.

scipy is not a dependency, so the t distribution is written here through the
regularised incomplete beta function (continued fraction, modified Lentz), accurate
to about 1e-12, which is far below what a 95% interval of a slope needs.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["CONFIDENCE", "t_quantile", "fit_loglog"]

#: Two-sided confidence of the slope intervals.
CONFIDENCE = 0.95


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 500):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-15:
            break
    return h


def _betainc(a: float, b: float, x: float) -> float:
    """Regularised incomplete beta function I_x(a, b)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
                     + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def _t_cdf(t: float, df: float) -> float:
    tail = 0.5 * _betainc(0.5 * df, 0.5, df / (df + t * t))
    return 1.0 - tail if t >= 0 else tail


@lru_cache(maxsize=256)
def t_quantile(p: float, df: float) -> float:
    """Quantile of Student's t distribution (e.g. p = 0.975 for a two-sided 95% interval).

    Bisection on the CDF, written through the regularised incomplete beta function;
    accurate to about 1e-12 (scipy is not a dependency).
    """
    if not (0.0 < p < 1.0) or not df > 0:
        raise ValueError(f"t_quantile needs 0 < p < 1 and df > 0; got p={p!r}, df={df!r}")
    if p < 0.5:
        return -t_quantile(1.0 - p, df)
    if p == 0.5:
        return 0.0
    hi = 1.0
    while _t_cdf(hi, df) < p:
        hi *= 2.0
    lo = 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-13 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


def fit_loglog(dx, value, confidence: float = CONFIDENCE) -> dict:
    """Least squares of log(value) on log(dx).

    Returns ``slope, intercept, stderr, ci_low, ci_high, n``; NaN where undefined
    (fewer than two points or a single dx; the interval needs three points).
    """
    x = np.log(np.asarray(dx, dtype=float))
    y = np.log(np.asarray(value, dtype=float))
    n = int(x.size)
    out = {"slope": math.nan, "intercept": math.nan, "stderr": math.nan,
           "ci_low": math.nan, "ci_high": math.nan, "n": n}
    if n < 2:
        return out
    xm, ym = x.mean(), y.mean()
    sxx = float(np.sum((x - xm) ** 2))
    if not sxx > 0:
        return out
    slope = float(np.sum((x - xm) * (y - ym)) / sxx)
    intercept = float(ym - slope * xm)
    out.update(slope=slope, intercept=intercept)
    if n >= 3:
        resid = y - (intercept + slope * x)
        stderr = math.sqrt(float(np.sum(resid ** 2)) / (n - 2) / sxx)
        half = t_quantile(0.5 + confidence / 2.0, n - 2) * stderr
        out.update(stderr=stderr, ci_low=slope - half, ci_high=slope + half)
    return out
