"""Input checks of the API in one jitted pass each: no temporary arrays.

``sphconv.api`` validates positions, volumes and fields before every evaluation.  With
NumPy that is several whole-array temporaries (``isfinite``, ``diff``, comparisons) per
argument, about as long as a cheap method's routine at large N; these scans read each
array once and return the first offending index of each kind, from which the API builds
its message (so the message names the same first particle NumPy's checks would).
"""
from __future__ import annotations

import numpy as np

from sphconv._jit import jit

__all__ = ["scan_particles", "first_nonfinite", "flag_overflow", "flag_overflow_rows"]


@jit
def _scan_particles(x, vol):
    n = x.size
    bad_x = -1
    bad_v = -1
    bad_pos = -1
    bad_order = -1
    for i in range(n):
        xi = x[i]
        vi = vol[i]
        if bad_x < 0 and not np.isfinite(xi):
            bad_x = i
        if bad_v < 0 and not np.isfinite(vi):
            bad_v = i
        if bad_pos < 0 and not vi > 0.0:
            bad_pos = i
        if bad_order < 0 and i + 1 < n and not x[i + 1] > xi:
            bad_order = i
    return bad_x, bad_v, bad_pos, bad_order


def scan_particles(x: np.ndarray, vol: np.ndarray) -> tuple[int, int, int, int]:
    """First index (or -1) of a non-finite ``x``, a non-finite ``vol``, a ``vol`` that is
    not > 0, and an ``i`` with ``x[i + 1] <= x[i]`` (not strictly increasing), for
    float64 arrays of equal length."""
    return tuple(int(v) for v in _scan_particles(x, vol))


@jit
def _first_nonfinite(a):
    for i in range(a.size):
        if not np.isfinite(a[i]):
            return i
    return -1


def first_nonfinite(a: np.ndarray) -> int:
    """Index of the first non-finite value of the float64 array ``a`` (any shape, read
    in C order), or -1."""
    return int(_first_nonfinite(a.reshape(-1)))


@jit
def _flag_overflow(grad, flag, code):
    n = 0
    for i in range(grad.size):
        if flag[i] == 0 and not np.isfinite(grad[i]):
            flag[i] = code
            grad[i] = np.nan
            n += 1
    return n


def flag_overflow(grad: np.ndarray, flag: np.ndarray) -> int:
    """Flag ``FLAG_OVERFLOW`` (and set NaN) at every unflagged particle whose gradient is
    not finite; return how many.  A routine never divides by a zero it has not flagged,
    so what is left non-finite is a sum that overflowed (``sphconv.statuses``)."""
    from sphconv.statuses import FLAG_OVERFLOW

    return int(_flag_overflow(grad, flag, FLAG_OVERFLOW))


@jit
def _flag_overflow_rows(grad, flag, code):
    n = 0
    for i in range(grad.shape[0]):
        if flag[i] != 0:
            continue
        bad = False
        for e in range(grad.shape[1]):
            bad |= not np.isfinite(grad[i, e])
        if bad:
            flag[i] = code
            for e in range(grad.shape[1]):
                grad[i, e] = np.nan
            n += 1
    return n


def flag_overflow_rows(grad: np.ndarray, flag: np.ndarray) -> int:
    """``flag_overflow`` for a gradient with several values per particle (``grad`` of
    shape (n, k), one row per particle): a row with any non-finite value is flagged and
    set to NaN whole."""
    from sphconv.statuses import FLAG_OVERFLOW

    return int(_flag_overflow_rows(grad, flag, FLAG_OVERFLOW))
