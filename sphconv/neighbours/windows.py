"""Neighbour windows on sorted 1D positions.

Contract
--------
For strictly increasing float64 ``x`` (shape ``(N,)``) and a support radius ``R > 0``,
the neighbours of particle i are all j with ``abs(x[i] - x[j]) < R`` (the particle
itself included).  On sorted positions they form the contiguous window
``lo[i] <= j < hi[i]`` (two int64 arrays of shape ``(N,)``, ``lo[i] <= i < hi[i]``);
``windows`` finds it with two pointers in O(N) time and O(N) memory, with no pair
list.  The comparison is done in the same floating-point arithmetic as the gradient
routines (``x[i] - x[j]``), so a particle at ``abs(r) == R`` is excluded in both.
"""
from __future__ import annotations

import numpy as np

from sphconv._jit import jit

__all__ = ["windows", "windows_and_pairs"]


@jit
def _windows(x, radius, lo, hi):
    """Fill ``lo`` and ``hi``; return the number of ordered pairs, sum of ``hi - lo``."""
    n = x.size
    left = 0
    right = 0
    pairs = 0
    for i in range(n):
        xi = x[i]
        while xi - x[left] >= radius:
            left += 1
        if right < i + 1:
            right = i + 1
        while right < n and abs(xi - x[right]) < radius:
            right += 1
        lo[i] = left
        hi[i] = right
        pairs += right - left
    return pairs


def windows(x: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Return int64 arrays ``(lo, hi)`` of the neighbour window of every particle."""
    return windows_and_pairs(x, radius)[:2]


def windows_and_pairs(x: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, int]:
    """``(lo, hi, n_pairs)``: the windows and the number of ordered pairs they hold
    (self pairs included), counted in the same pass."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    lo = np.empty(x.size, dtype=np.int64)
    hi = np.empty(x.size, dtype=np.int64)
    pairs = int(_windows(x, float(radius), lo, hi)) if x.size else 0
    return lo, hi, pairs
