"""The one registry of particle layouts, in every dimension, and ``make_particles``.

Contract
--------
:data:`LAYOUTS` maps a layout's name to its :class:`LayoutEntry`, which says the
dimensions it supports (``entry.dims``) and holds one :class:`Layout` per group of
them (``entry.form(dim)``): the interval form (``dims == (1,)``: ``a``, ``b`` and the
interval count ``n`` are numbers, ``x`` has shape (N,)) and the box form (``dims``
within (2, 3): ``a``, ``b``, ``n`` are tuples, one item per axis, ``x`` has shape (N,
d)).  A name such as ``nodes`` has both; ``graded`` only the first; ``hex`` only a box
form in 2D.  Which layouts there are, and their arithmetic: :mod:`sphconv.particles.
interval` (1D) and :mod:`sphconv.particles.box` (2D, 3D); the package fills the
registry from their lists (``sphconv/particles/__init__.py``), in a fixed order.

``make_particles(layout, a, b, dx, *, dim=1, ...)`` dispatches through
:func:`get_layout` (which refuses a dimension the layout does not support, naming the
ones it does) and returns ``(x, volume)``.

:func:`layouts_in` gives a read-only, live view ``name -> Layout`` of the entries that
support some dimensions; ``sphconv.particles.LAYOUTS_ND = layouts_in(2, 3)`` (and
``sphconv.LAYOUTS = layouts_in(1)``) are such views, kept for the API of before the
one registry.

Adding a layout
---------------
Write ``build(a, b, n, dx, rng, **params) -> x``, declare each parameter as a
:class:`LayoutParam` (name, default, check, whether a list in a study file sweeps it),
and register ``Layout(name, build, doc, params, dims=..., count=..., limit=...)`` with
:func:`register` (a second form of an existing name adds dimensions to its entry).
That is all: ``make_particles`` builds it, the study files accept its parameter names
as scene keys (``sphconv.config``), the cases carry them in the ``layout_params``
column as canonical JSON (:meth:`Layout.params_json`), and the analysis, claims and
figures group by that column.  A parameter name shared by two layouts is one scene key,
so it must have the same default in both (:func:`layout_param_defaults` checks).
"""
from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from sphconv.limits import MAX_PARTICLES
from sphconv.particles.spacing import DIMS, SpacingTooFine, box, check_dim, n_intervals
from sphconv.particles.volumes import check_volumes, shepard_volumes, voronoi
from sphconv.util import did_you_mean, lookup
from sphconv.values import is_real, is_whole

__all__ = ["LAYOUTS", "Layout", "LayoutEntry", "LayoutParam", "TOUCH", "register",
           "layouts_in", "get_layout", "make_particles", "layout_param_defaults",
           "describe_layout_params", "real_check", "choice_check"]

#: A face within this fraction of the support radius only touches the ball (classify,
#: box forms).
TOUCH = 1e-9


# ------------------------------------------------------------------ parameter checks


def real_check(what: str, lo: float, hi: float | None = None, *, lo_open: bool = False,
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


def choice_check(what: str, allowed: tuple[str, ...]) -> Callable[[object], str]:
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


# ------------------------------------------------------------------ a layout in its dims


def _or(dims) -> str:
    return " or ".join(map(str, dims))


def _dim_error(name: str, dims, dim: int) -> ValueError:
    """The refusal of layout ``name`` (supporting ``dims``) in ``dim``, naming the
    layouts of the registry that support ``dim``."""
    others = ", ".join(k for k, e in LAYOUTS.items() if dim in e.dims)
    if tuple(dims) == (1,):
        return ValueError(f"layout {name!r} is 1D only; got dim={dim} (layouts for dim "
                          f"{dim}: {others})")
    return ValueError(f"layout {name!r} supports dim {_or(dims)} only; got dim={dim} "
                      f"(layouts for dim {dim}: {others})")


def box_classes(x, lo, hi, radius) -> np.ndarray:
    """The box rule of :meth:`Layout.classify`: the faces of the box (``lo``, ``hi``: two
    numbers, or one end per axis) whose distance to a particle is below ``radius``,
    capped at 2, as int8 (N,); ``x - lo >= radius`` (a ball that touches) is not crossed."""
    x = np.asarray(x, dtype=np.float64)
    pts = x[:, None] if x.ndim == 1 else x
    lo = np.atleast_1d(np.asarray(lo, dtype=np.float64))
    hi = np.atleast_1d(np.asarray(hi, dtype=np.float64))
    faces = ((~(pts - lo >= radius)).sum(axis=1, dtype=np.int64)
             + (~(hi - pts >= radius)).sum(axis=1, dtype=np.int64))
    return np.minimum(faces, 2).astype(np.int8)


@dataclass(frozen=True)
class Layout:
    """One layout in the dimensions ``dims`` it is built in: how to build the positions,
    what it takes, how many particles it gives.

    ``dims``: ``(1,)`` for the interval form (``a``, ``b``, ``n`` numbers), or within
    (2, 3) for a box form (``a``, ``b``, ``n`` tuples, one item per axis); never both.
    ``build(a, b, n, dx, rng, **params) -> x`` gets every declared parameter, checked
    (the entry wraps the function given, so that a call with an undeclared or bad
    parameter, or ``n`` beyond ``limit``, is a ValueError naming it and the layout);
    ``count(n, params)``: the number of particles for ``n`` (exact ints); ``seeded``:
    the positions depend on the seed (a study runs every seed only for these);
    ``uniform_volumes``: the default volumes are the lattice volume rather than Voronoi
    half-gaps (1D); ``limit(n, params)`` raises ValueError when the layout cannot be
    built on ``n`` with ``params`` (checked arithmetically, before anything is built:
    the study reader calls it through :meth:`check_size`).  Box forms only:
    ``cell_volume(dx, d)`` the uniform volume, or ``param_volume(dx, d, params)`` when it
    depends on the parameters (:meth:`uniform_volume`); ``classifier(x, lo, hi,
    radius)`` the error classes when the set's boundary is not the box (:meth:`classify`).
    """

    name: str
    build: Callable[..., np.ndarray]
    doc: str
    params: tuple[LayoutParam, ...] = ()
    seeded: bool = False
    uniform_volumes: bool = False
    count: Callable[[object, dict], int] = field(default=lambda n, params: n + 1)
    limit: Callable[[object, dict], None] | None = None
    dims: tuple[int, ...] = (1,)
    cell_volume: Callable[[float, int], float] = lambda dx, d: dx ** d
    param_volume: Callable[[float, int, dict], float] | None = None
    classifier: Callable[..., np.ndarray] | None = None

    def __post_init__(self):
        dims = tuple(self.dims)
        if not dims or any(d not in DIMS for d in dims) or (1 in dims and dims != (1,)):
            raise ValueError(f"layout {self.name!r}: dims must be (1,) (the interval form) "
                             f"or within (2, 3) (a box form); got {self.dims!r}")
        raw = self.build

        @functools.wraps(raw)
        def build(a, b, n, dx, rng, **params):
            checked = self.check_params(params)
            self.check_size(n, checked)
            return raw(a, b, n, dx, rng, **checked)

        object.__setattr__(self, "build", build)

    @property
    def on_interval(self) -> bool:
        """Whether this is the interval form (``dims == (1,)``)."""
        return self.dims == (1,)

    def check_dim(self, dim: int) -> None:
        """ValueError when this form does not support ``dim`` (naming the dims it does
        and the layouts that support ``dim``)."""
        if dim not in self.dims:
            raise _dim_error(self.name, self.dims, dim)

    def check_size(self, n, params: dict) -> None:
        """ValueError when this layout cannot be built on ``n`` intervals with the checked
        ``params``.  Interval form: ``n`` an int, ``limit`` only (``n`` is held to
        MAX_INTERVALS by ``n_intervals``).  Box form: ``n`` a tuple of per-axis counts,
        ``len(n)`` the dimension: an unsupported dimension, ``limit``, or more than
        :data:`sphconv.limits.MAX_PARTICLES` particles (:class:`SpacingTooFine`)."""
        if self.on_interval:
            if self.limit is not None:
                self.limit(n, params)
            return
        n = tuple(int(k) for k in n)
        self.check_dim(len(n))
        if self.limit is not None:
            self.limit(n, params)
        count = self.count(n, params)
        if count > MAX_PARTICLES:
            raise SpacingTooFine(
                f"layout {self.name!r} on {' x '.join(map(str, n))} intervals has {count:,} "
                f"particles, more than the {MAX_PARTICLES:,} allowed (sphconv.limits."
                "MAX_PARTICLES); choose a larger dx or a smaller box")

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

    def uniform_volume(self, dx: float, d: int, params: dict | None = None) -> float:
        """The uniform volume of a particle for spacing ``dx`` in dimension ``d`` with the
        layout's parameters (``None``: the defaults; checked)."""
        if self.param_volume is None:
            return float(self.cell_volume(dx, d))
        return float(self.param_volume(dx, d, self.check_params(params or {})))

    def classify(self, x, lo, hi, radius) -> np.ndarray:
        """The error class of every particle (docs/conventions.md, "Errors"): how many
        faces of the box its support ball of ``radius`` crosses, capped at 2 (0
        interior, 1 face, 2 edge_corner), as int8 of length N (:func:`box_classes`), or
        the layout's ``classifier`` when its boundary is not the box.

        ``x`` (N,) with ``lo``, ``hi`` the two ends (floats), or (N, d) with ``lo``,
        ``hi`` one end per axis.  The interval form takes a face as crossed when the
        distance to it is below ``radius`` (class 0 is exactly ``(x - lo >= radius) & (hi
        - x >= radius)``: the rule of every committed 1D result); a box form when it is
        below ``radius (1 - TOUCH)``.

        Why the tolerance: a ball that only touches a face does not cross it, but on a
        lattice whose ``kappa eta`` is a whole number of dx the touching particle's
        distance to the high face, ``b - (a + i dx)``, rounds below the radius while its
        twin at the low face does not, which counted one layer more of face particles at
        the high face than at the low one.  :data:`TOUCH` (1e-9, the rounding allowance
        of ``n_intervals``) takes both as touching.
        """
        if not self.on_interval:
            radius = radius * (1.0 - TOUCH)
        if self.classifier is None:
            return box_classes(x, lo, hi, radius)
        return self.classifier(x, lo, hi, radius)


# ------------------------------------------------------------------ the registry


@dataclass(frozen=True)
class LayoutEntry:
    """A registry entry: a layout's name and its forms, whose ``dims`` do not overlap.
    ``dims``: every dimension the layout supports, ascending."""

    name: str
    forms: tuple[Layout, ...]

    def __post_init__(self):
        seen: list[int] = []
        for f in self.forms:
            if f.name != self.name or any(d in seen for d in f.dims):
                raise ValueError(f"layout {self.name!r}: a form named {f.name!r} with dims "
                                 f"{f.dims!r} (a second form of a dimension, or another "
                                 "name)")
            seen.extend(f.dims)

    @property
    def dims(self) -> tuple[int, ...]:
        return tuple(sorted(d for f in self.forms for d in f.dims))

    def form(self, dim: int) -> Layout:
        """The form built in ``dim``; ValueError naming the dims this layout supports and
        the layouts that support ``dim`` otherwise."""
        for f in self.forms:
            if dim in f.dims:
                return f
        raise _dim_error(self.name, self.dims, dim)


#: name -> LayoutEntry, every layout in every dimension (filled by sphconv.particles).
LAYOUTS: dict[str, LayoutEntry] = {}


def register(layout: Layout) -> None:
    """Add ``layout`` to the entry of its name (created at the end of :data:`LAYOUTS`
    when new); ValueError when the entry already has a form in one of its dims."""
    old = LAYOUTS.get(layout.name)
    LAYOUTS[layout.name] = LayoutEntry(layout.name, (*(old.forms if old else ()), layout))


class _View(Mapping):
    """A read-only, live view of :data:`LAYOUTS`: name -> the form of each entry that
    supports one of ``dims`` (its first such form), in registry order."""

    def __init__(self, dims: tuple[int, ...]):
        self.dims = dims

    def _form(self, entry: LayoutEntry) -> Layout | None:
        return next((f for f in entry.forms if any(d in f.dims for d in self.dims)), None)

    def __getitem__(self, name):
        entry = LAYOUTS[name]
        found = self._form(entry)
        if found is None:
            raise KeyError(name)
        return found

    def __iter__(self):
        return iter([k for k, e in LAYOUTS.items() if self._form(e) is not None])

    def __len__(self):
        return sum(1 for _ in self)

    def __repr__(self):
        return f"<layouts in dim {_or(self.dims)}: {', '.join(self)}>"


def layouts_in(*dims: int) -> Mapping:
    """A read-only, live view of :data:`LAYOUTS`: name -> :class:`Layout` for every
    layout supporting one of ``dims`` (each checked by ``check_dim``), in registry order."""
    return _View(tuple(check_dim(d) for d in dims))


def get_layout(name, dim: int = 1) -> Layout:
    """The form of layout ``name`` built in dimension ``dim`` (checked).  ValueError
    naming the dims a layout supports when it exists in another dimension, and the
    allowed names otherwise."""
    dim = check_dim(dim)
    if isinstance(name, str) and name in LAYOUTS:
        return LAYOUTS[name].form(dim)
    if dim == 1:
        return lookup(layouts_in(1), name, "layout")
    return lookup(layouts_in(2, 3), name, "layout in dim 2 or 3")


def layout_param_defaults(dim: int | None = None) -> dict:
    """Every parameter name of every layout built in ``dim`` (None: in any dimension,
    the 1D names first) with its default, in registry order: the layout keys of a study
    file.  Raises if two layouts give one name two defaults."""
    groups = ((1,), (2, 3)) if dim is None else ((check_dim(dim),),)
    out: dict = {}
    for lay in (lay for dims in groups for lay in layouts_in(*dims).values()):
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


# ------------------------------------------------------------------ the entry point


def make_particles(layout: str, a: float | Sequence[float], b: float | Sequence[float],
                   dx: float, *, dim: int = 1, seed: int = 0,
                   volumes: str | None = None, h: float | None = None,
                   kernel: str = "cubic_spline", kappa: float | None = None,
                   **params) -> tuple[np.ndarray, np.ndarray]:
    """Build particle positions and volumes with a layout of :data:`LAYOUTS`.

    Parameters
    ----------
    layout : str
        A name in :data:`LAYOUTS` supporting ``dim`` (``sphconv list`` shows them).
    a, b : float, or sequences of ``dim`` floats
        The domain: the interval [a, b] in 1D; in 2D and 3D the box, ``a`` and ``b``
        numbers (the same interval on every axis) or one end per axis; finite, ``a <
        b`` on every axis.
    dx : float
        Spacing; ``(b_k - a_k) / dx`` must be a whole number on every axis, at most
        :data:`sphconv.limits.MAX_INTERVALS` (see :func:`n_intervals`).
    dim : {1, 2, 3}
        The dimension.
    seed : int, optional
        Seed of the random layouts (ignored by the others), a whole number >= 0.
    volumes : {"uniform", "voronoi", "shepard"}, optional
        Default: uniform (``dx`` in 1D, the lattice volume in 2D and 3D), except voronoi
        for the 1D layouts off a grid.  ``"voronoi"`` is 1D only.  ``"shepard"``: ``1 /
        sum_j W_ij`` (:func:`sphconv.particles.volumes.shepard_volumes`) with smoothing
        length ``h`` (required), ``kernel`` and ``kappa``, which the other rules refuse.
    **params
        The layout's parameters (e.g. ``jitter=0.3``, ``ratio=1.1``); missing ones take
        their defaults, unknown ones raise.

    Returns
    -------
    x : ndarray of float64
        1D: shape (N,), strictly increasing inside [a, b].  2D and 3D: shape (N, dim),
        C-contiguous, inside the closed box, in the layout's order (not sorted).
    volume : ndarray of float64, shape (N,)
        Every value > 0.

    Raises
    ------
    ValueError
        Naming the argument and what is allowed; every argument is checked before
        anything is built, in this order: ``dim``, the layout (and that it supports
        ``dim``), the domain, ``dx``, the layout's parameters, the size, ``seed``, the
        volume rule.
    """
    dim = check_dim(dim)
    form = get_layout(layout, dim)
    if dim == 1:
        n = n_intervals(a, b, dx)
        lo, hi = float(a), float(b)
    else:
        lo, hi = box(a, b, dim)
        n = n_intervals(lo, hi, dx, dim)
    dx = float(dx)
    checked = form.check_params(params)
    form.check_size(n, checked)
    if not is_whole(seed) or seed < 0:
        raise ValueError(f"seed must be a whole number >= 0; got {seed!r}")
    default = "uniform" if dim > 1 or form.uniform_volumes else "voronoi"
    rule = check_volumes(volumes, dim, default, h, kernel, kappa)
    rng = np.random.default_rng(seed)
    x = np.ascontiguousarray(form.build(lo, hi, n, dx, rng, **checked), dtype=np.float64)
    if dim == 1 and np.any(np.diff(x) <= 0):
        raise ValueError(f"layout {layout!r} produced coincident or unsorted particles")
    if rule == "uniform":
        vol = np.full(x.shape[0], dx if dim == 1 else form.uniform_volume(dx, dim, checked))
    elif rule == "voronoi":
        vol = voronoi(x, lo, hi)
    else:
        vol = shepard_volumes(x, h, kernel, kappa)
    return x, vol
