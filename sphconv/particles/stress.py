"""The stress layouts in d = 2 and 3 (issue 14, item 5): ``ball``, ``stretched`` and
``pinched``, their builders, exact counts, limits and the ball's own error classes.

The registry entries (and the contract every layout keeps: x float64 (N, d) inside the
closed box, volumes, order) are in :mod:`sphconv.particles.box` (registered in
:data:`sphconv.particles.LAYOUTS`), whose docstring
describes each layout; this module holds the arithmetic behind them.  ``n`` is the
tuple of per-axis interval counts ``(b_k - a_k) / dx``, ``a`` and ``b`` the box ends.

* ``ball``: the nodes ``a_k + i_k dx`` of the box inside the largest inscribed ball,
  decided exactly in index units: ``sum_k (2 i_k - n_k)^2 <= m^2`` with ``m = min_k
  n_k`` (centre ``n_k / 2``, radius ``m / 2`` intervals).  Every particle is a node of
  the ``nodes`` lattice.  Its boundary is the sphere (the box bounds nothing here).
* ``stretched``: axis 0 spaced dx, every other axis ``aspect dx``; axis ``k >= 1`` must
  hold a whole number ``n_k / aspect`` of its own spacing.
* ``pinched``: the nodes lattice plus twins ``gap dx`` from some nodes.
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from sphconv.limits import MAX_INTERVALS, MAX_PARTICLES
from sphconv.particles.interval import interval_nodes
from sphconv.particles.spacing import SpacingTooFine

__all__ = ["ball_count", "ball_limit", "ball", "ball_classify", "stretched_intervals",
           "stretched_limit", "stretched_count", "stretched", "stretched_volume", "twin_nodes",
           "pinched_count", "pinched_limit", "pinched"]


def _grid(coords) -> np.ndarray:
    """The tensor product of per-axis arrays, axis 0 fastest, as (N, d)."""
    grids = np.meshgrid(*coords, indexing="ij")
    return np.stack([g.ravel(order="F") for g in grids], axis=1)


def _positions(a, b, n, dx, idx) -> np.ndarray:
    """Node positions ``a_k + i_k dx`` of the (N, d) int indices ``idx`` (i_k = n_k gives
    b_k exactly, as :func:`sphconv.particles.interval.interval_nodes`)."""
    x = np.asarray(a, dtype=np.float64) + dx * idx.astype(np.float64)
    for k in range(idx.shape[1]):
        x[idx[:, k] == n[k], k] = b[k]
    return x


# ------------------------------------------------------------------ ball


def _isqrt(v: np.ndarray) -> np.ndarray:
    """floor(sqrt(v)) of int64 ``v`` in [0, 2^62], exactly (float sqrt, then corrected)."""
    r = np.floor(np.sqrt(v.astype(np.float64))).astype(np.int64)
    for _ in range(2):
        r -= (r * r > v).astype(np.int64)
        r += ((r + 1) * (r + 1) <= v).astype(np.int64)
    return r


def _ball_range(n_k: int, m: int) -> tuple[int, int]:
    """The indices i with |2 i - n_k| <= m: from ceil((n_k - m) / 2) to floor((n_k + m) / 2)."""
    return -((m - n_k) // 2), (n_k + m) // 2


def ball_count(n, params=None) -> int:
    """Nodes of the ball on the intervals ``n``, exactly: for every index of the axes
    >= 1 inside the ball, the indices of axis 0 form a run whose length follows from an
    integer square root (O(m^(d-1)) work, vectorised along axis 1)."""
    m, d = min(n), len(n)
    total = 0
    outer = [range(*_span(_ball_range(n[k], m))) for k in range(2, d)]
    lo1, hi1 = _ball_range(n[1], m)
    v1 = 2 * np.arange(lo1, hi1 + 1, dtype=np.int64) - n[1]
    for rest in itertools.product(*outer):
        s = sum((2 * i - n[k + 2]) ** 2 for k, i in enumerate(rest))
        left = m * m - s - v1 * v1
        u = _isqrt(np.maximum(left, 0))
        # values v_0 = 2 i_0 - n_0 (parity of n_0) with |v_0| <= u: 2 (u // 2) + 1 of them
        # when n_0 is even, 2 ((u + 1) // 2) when odd
        runs = 2 * (u // 2) + 1 if n[0] % 2 == 0 else 2 * ((u + 1) // 2)
        total += int(runs[left >= 0].sum())
    return total


def _span(r):
    return r[0], r[1] + 1


def ball_limit(n, params=None) -> None:
    """ValueError when fewer than 2 intervals lie on some axis (the ball would hold one
    node or none); SpacingTooFine when a lower bound of the count, the nodes of the
    cube inscribed in the ball (``floor(m / sqrt(d))^d``, exact integers), exceeds
    :data:`sphconv.limits.MAX_PARTICLES`: so that :func:`ball_count` is only asked for
    sizes that can be built."""
    m, d = min(n), len(n)
    if m < 2:
        raise ValueError(f"a ball layout needs at least 2 intervals on every axis; dx gives "
                         f"{' x '.join(map(str, n))}")
    bound = math.isqrt(m * m // d) ** d
    if bound > MAX_PARTICLES:
        raise SpacingTooFine(
            f"layout 'ball' on {' x '.join(map(str, n))} intervals has more than {bound:,} "
            f"particles, more than the {MAX_PARTICLES:,} allowed (sphconv.limits."
            "MAX_PARTICLES); choose a larger dx or a smaller box")


def ball(a, b, n, dx, rng):
    """The nodes inside the ball (the module docstring), axis 0 fastest."""
    m = min(n)
    ranges = [np.arange(lo, hi + 1, dtype=np.int64) for lo, hi in
              (_ball_range(k, m) for k in n)]
    idx = _grid(ranges)
    keep = ((2 * idx - np.asarray(n, dtype=np.int64)) ** 2).sum(axis=1) <= m * m
    return _positions(a, b, n, dx, idx[keep])


def ball_classify(x, lo, hi, radius) -> np.ndarray:
    """The ball's classes: 1 (face) where the distance to the sphere, ``R - |x - c|``
    with ``c = (lo + hi) / 2`` and ``R = min_k (hi_k - lo_k) / 2``, is below ``radius``,
    0 (interior) otherwise, as int8.  The box faces do not count: they bound no
    particle of the ball (they touch it in at most 2d points), and a sphere has no
    edges, so no particle is edge_corner."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    centre, r_ball = 0.5 * (lo + hi), 0.5 * float(np.min(hi - lo))
    dist = r_ball - np.sqrt(((np.asarray(x, dtype=np.float64) - centre) ** 2).sum(axis=1))
    return (~(dist >= radius)).astype(np.int8)


# ------------------------------------------------------------------ stretched


def stretched_intervals(n, aspect: float) -> tuple[int, ...]:
    """The per-axis interval counts of the stretched lattice: ``n_0`` on axis 0 (dx),
    ``n_k / aspect`` on the others (spacing ``aspect dx``), which must be a whole number
    >= 1 (within 1e-9 relative, as :func:`sphconv.particles.spacing.n_intervals`) and at most
    :data:`sphconv.limits.MAX_INTERVALS`; ValueError naming the axis otherwise."""
    out = [int(n[0])]
    for k in range(1, len(n)):
        ratio = n[k] / aspect
        m = int(round(ratio)) if math.isfinite(ratio) else 0
        if m < 1 or abs(ratio - m) > 1e-9 * max(1.0, ratio):
            raise ValueError(
                f"layout 'stretched' with aspect = {aspect!r}: axis {k} holds {n[k]} intervals "
                f"of dx, i.e. {ratio:.6g} of its own spacing aspect * dx; it must hold a whole "
                f"number >= 1: choose aspect = {n[k]} / j for a whole j, or a dx with "
                f"(b_{k} - a_{k}) / (aspect dx) whole")
        if m > MAX_INTERVALS:
            raise SpacingTooFine(f"layout 'stretched': axis {k} holds {m:,} intervals of "
                                 f"aspect * dx, more than the {MAX_INTERVALS:,} allowed")
        out.append(m)
    return tuple(out)


def stretched_limit(n, params) -> None:
    """:func:`stretched_intervals`' refusals, as a layout ``limit``."""
    stretched_intervals(n, params["aspect"])


def stretched_count(n, params) -> int:
    return math.prod(k + 1 for k in stretched_intervals(n, params["aspect"]))


def stretched_volume(dx: float, d: int, params) -> float:
    """The product of the spacings, ``dx (aspect dx)^(d - 1)``."""
    return dx * (params["aspect"] * dx) ** (d - 1)


def stretched(a, b, n, dx, rng, aspect):
    """Axis 0: ``a_0 + i dx``; axis k >= 1: ``a_k + j (aspect dx)``, ``j = 0..n_k /
    aspect`` (the last node of each axis set to b_k), axis 0 fastest."""
    m = stretched_intervals(n, aspect)
    step = [dx] + [aspect * dx] * (len(n) - 1)
    return _grid([interval_nodes(a[k], b[k], m[k], step[k], rng) for k in range(len(n))])


# ------------------------------------------------------------------ pinched

_TWIN_SETS = {"centre": ("centre",), "face": ("face",), "corner": ("corner",),
              "all": ("centre", "face", "corner")}


def twin_nodes(n, twins: str) -> list[tuple[int, ...]]:
    """The lattice indices of the nodes that get a twin: ``centre`` ``n_k // 2`` on every
    axis, ``face`` the middle of the face x_0 = a_0 (``i_0 = 0``, ``n_k // 2`` else),
    ``corner`` the corner a (all 0); ``all`` the three, in that order (distinct, since
    every axis holds >= 2 intervals)."""
    at = {"centre": tuple(k // 2 for k in n), "face": (0, *(k // 2 for k in n[1:])),
          "corner": (0,) * len(n)}
    return [at[w] for w in _TWIN_SETS[twins]]


def pinched_limit(n, params) -> None:
    if min(n) < 2:
        raise ValueError(f"a pinched layout needs at least 2 intervals on every axis; dx "
                         f"gives {' x '.join(map(str, n))}")


def pinched_count(n, params) -> int:
    return math.prod(k + 1 for k in n) + len(_TWIN_SETS[params["twins"]])


def pinched(a, b, n, dx, rng, gap, twins):
    """The nodes lattice (axis 0 fastest), then one twin per node of :func:`twin_nodes`
    at ``x + gap dx (1, ..., 1) / sqrt(d)``: inside the box, ``gap dx`` from its node
    to the rounding of the coordinates.  ValueError when a twin rounds onto its node
    (``gap dx`` below the float64 resolution there)."""
    d = len(n)
    x = _grid([interval_nodes(a[k], b[k], n[k], dx, rng) for k in range(d)])
    strides = np.cumprod([1] + [k + 1 for k in n[:-1]])
    rows = [int(np.dot(idx, strides)) for idx in twin_nodes(n, twins)]
    twin = x[rows] + gap * dx / math.sqrt(d)
    if np.any(np.all(twin == x[rows], axis=1)):
        raise ValueError(f"pinched: gap * dx = {gap * dx!r} is below the float64 resolution "
                         f"at the twinned node(s) {x[rows].tolist()}: the twins would "
                         "coincide; choose a larger gap or dx")
    return np.concatenate((x, twin))
