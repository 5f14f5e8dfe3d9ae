"""The domain and its spacing: the checks every layout shares, before anything is built.

Contract
--------
* :func:`check_dim`: the dimension, a whole number in :data:`DIMS`.
* :func:`box`: the box ``(a, b)`` as two tuples of ``dim`` floats.
* :func:`n_intervals`: the whole number of intervals of ``dx`` on the interval ``[a,
  b]`` (``dim=1``: an int) or on every axis of a box (``dim`` 2 or 3: a tuple).
* :class:`SpacingTooFine`: the ValueError of a spacing too fine for its domain.

Every failure is a ValueError naming the argument and what is allowed.
"""
from __future__ import annotations

import math

import numpy as np

from sphconv.limits import MAX_INTERVALS
from sphconv.values import is_real, is_whole

__all__ = ["DIMS", "SpacingTooFine", "finite_real", "check_dim", "box", "n_intervals"]

#: The dimensions sphconv builds particles in.
DIMS = (1, 2, 3)
#: The types a real number may have (a bool is refused separately).


class SpacingTooFine(ValueError):
    """A spacing too fine for its domain: zero, below the float64 resolution at the
    domain's ends, or more than :data:`sphconv.limits.MAX_INTERVALS` intervals (or, for a
    layout, more than :data:`sphconv.limits.MAX_PARTICLES` particles)."""


def finite_real(name: str, v) -> float:
    """``v`` as a float if it is a finite real number (not a bool); ValueError naming
    ``name`` otherwise."""
    if not is_real(v):
        raise ValueError(f"{name} must be a real number; got {v!r}")
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite; got {v!r}")
    return float(v)


def check_dim(dim) -> int:
    """``dim`` as an int if it is a whole number in :data:`DIMS` (not a bool);
    ValueError naming ``dim`` and the allowed values otherwise."""
    if not is_whole(dim) or int(dim) not in DIMS:
        raise ValueError(f"dim must be one of {', '.join(map(str, DIMS))}; got {dim!r}")
    return int(dim)


def box(a, b, dim: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The box ``(a, b)`` as two tuples of ``dim`` floats: a number is the same end on
    every axis, a sequence gives one per axis.  ValueError naming ``a``/``b`` (or
    ``a[k]``/``b[k]``) for anything but finite real numbers of the right count, and for
    an axis with ``a_k >= b_k``."""
    def axes(name, v):
        if isinstance(v, (str, bytes)) or np.ndim(v) == 0:
            return (finite_real(name, v),) * dim
        items = list(v)
        if np.ndim(v) != 1 or len(items) != dim:
            raise ValueError(f"{name} must be a number or a sequence of {dim} numbers (one "
                             f"per axis, dim={dim}); got {v!r}")
        return tuple(finite_real(f"{name}[{k}]", c) for k, c in enumerate(items))

    lo, hi = axes("a", a), axes("b", b)
    for k in range(dim):
        if not hi[k] > lo[k]:
            raise ValueError(f"the box is empty or reversed on axis {k}: a[{k}] = {lo[k]!r}, "
                             f"b[{k}] = {hi[k]!r}; need a[{k}] < b[{k}]")
    return lo, hi


def n_intervals(a, b, dx, dim: int = 1):
    """Number of intervals of ``dx``: N = (b - a) / dx, which must be a whole number.

    ``dim=1``: ``a`` and ``b`` numbers, returns the int N.  ``dim`` 2 or 3: ``a`` and
    ``b`` tuples of ``dim`` floats (the box, from :func:`box`), returns the tuple of the
    axes' counts; an axis's error is prefixed with the axis (a :class:`SpacingTooFine`
    stays one).

    Checked arithmetically, before anything is built, on every axis: ``a``, ``b`` and
    ``dx`` finite real numbers, ``a < b`` with ``b - a`` finite, ``0 < dx <= b - a``, N
    at most :data:`sphconv.limits.MAX_INTERVALS`, ``dx`` at least two float64 spacings
    (ulp) of the larger end (or particles would coincide), and ``(b - a) / dx`` within
    1e-9 (relative) of a whole number.

    Raises
    ------
    SpacingTooFine
        A ValueError: dx is 0, below the resolution, or gives too many intervals.
    ValueError
        Naming the argument for every other failure above, or ``dim`` not in
        :data:`DIMS`, or a box whose ends do not hold ``dim`` items.
    """
    if check_dim(dim) == 1:
        return _interval_count(a, b, dx)
    if len(a) != dim or len(b) != dim:
        raise ValueError(f"a box in dim {dim} needs {dim} ends per side; got a = {a!r}, "
                         f"b = {b!r}")
    out = []
    for k, (lo, hi) in enumerate(zip(a, b)):
        try:
            out.append(_interval_count(lo, hi, dx))
        except ValueError as e:
            raise type(e)(f"axis {k} ([{lo!r}, {hi!r}]): {e}") from None
    return tuple(out)


def _interval_count(a, b, dx) -> int:
    """:func:`n_intervals` of one interval."""
    a, b, dx = finite_real("a", a), finite_real("b", b), finite_real("dx", dx)
    if not b > a:
        raise ValueError(f"the domain [{a!r}, {b!r}] is empty or reversed; need a < b")
    length = b - a
    if not math.isfinite(length):
        raise ValueError(f"the domain length b - a = {b!r} - {a!r} overflows float64; "
                         "choose ends closer together")
    if dx < 0:
        raise ValueError(f"dx must be positive; got {dx!r}")
    if dx == 0:
        raise SpacingTooFine(f"dx must be positive; got {dx!r}")
    if dx > length:
        raise ValueError(f"dx = {dx!r} is larger than the domain length {length!r}")
    ratio = length / dx
    if not ratio <= MAX_INTERVALS:  # also inf, when length / dx overflows
        raise SpacingTooFine(f"dx = {dx!r} gives (b - a) / dx = {ratio:.4g} intervals, more "
                             f"than the {MAX_INTERVALS:,} allowed (sphconv.limits."
                             "MAX_INTERVALS); choose a larger dx")
    ulp = math.ulp(max(abs(a), abs(b)))
    if dx < 2 * ulp:
        raise SpacingTooFine(f"dx = {dx!r} is below the float64 resolution at the domain's "
                             f"ends (2 ulp = {2 * ulp!r}): the particles would coincide")
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ValueError(
            f"dx = {dx!r} does not divide the domain [{a!r}, {b!r}] into a whole number "
            f"of intervals ((b - a) / dx = {ratio!r}); choose dx = (b - a) / N"
        )
    return n
