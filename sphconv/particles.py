"""Particle layouts on an interval [a, b] and their volumes.

Contract
--------
``make_particles(layout, a, b, dx, ...)`` returns ``(x, volume)``: float64 arrays,
``x`` strictly increasing inside [a, b], ``volume > 0``.

* ``nodes``     x_i = a + i dx, i = 0..N with N = (b - a) / dx (must be a whole number).
* ``cells``     the N cell centres a + (i + 1/2) dx.
* ``jittered``  nodes (or cells, ``base="cells"``) each moved by U(-j, j) dx with
                ``jitter = j`` in [0, 0.5), seeded; order is kept; the two end nodes stay
                on a and b.
* ``graded``    N intervals growing geometrically by ``ratio`` from a to b (mean
                spacing dx).
* ``random``    N + 1 sorted uniform positions in [a, b], seeded.
* ``pinched``   nodes with the middle node moved to ``gap * dx`` from its right
                neighbour: two particles almost coincident (stress test).

Volumes: ``volumes="uniform"`` gives V_j = dx (the paper's dx_j; on nodes the sum is
(N + 1) dx = b - a + dx); ``"voronoi"`` gives half-gaps clipped to [a, b], which sum
to b - a exactly.  The default is uniform on nodes and cells and voronoi otherwise.
To add a layout, write a function ``(a, b, n, dx, rng, **params) -> x`` and add it
to ``LAYOUTS``.
"""
from __future__ import annotations

import math

import numpy as np

from .util import did_you_mean

__all__ = ["LAYOUTS", "make_particles", "voronoi_volumes", "n_intervals"]


def n_intervals(a: float, b: float, dx: float) -> int:
    """Number of intervals N = (b - a) / dx; it must be a whole number."""
    ratio = (b - a) / dx
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ValueError(
            f"dx = {dx!r} does not divide the domain [{a!r}, {b!r}] into a whole number "
            f"of intervals ((b - a) / dx = {ratio!r}); choose dx = (b - a) / N"
        )
    return n


def _nodes(a, b, n, dx, rng):
    x = a + dx * np.arange(n + 1, dtype=np.float64)
    x[-1] = b  # a + N dx rounds, and may land just outside [a, b]
    return x


def _cells(a, b, n, dx, rng):
    return a + dx * (np.arange(n, dtype=np.float64) + 0.5)


def _jittered(a, b, n, dx, rng, jitter=0.25, base="nodes"):
    if not 0.0 <= jitter < 0.5:
        raise ValueError(f"jitter must be in [0, 0.5) so that order is kept; got {jitter!r}")
    if base not in ("nodes", "cells"):
        raise ValueError(f"jitter base must be 'nodes' or 'cells'; got {base!r}")
    x = _nodes(a, b, n, dx, rng) if base == "nodes" else _cells(a, b, n, dx, rng)
    shift = rng.uniform(-jitter, jitter, size=x.size) * dx
    if base == "nodes":
        shift[0] = shift[-1] = 0.0
    return x + shift


def _graded(a, b, n, dx, rng, ratio=1.05):
    if not (ratio > 0.0 and math.isfinite(ratio)):
        raise ValueError(f"graded ratio must be a positive number; got {ratio!r}")
    if n * math.log(max(ratio, 1.0 / ratio)) > 700.0:
        raise ValueError(f"graded ratio {ratio!r} over {n} intervals spans ratio**N = "
                         f"e^{n * math.log(max(ratio, 1 / ratio)):.0f}, beyond float64; "
                         "use a ratio closer to 1 or fewer intervals")
    gaps = ratio ** np.arange(n, dtype=np.float64)
    edges = np.concatenate(([0.0], np.cumsum(gaps)))
    x = a + (b - a) * edges / edges[-1]
    x[-1] = b
    return x


def _pinched(a, b, n, dx, rng, gap=1e-12):
    if not 0.0 < gap < 1.0:
        raise ValueError(f"pinched gap must be in (0, 1) (a fraction of dx); got {gap!r}")
    if n < 3:
        raise ValueError("a pinched layout needs at least 3 intervals")
    x = _nodes(a, b, n, dx, rng)
    m = n // 2
    x[m] = x[m + 1] - gap * dx
    return x


def _random(a, b, n, dx, rng):
    return np.sort(rng.uniform(a, b, size=n + 1))


LAYOUTS = {
    "nodes": _nodes,
    "cells": _cells,
    "jittered": _jittered,
    "graded": _graded,
    "random": _random,
    "pinched": _pinched,
}
UNIFORM_LAYOUTS = ("nodes", "cells")


def voronoi_volumes(x: np.ndarray, a: float, b: float) -> np.ndarray:
    """Half-gap (Voronoi) volumes of sorted x, the end cells clipped to [a, b]."""
    mid = 0.5 * (x[1:] + x[:-1])
    edges = np.concatenate(([a], mid, [b]))
    return np.diff(edges)


def make_particles(layout: str, a: float, b: float, dx: float, *, seed: int = 0,
                   volumes: str | None = None, **params) -> tuple[np.ndarray, np.ndarray]:
    """Build particle positions and volumes (see the module docstring)."""
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}{did_you_mean(layout, LAYOUTS)}; "
                         f"allowed: {', '.join(LAYOUTS)}")
    for name, v in (("a", a), ("b", b), ("dx", dx)):
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite; got {v!r}")
    if not b > a:
        raise ValueError(f"the domain [{a!r}, {b!r}] is empty or reversed; need a < b")
    if not dx > 0:
        raise ValueError(f"dx must be positive; got {dx!r}")
    if dx > b - a:
        raise ValueError(f"dx = {dx!r} is larger than the domain length {b - a!r}")
    n = n_intervals(a, b, dx)
    rng = np.random.default_rng(seed)
    x = np.ascontiguousarray(LAYOUTS[layout](a, b, n, dx, rng, **params), dtype=np.float64)
    if np.any(np.diff(x) <= 0):
        raise ValueError(f"layout {layout!r} produced coincident or unsorted particles")
    if volumes is None:
        volumes = "uniform" if layout in UNIFORM_LAYOUTS else "voronoi"
    if volumes == "uniform":
        vol = np.full(x.size, float(dx))
    elif volumes == "voronoi":
        vol = voronoi_volumes(x, a, b)
    else:
        raise ValueError(f"volumes must be 'uniform' or 'voronoi'; got {volumes!r}")
    return x, vol
