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
``"shepard"`` gives ``1 / sum_j W_ij`` (the inverse number density; needs ``h``).

Particles in a box in 2D and 3D (``dim=2`` or ``3``) have a registry of their own:
:mod:`sphconv.particles.box`.

Adding a layout
---------------
A layout is one :class:`Layout` entry in :data:`LAYOUTS`: a function
``build(a, b, n, dx, rng, **params) -> x``, the :class:`LayoutParam` of each of its
parameters (name, default, check, whether a list in a study file sweeps it) and, if
some ``n`` or parameters cannot be built (an overflow, too few intervals), a ``limit``
that says so arithmetically, which the study reader calls before anything is built.
That is all: the study files accept the parameter names as scene keys (config.py), the cases
carry them in the ``layout_params`` column as canonical JSON (:meth:`Layout.params_json`),
and the analysis, claims and figures group by that column.  A parameter name shared by
two layouts is one scene key, so it must have the same default in both.
"""
from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from sphconv.limits import MAX_INTERVALS
from sphconv.util import did_you_mean, lookup
from sphconv.values import is_real, is_whole

__all__ = ["LAYOUTS", "Layout", "LayoutParam", "get_layout", "make_particles",
           "voronoi_volumes", "n_intervals", "SpacingTooFine", "layout_param_defaults",
           "describe_layout_params"]


class SpacingTooFine(ValueError):
    """A spacing too fine for its domain: zero, below the float64 resolution at the
    domain's ends, or more than :data:`sphconv.limits.MAX_INTERVALS` intervals."""


def _finite(name: str, v) -> float:
    """``v`` as a float if it is a finite real number (not a bool); ValueError naming
    ``name`` otherwise."""
    if not is_real(v):
        raise ValueError(f"{name} must be a real number; got {v!r}")
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite; got {v!r}")
    return float(v)


def n_intervals(a: float, b: float, dx: float) -> int:
    """Number of intervals N = (b - a) / dx; it must be a whole number.

    Checked arithmetically, before anything is built: ``a``, ``b`` and ``dx`` finite
    real numbers, ``a < b`` with ``b - a`` finite, ``0 < dx <= b - a``, N at most
    :data:`sphconv.limits.MAX_INTERVALS`, ``dx`` at least two float64 spacings (ulp)
    of the larger end (or particles would coincide), and ``(b - a) / dx`` within 1e-9
    (relative) of a whole number.

    Raises
    ------
    SpacingTooFine
        A ValueError: dx is 0, below the resolution, or gives too many intervals.
    ValueError
        Naming the argument for every other failure above.
    """
    a, b, dx = _finite("a", a), _finite("b", b), _finite("dx", dx)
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
        ok = is_real(v)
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

    ``build(a, b, n, dx, rng, **params) -> x`` gets every declared parameter, checked
    (the entry wraps the function given, so that a call with an undeclared or bad
    parameter, or ``n`` beyond ``limit``, is a ValueError naming it and the layout);
    ``count(n, params)`` is the number of particles for ``n`` intervals; ``seeded``:
    the positions depend on the seed (a study runs every seed only for these);
    ``uniform_volumes``: the default volumes are ``dx`` rather than Voronoi half-gaps;
    ``limit(n, params)`` raises ValueError when the layout cannot be built on ``n``
    intervals with ``params`` (checked arithmetically, before anything is built: the
    study reader calls it for every dx of a scene through :meth:`check_size`).
    """

    name: str
    build: Callable[..., np.ndarray]
    doc: str
    params: tuple[LayoutParam, ...] = ()
    seeded: bool = False
    uniform_volumes: bool = False
    count: Callable[[int, dict], int] = field(default=lambda n, params: n + 1)
    limit: Callable[[int, dict], None] | None = None

    def __post_init__(self):
        raw = self.build

        @functools.wraps(raw)
        def build(a, b, n, dx, rng, **params):
            checked = self.check_params(params)
            self.check_size(n, checked)
            return raw(a, b, n, dx, rng, **checked)

        object.__setattr__(self, "build", build)

    def check_size(self, n: int, params: dict) -> None:
        """ValueError when this layout cannot be built on ``n`` intervals with the checked
        ``params`` (see ``limit``); nothing otherwise."""
        if self.limit is not None:
            self.limit(n, params)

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

    def classify(self, x, lo, hi, radius) -> np.ndarray:
        """The error class of every particle (NOTES-nd.md, "Errors"): how many faces of
        the box its support ball of ``radius`` crosses, capped at 2 (0 interior, 1 face,
        2 edge_corner), as int8 of length N.  A face is crossed when the distance to it
        is below ``radius``; ``x - lo >= radius`` (a ball that touches a face) is not.

        ``x`` (N,) with ``lo``, ``hi`` the two ends (floats), or (N, d) with ``lo``,
        ``hi`` one end per axis; in 1D, class 0 is exactly ``(x - lo >= radius) & (hi -
        x >= radius)``.  This is the box rule; a layout with another boundary overrides it.
        """
        x = np.asarray(x, dtype=np.float64)
        pts = x[:, None] if x.ndim == 1 else x
        lo = np.atleast_1d(np.asarray(lo, dtype=np.float64))
        hi = np.atleast_1d(np.asarray(hi, dtype=np.float64))
        faces = ((~(pts - lo >= radius)).sum(axis=1, dtype=np.int64)
                 + (~(hi - pts >= radius)).sum(axis=1, dtype=np.int64))
        return np.minimum(faces, 2).astype(np.int8)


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
    Layout("graded", _graded, "intervals growing by a fixed ratio from a to b", (_RATIO,),
           limit=_graded_limit),
    Layout("random", _random, "N + 1 sorted uniform positions", seeded=True),
    Layout("pinched", _pinched, "nodes with two particles gap dx apart", (_GAP,),
           limit=_pinched_limit),
)}


def get_layout(name: str) -> Layout:
    """The registry entry of ``name``; ValueError naming the layouts otherwise."""
    return lookup(LAYOUTS, name, "layout")


def layout_param_defaults(*registries) -> dict:
    """Every parameter name of every layout of ``registries`` (default: :data:`LAYOUTS`)
    with its default, in registry order: the scene keys of a study file.  Raises if two
    layouts give one name two defaults."""
    out: dict = {}
    for lay in (lay for reg in (registries or (LAYOUTS,)) for lay in reg.values()):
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


def voronoi_volumes(x, a: float, b: float) -> np.ndarray:
    """Half-gap (Voronoi) volumes of sorted positions, the end cells clipped to [a, b].

    Parameters
    ----------
    x : array_like of real numbers, shape (n,)
        Positions, finite, non-decreasing and inside [a, b], n >= 1.
    a, b : float
        The domain, finite, ``a < b``.

    Returns
    -------
    ndarray of float64, shape (n,)
        The volumes; they sum to ``b - a``.

    Raises
    ------
    ValueError
        Naming the argument and what is allowed.
    """
    a, b = _finite("a", a), _finite("b", b)
    if not b > a:
        raise ValueError(f"the domain [{a!r}, {b!r}] is empty or reversed; need a < b")
    arr = np.asarray(x)
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"x must be an array of real numbers; got dtype {arr.dtype}")
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"x must be a non-empty 1D array; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("x must be finite")
    if np.any(np.diff(arr) < 0) or arr[0] < a or arr[-1] > b:
        raise ValueError(f"x must be sorted and inside [a, b] = [{a!r}, {b!r}]")
    return _voronoi(arr, a, b)


def _voronoi(x, a, b):
    mid = 0.5 * (x[1:] + x[:-1])
    edges = np.concatenate(([a], mid, [b]))
    return np.diff(edges)


def make_particles(layout: str, a: float, b: float, dx: float, *, dim: int = 1, seed: int = 0,
                   volumes: str | None = None, h: float | None = None,
                   kernel: str = "cubic_spline", kappa: float | None = None,
                   **params) -> tuple[np.ndarray, np.ndarray]:
    """Build particle positions and volumes (see the module docstring).

    ``dim`` in (2, 3) builds particles in a box instead, with ``a`` and ``b`` numbers or
    one per axis, ``x`` of shape (N, dim), the layouts of
    :data:`sphconv.particles.box.LAYOUTS_ND` and volumes uniform or shepard: see
    :mod:`sphconv.particles.box`.  What follows is ``dim=1``.

    Parameters
    ----------
    layout : str
        A name in :data:`LAYOUTS`.
    a, b : float
        The domain, finite, ``a < b`` (``b - a`` finite).
    dx : float
        Spacing; ``(b - a) / dx`` must be a whole number N, at most
        :data:`sphconv.limits.MAX_INTERVALS` (see :func:`n_intervals`).
    seed : int, optional
        Seed of the random layouts (ignored by the others), a whole number >= 0.
    volumes : {"uniform", "voronoi", "shepard"}, optional
        Default: uniform on nodes and cells, voronoi otherwise.  ``"shepard"``: ``1 /
        sum_j W_ij`` (:func:`sphconv.particles.box.shepard_volumes`) with smoothing
        length ``h`` (required), ``kernel`` and ``kappa``, which the other rules refuse.
    **params
        The layout's parameters (e.g. ``jitter=0.3``, ``ratio=1.1``); missing ones take
        their defaults, unknown ones raise.

    Returns
    -------
    x, volume : ndarray of float64, shape (n,)
        Positions, strictly increasing inside [a, b], and positive volumes.

    Raises
    ------
    ValueError
        Naming the argument and what is allowed; every argument is checked before
        anything is built.
    """
    from sphconv.particles import box as particles_nd  # it imports this module
    if particles_nd.check_dim(dim) > 1:
        return particles_nd.make_particles_nd(layout, a, b, dx, dim=dim, seed=seed,
                                              volumes=volumes, h=h, kernel=kernel,
                                              kappa=kappa, **params)
    entry = particles_nd.layout_for(layout, 1)
    n = n_intervals(a, b, dx)
    a, b, dx = float(a), float(b), float(dx)
    checked = entry.check_params(params)
    entry.check_size(n, checked)
    if not is_whole(seed) or seed < 0:
        raise ValueError(f"seed must be a whole number >= 0; got {seed!r}")
    volumes = particles_nd.check_volumes(
        volumes, 1, "uniform" if entry.uniform_volumes else "voronoi", h, kernel, kappa)
    rng = np.random.default_rng(seed)
    x = np.ascontiguousarray(entry.build(a, b, n, dx, rng, **checked), dtype=np.float64)
    if np.any(np.diff(x) <= 0):
        raise ValueError(f"layout {layout!r} produced coincident or unsorted particles")
    if volumes == "uniform":
        vol = np.full(x.size, float(dx))
    elif volumes == "voronoi":
        vol = _voronoi(x, a, b)
    else:
        vol = particles_nd.shepard_volumes(x, h, kernel, kappa)
    return x, vol
