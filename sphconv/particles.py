"""Particle layouts on an interval [a, b] and their volumes: a registry.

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

Adding a layout
---------------
A layout is one :class:`Layout` entry in :data:`LAYOUTS`: a function
``build(a, b, n, dx, rng, **params) -> x`` and the :class:`LayoutParam` of each of its
parameters (name, default, check, whether a list in a study file sweeps it).  That is
all: the study files accept the parameter names as scene keys (config.py), the cases
carry them in the ``layout_params`` column as canonical JSON (:meth:`Layout.params_json`),
and the analysis, claims and figures group by that column.  A parameter name shared by
two layouts is one scene key, so it must have the same default in both.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .util import did_you_mean, lookup

__all__ = ["LAYOUTS", "Layout", "LayoutParam", "get_layout", "make_particles",
           "voronoi_volumes", "n_intervals", "layout_param_defaults", "describe_layout_params"]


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


# ------------------------------------------------------------------ parameter checks


def _real(what: str, lo: float, hi: float | None = None, *, lo_open: bool = False,
          hi_open: bool = False, why: str = "") -> Callable[[object], float]:
    """A check: a finite number in the interval from ``lo`` to ``hi`` (None: unbounded),
    returned as a float; ValueError naming ``what`` and the interval otherwise."""
    if hi is None and lo == 0 and lo_open:
        allowed = "a positive finite number"
    else:
        allowed = (f"in {'(' if lo_open else '['}{lo:g}, "
                   f"{'inf)' if hi is None else f'{hi:g}' + (')' if hi_open else ']')}")

    def check(v) -> float:
        ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
        if ok:
            v = float(v)
            ok = (math.isfinite(v) and (v > lo if lo_open else v >= lo)
                  and (hi is None or (v < hi if hi_open else v <= hi)))
        if not ok:
            raise ValueError(f"{what} must be {allowed}{why}; got {v!r}")
        return v

    return check


def _one_of(what: str, allowed: tuple[str, ...]) -> Callable[[object], str]:
    """A check: one of the strings ``allowed``; ValueError naming ``what`` otherwise."""
    def check(v) -> str:
        if not isinstance(v, str) or v not in allowed:
            raise ValueError(f"{what} must be one of {', '.join(map(repr, allowed))}; got "
                             f"{v!r}{did_you_mean(v, allowed)}")
        return str(v)

    return check


@dataclass(frozen=True)
class LayoutParam:
    """One parameter of a layout.

    ``check(value)`` returns the value normalised (numbers as float) or raises
    ValueError saying what is allowed; ``sweep``: a list given in a study file runs
    one set of cases per value (e.g. ``jitter = [0.1, 0.25]``), otherwise a single
    value is required.
    """

    name: str
    default: object
    check: Callable[[object], object]
    doc: str
    sweep: bool = False


@dataclass(frozen=True)
class Layout:
    """A registry entry: how to build the positions and what the layout takes.

    ``build(a, b, n, dx, rng, **params) -> x`` gets every declared parameter, checked;
    ``count(n, params)`` is the number of particles for ``n`` intervals; ``seeded``:
    the positions depend on the seed (a study runs every seed only for these);
    ``uniform_volumes``: the default volumes are ``dx`` rather than Voronoi half-gaps.
    """

    name: str
    build: Callable[..., np.ndarray]
    doc: str
    params: tuple[LayoutParam, ...] = ()
    seeded: bool = False
    uniform_volumes: bool = False
    count: Callable[[int, dict], int] = field(default=lambda n, params: n + 1)

    def check_params(self, params: dict) -> dict:
        """Every declared parameter, checked, in declaration order; a missing one takes
        its default, an undeclared one is a ValueError."""
        names = [p.name for p in self.params]
        for k in params:
            if k not in names:
                raise ValueError(f"layout {self.name!r} takes no parameter {k!r}"
                                 f"{did_you_mean(k, names)}; it takes: "
                                 f"{', '.join(names) or 'none'}")
        return {p.name: p.check(params.get(p.name, p.default)) for p in self.params}

    def params_json(self, **params) -> str:
        """The ``layout_params`` column: the checked parameters as JSON with sorted keys
        (``'{}'`` for a layout without parameters); the same set gives the same text."""
        return json.dumps(self.check_params(params), sort_keys=True)


# ------------------------------------------------------------------ the layouts


def _nodes(a, b, n, dx, rng):
    x = a + dx * np.arange(n + 1, dtype=np.float64)
    x[-1] = b  # a + N dx rounds, and may land just outside [a, b]
    return x


def _cells(a, b, n, dx, rng):
    return a + dx * (np.arange(n, dtype=np.float64) + 0.5)


def _jittered(a, b, n, dx, rng, jitter, base):
    x = _nodes(a, b, n, dx, rng) if base == "nodes" else _cells(a, b, n, dx, rng)
    shift = rng.uniform(-jitter, jitter, size=x.size) * dx
    if base == "nodes":
        shift[0] = shift[-1] = 0.0
    return x + shift


def _graded(a, b, n, dx, rng, ratio):
    if n * math.log(max(ratio, 1.0 / ratio)) > 700.0:
        raise ValueError(f"graded ratio {ratio!r} over {n} intervals spans ratio**N = "
                         f"e^{n * math.log(max(ratio, 1 / ratio)):.0f}, beyond float64; "
                         "use a ratio closer to 1 or fewer intervals")
    gaps = ratio ** np.arange(n, dtype=np.float64)
    edges = np.concatenate(([0.0], np.cumsum(gaps)))
    x = a + (b - a) * edges / edges[-1]
    x[-1] = b
    return x


def _pinched(a, b, n, dx, rng, gap):
    if n < 3:
        raise ValueError("a pinched layout needs at least 3 intervals")
    x = _nodes(a, b, n, dx, rng)
    m = n // 2
    x[m] = x[m + 1] - gap * dx
    return x


def _random(a, b, n, dx, rng):
    return np.sort(rng.uniform(a, b, size=n + 1))


_JITTER = LayoutParam("jitter", 0.25, _real("jitter", 0.0, 0.5, hi_open=True,
                                              why=" so that order is kept"),
                      "largest shift of a particle, in units of dx", sweep=True)
_BASE = LayoutParam("base", "nodes", _one_of("jitter base", ("nodes", "cells")),
                    "the grid that is jittered: nodes (the two end nodes stay) or cells")
_RATIO = LayoutParam("ratio", 1.05, _real("graded ratio", 0.0, lo_open=True),
                     "ratio of successive intervals")
_GAP = LayoutParam("gap", 1e-12, _real("pinched gap", 0.0, 1.0, lo_open=True, hi_open=True,
                                       why=" (a fraction of dx)"),
                   "distance of the two pinched particles, in units of dx")

LAYOUTS: dict[str, Layout] = {lay.name: lay for lay in (
    Layout("nodes", _nodes, "x_i = a + i dx, N + 1 particles", uniform_volumes=True),
    Layout("cells", _cells, "the N cell centres", uniform_volumes=True,
           count=lambda n, params: n),
    Layout("jittered", _jittered, "nodes or cells moved by U(-jitter, jitter) dx",
           (_JITTER, _BASE), seeded=True,
           count=lambda n, params: n + (params["base"] == "nodes")),
    Layout("graded", _graded, "intervals growing by a fixed ratio from a to b", (_RATIO,)),
    Layout("random", _random, "N + 1 sorted uniform positions", seeded=True),
    Layout("pinched", _pinched, "nodes with two particles gap dx apart", (_GAP,)),
)}


def get_layout(name: str) -> Layout:
    """The registry entry of ``name``; ValueError naming the layouts otherwise."""
    return lookup(LAYOUTS, name, "layout")


def layout_param_defaults() -> dict:
    """Every parameter name of every layout with its default, in registry order: the
    scene keys of a study file.  Raises if two layouts give one name two defaults."""
    out: dict = {}
    for lay in LAYOUTS.values():
        for p in lay.params:
            if p.name in out and out[p.name] != p.default:
                raise ValueError(f"layout parameter {p.name!r} has two defaults "
                                 f"({out[p.name]!r} and {p.default!r})")
            out.setdefault(p.name, p.default)
    return out


def describe_layout_params(text: str) -> str:
    """A ``layout_params`` value for a label: ``'{"base": "nodes", "jitter": 0.1}'`` ->
    ``"base=nodes, jitter=0.1"`` (``""`` for ``'{}'``)."""
    params = json.loads(text)
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                     for k, v in params.items())


def voronoi_volumes(x: np.ndarray, a: float, b: float) -> np.ndarray:
    """Half-gap (Voronoi) volumes of sorted x, the end cells clipped to [a, b]."""
    mid = 0.5 * (x[1:] + x[:-1])
    edges = np.concatenate(([a], mid, [b]))
    return np.diff(edges)


def make_particles(layout: str, a: float, b: float, dx: float, *, seed: int = 0,
                   volumes: str | None = None, **params) -> tuple[np.ndarray, np.ndarray]:
    """Build particle positions and volumes (see the module docstring).

    Parameters
    ----------
    layout : str
        A name in :data:`LAYOUTS`.
    a, b : float
        The domain, ``a < b``.
    dx : float
        Spacing; ``(b - a) / dx`` must be a whole number N.
    seed : int, optional
        Seed of the random layouts (ignored by the others).
    volumes : {"uniform", "voronoi"}, optional
        Default: uniform on nodes and cells, voronoi otherwise.
    **params
        The layout's parameters (e.g. ``jitter=0.3``, ``ratio=1.1``); missing ones take
        their defaults, unknown ones raise.

    Returns
    -------
    x, volume : ndarray of float64, shape (n,)
        Positions, strictly increasing inside [a, b], and positive volumes.
    """
    entry = get_layout(layout)
    for name, v in (("a", a), ("b", b), ("dx", dx)):
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite; got {v!r}")
    if not b > a:
        raise ValueError(f"the domain [{a!r}, {b!r}] is empty or reversed; need a < b")
    if not dx > 0:
        raise ValueError(f"dx must be positive; got {dx!r}")
    if dx > b - a:
        raise ValueError(f"dx = {dx!r} is larger than the domain length {b - a!r}")
    checked = entry.check_params(params)
    n = n_intervals(a, b, dx)
    rng = np.random.default_rng(seed)
    x = np.ascontiguousarray(entry.build(a, b, n, dx, rng, **checked), dtype=np.float64)
    if np.any(np.diff(x) <= 0):
        raise ValueError(f"layout {layout!r} produced coincident or unsorted particles")
    if volumes is None:
        volumes = "uniform" if entry.uniform_volumes else "voronoi"
    if volumes == "uniform":
        vol = np.full(x.size, float(dx))
    elif volumes == "voronoi":
        vol = voronoi_volumes(x, a, b)
    else:
        raise ValueError(f"volumes must be 'uniform' or 'voronoi'; got {volumes!r}")
    return x, vol
