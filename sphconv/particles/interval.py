"""The 1D layouts: particles on an interval [a, b] (the interval forms of the registry).

Contract
--------
Each builder ``build(a, b, n, dx, rng, **params) -> x`` returns float64 positions,
strictly increasing inside [a, b], for ``n = (b - a) / dx`` intervals; :data:`FORMS`
lists their :class:`sphconv.particles.registry.Layout` entries (``dims = (1,)``),
which the package registers.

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

Volumes (``make_particles``): ``volumes="uniform"`` gives V_j = dx (the paper's dx_j;
on nodes the sum is (N + 1) dx = b - a + dx); ``"voronoi"`` gives half-gaps clipped to
[a, b], which sum to b - a exactly.  The default is uniform on nodes and cells and
voronoi otherwise.  ``"shepard"`` gives ``1 / sum_j W_ij`` (the inverse number
density; needs ``h``).

:func:`interval_nodes` and :func:`interval_cells` are also the axes of the box
lattices (:mod:`sphconv.particles.box`, :mod:`sphconv.particles.stress`).
"""
from __future__ import annotations

import math

import numpy as np

from sphconv.particles.registry import Layout, LayoutParam, choice_check, real_check

__all__ = ["FORMS", "interval_nodes", "interval_cells", "GAP"]


def interval_nodes(a, b, n, dx, rng=None):
    """The nodes ``a + i dx``, ``i = 0..n``, the last one set to ``b`` exactly."""
    x = a + dx * np.arange(n + 1, dtype=np.float64)
    x[-1] = b  # a + N dx rounds, and may land just outside [a, b]
    return x


def interval_cells(a, b, n, dx, rng=None):
    """The cell centres ``a + (i + 1/2) dx``, ``i = 0..n - 1``."""
    return a + dx * (np.arange(n, dtype=np.float64) + 0.5)


def _jittered(a, b, n, dx, rng, jitter, base):
    x = interval_nodes(a, b, n, dx) if base == "nodes" else interval_cells(a, b, n, dx)
    shift = rng.uniform(-jitter, jitter, size=x.size) * dx
    if base == "nodes":
        shift[0] = shift[-1] = 0.0
    return x + shift


def _graded_limit(n, params):
    ratio = params["ratio"]
    if n * math.log(max(ratio, 1.0 / ratio)) > 700.0:
        raise ValueError(f"graded ratio {ratio!r} over {n} intervals spans ratio**N = "
                         f"e^{n * math.log(max(ratio, 1 / ratio)):.0f}, beyond float64; "
                         "use a ratio closer to 1 or fewer intervals")


def _graded(a, b, n, dx, rng, ratio):
    gaps = ratio ** np.arange(n, dtype=np.float64)
    edges = np.concatenate(([0.0], np.cumsum(gaps)))
    x = a + (b - a) * edges / edges[-1]
    x[-1] = b
    return x


def _pinched_limit(n, params):
    if n < 3:
        raise ValueError(f"a pinched layout needs at least 3 intervals; dx gives {n}")


def _pinched(a, b, n, dx, rng, gap):
    x = interval_nodes(a, b, n, dx)
    m = n // 2
    x[m] = x[m + 1] - gap * dx
    return x


def _random(a, b, n, dx, rng):
    return np.sort(rng.uniform(a, b, size=n + 1))


_JITTER = LayoutParam("jitter", 0.25, real_check("jitter", 0.0, 0.5, hi_open=True,
                                                  why=" so that order is kept"),
                      "largest shift of a particle, in units of dx", sweep=True)
_BASE = LayoutParam("base", "nodes", choice_check("jitter base", ("nodes", "cells")),
                    "the grid that is jittered: nodes (the two end nodes stay) or cells")
_RATIO = LayoutParam("ratio", 1.05, real_check("graded ratio", 0.0, lo_open=True),
                     "ratio of successive intervals")
#: The pinched gap, in units of dx (the box's pinched layout takes it too).
GAP = LayoutParam("gap", 1e-12, real_check("pinched gap", 0.0, 1.0, lo_open=True,
                                           hi_open=True, why=" (a fraction of dx)"),
                  "distance of the two pinched particles, in units of dx")

#: The interval forms, in registry order.
FORMS = (
    Layout("nodes", interval_nodes, "x_i = a + i dx, N + 1 particles", uniform_volumes=True),
    Layout("cells", interval_cells, "the N cell centres", uniform_volumes=True,
           count=lambda n, params: n),
    Layout("jittered", _jittered, "nodes or cells moved by U(-jitter, jitter) dx",
           (_JITTER, _BASE), seeded=True,
           count=lambda n, params: n + (params["base"] == "nodes")),
    Layout("graded", _graded, "intervals growing by a fixed ratio from a to b", (_RATIO,),
           limit=_graded_limit),
    Layout("random", _random, "N + 1 sorted uniform positions", seeded=True),
    Layout("pinched", _pinched, "nodes with two particles gap dx apart", (GAP,),
           limit=_pinched_limit),
)
