"""Particles in a box in d = 2 and 3, and their volumes: a registry of their own.

Contract
--------
``sphconv.make_particles(layout, a, b, dx, dim=d, ...)`` with ``d`` in (2, 3) comes
here (:func:`make_particles_nd`) and returns ``(x, volume)``: ``x`` float64, shape
(N, d), C-contiguous, every particle inside the box ``[a_0, b_0] x ... x [a_(d-1),
b_(d-1)]`` (closed); ``volume`` float64, shape (N,), every value > 0.  ``a`` and ``b``
are numbers (the same interval on every axis) or sequences of ``d`` numbers (one per
axis).  Every axis must hold a whole number ``n_k = (b_k - a_k) / dx`` of intervals
(:func:`sphconv.particles.line.n_intervals`, axis by axis).  Conventions:
../shared/paper/NOTES-nd.md, "Particles".

* ``nodes``     the tensor lattice ``a_k + i dx``, ``i = 0..n_k`` (the last node of each
                axis is set to ``b_k`` exactly, as in 1D); ``prod(n_k + 1)`` particles.
* ``cells``     the cell centres ``a_k + (i + 1/2) dx``, ``i = 0..n_k - 1``;
                ``prod(n_k)`` particles.
* ``hex``       (2D only) rows ``y_j = a_1 + j dy``, ``dy = dx sqrt(3)/2``, ``j = 0..J``
                with ``J = floor(n_1 dx / dy)`` (a row within 1e-9 relative of ``b_1``
                counts, and is set to ``b_1``); even rows hold ``a_0 + i dx``, ``i =
                0..n_0`` (both x faces populated), odd rows ``a_0 + (i + 1/2) dx``, ``i =
                0..n_0 - 1``.
* ``jittered``  nodes (or cells, ``base="cells"``) each moved by ``U(-j, j) dx`` per
                component, ``jitter = j`` in [0, 0.5), seeded; a component normal to a
                face the particle lies on is not moved (a face particle stays on its
                face, a corner particle moves along no axis it touches).
* ``random``    uniform in the box, seeded, as many particles as ``nodes``.

The stress layouts (issue 14; arithmetic in :mod:`sphconv.particles.stress`):

* ``ball``      the nodes of the box inside its largest inscribed ball (a disc in 2D):
                ``sum_k (2 i_k - n_k)^2 <= m^2``, ``m = min_k n_k``, decided exactly in
                index units; a curved free surface.  Needs 2 intervals on every axis.
                Its error classes are its own (``classify``): face within the support
                radius of the sphere, interior otherwise; the box faces bound nothing.
* ``stretched`` anisotropic spacing: ``dx`` along axis 0, ``aspect dx`` along every
                other axis, which must hold a whole number ``(b_k - a_k) / (aspect
                dx)`` of it (as well as of dx, like every layout); ``prod(n_k' + 1)``
                particles for those counts, volume ``dx (aspect dx)^(d-1)``.  dx (and
                so ``h = eta dx`` in a study) is the axis-0 spacing: a support of
                radius ``kappa h`` spans ``kappa eta / aspect`` spacings across axis >= 1.
* ``pinched``   the nodes lattice plus a twin ``gap dx`` from a node, along (1, .., 1):
                ``twins`` = centre (the middle node), face (the middle of the face x_0 =
                a_0), corner (the corner a) or all three; the twins come last, ``prod(n_k
                + 1) + 1`` (or + 3) particles.  ``gap`` is the 1D pinched parameter.
                Needs 2 intervals on every axis; a twin that rounds onto its node is a
                ValueError at build time.

Order: the lattices list axis 0 fastest (``x`` within a row, rows by ``y``, planes by
``z``); ``random`` is in draw order.  Nothing is sorted: the neighbour search sorts.

Volumes: ``"uniform"`` (the default) gives the lattice volume, ``dx^d`` (``dx dy`` on
``hex``; ``dx^d`` too for jittered, random, ball and pinched; the product of the
spacings on ``stretched``: :meth:`LayoutND.uniform_volume`); ``"shepard"`` gives ``V_i = 1 / sum_j
W_ij``, the inverse SPH number density with the d-dimensional kernel (self included;
:func:`shepard_volumes`), and needs ``h``.  ``"voronoi"`` is 1D only and refused here.

Sizes
-----
Each axis is held to :data:`sphconv.limits.MAX_INTERVALS` by ``n_intervals``; the
particle count ``LayoutND.count(n, params)`` (exact Python ints) is held to
:data:`sphconv.limits.MAX_PARTICLES` by :meth:`LayoutND.check_size`, before anything
is built.  A study reader checks a scene the same way as in 1D: ``n =
n_intervals_nd(a, b, dx)`` then ``LAYOUTS_ND[name].check_size(n, params)``; ``len(n)``
is the dimension, which ``check_size`` also checks against the layout's ``dims``.

Adding a layout
---------------
One :class:`LayoutND` entry in :data:`LAYOUTS_ND`: ``build(a, b, n, dx, rng, **params)
-> x`` with ``a``, ``b``, ``n`` tuples (one item per axis), the
:class:`sphconv.particles.line.LayoutParam` of each parameter (a name shared with a 1D layout
keeps its 1D default: :func:`layout_param_defaults_nd` holds every name once), ``dims``,
``count`` and, if needed, ``limit``, ``cell_volume`` (or ``param_volume``) and
``classifier`` (the error classes, when the set's boundary is not the box).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from sphconv.limits import MAX_PARTICLES
from sphconv.particles import stress
from sphconv.particles.line import (_GAP, _REAL, LAYOUTS, Layout, LayoutParam, SpacingTooFine, _cells,
                        _finite, _nodes, _one_of, _real, layout_param_defaults, n_intervals)
from sphconv.util import did_you_mean, lookup

__all__ = ["LAYOUTS_ND", "LayoutND", "DIMS", "get_layout_nd", "layout_for", "check_dim",
           "box", "n_intervals_nd", "hex_rows", "check_volumes", "shepard_volumes",
           "make_particles_nd", "layout_param_defaults_nd"]

#: The dimensions sphconv builds particles in.
DIMS = (1, 2, 3)
#: A face within this fraction of the support radius only touches the ball (classify).
TOUCH = 1e-9
#: Relative tolerance of a hex row landing on the top face (as n_intervals' 1e-9).
_ROW_TOL = 1e-9


def check_dim(dim) -> int:
    """``dim`` as an int if it is a whole number in :data:`DIMS` (not a bool);
    ValueError naming ``dim`` and the allowed values otherwise."""
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or int(dim) not in DIMS:
        raise ValueError(f"dim must be one of {', '.join(map(str, DIMS))}; got {dim!r}")
    return int(dim)


@dataclass(frozen=True)
class LayoutND(Layout):
    """A registry entry in d >= 2: a :class:`sphconv.particles.line.Layout` whose ``build``
    takes ``a``, ``b`` and ``n`` as tuples (one item per axis) and returns x (N, d).

    ``dims``: the dimensions it supports; ``count(n, params)``: particles for the
    per-axis interval counts ``n`` (a tuple, exact ints); ``cell_volume(dx, d)``: the
    uniform volume, or ``param_volume(dx, d, params)`` when it depends on the parameters
    (then ``cell_volume`` refuses: use :meth:`uniform_volume`); ``limit(n, params)``: a
    further arithmetic refusal, if any; ``classifier(x, lo, hi, radius)``: the error
    classes when the set's boundary is not the box (:meth:`classify`).
    """

    dims: tuple[int, ...] = (2, 3)
    cell_volume: Callable[[float, int], float] = lambda dx, d: dx ** d
    param_volume: Callable[[float, int, dict], float] | None = None
    classifier: Callable[..., np.ndarray] | None = None

    def uniform_volume(self, dx: float, d: int, params: dict | None = None) -> float:
        """The uniform volume of a particle for spacing ``dx`` in dimension ``d`` with the
        layout's parameters (``None``: the defaults; checked)."""
        if self.param_volume is None:
            return float(self.cell_volume(dx, d))
        return float(self.param_volume(dx, d, self.check_params(params or {})))

    def classify(self, x, lo, hi, radius) -> np.ndarray:
        """int8 (N,): 0 interior, 1 face, 2 edge_corner for x (N, d) in the box ``lo``,
        ``hi`` (one end per axis) with support ``radius``: the box rule of
        :meth:`sphconv.particles.line.Layout.classify`, or the layout's ``classifier``, with
        a face crossed when the distance to it is below ``radius (1 - TOUCH)``.

        Why the tolerance: a ball that only touches a face does not cross it (NOTES-nd),
        but on a lattice whose ``kappa eta`` is a whole number of dx the touching
        particle's distance to the high face, ``b - (a + i dx)``, rounds below the radius
        while its twin at the low face does not, which counted one layer more of face
        particles at the high face than at the low one.  :data:`TOUCH` (1e-9, the
        rounding allowance of ``n_intervals``) takes both as touching.  1D keeps the rule
        of every committed 1D result (no tolerance)."""
        r = radius * (1.0 - TOUCH)
        if self.classifier is None:
            return super().classify(x, lo, hi, r)
        return self.classifier(x, lo, hi, r)

    def check_dim(self, dim: int) -> None:
        """ValueError when this layout does not support ``dim`` (naming the dims it does
        and the layouts that support ``dim``)."""
        if dim not in self.dims:
            others = LAYOUTS if dim == 1 else [k for k, v in LAYOUTS_ND.items() if dim in v.dims]
            raise ValueError(f"layout {self.name!r} supports dim {_or(self.dims)} only; got "
                             f"dim={dim} (layouts for dim {dim}: {', '.join(others)})")

    def check_size(self, n, params: dict) -> None:
        """ValueError when this layout cannot be built on the per-axis interval counts
        ``n`` (a tuple of ints, ``len(n)`` the dimension) with the checked ``params``:
        an unsupported dimension, ``limit``, or more than
        :data:`sphconv.limits.MAX_PARTICLES` particles (:class:`SpacingTooFine`)."""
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


def _or(dims) -> str:
    return " or ".join(map(str, dims))


# ------------------------------------------------------------------ the layouts


def _tensor(coords) -> np.ndarray:
    """The tensor product of per-axis coordinates, axis 0 fastest, as (N, d)."""
    grids = np.meshgrid(*coords, indexing="ij")
    return np.stack([g.ravel(order="F") for g in grids], axis=1)


def _nodes_nd(a, b, n, dx, rng):
    return _tensor([_nodes(a[k], b[k], n[k], dx, rng) for k in range(len(n))])


def _cells_nd(a, b, n, dx, rng):
    return _tensor([_cells(a[k], b[k], n[k], dx, rng) for k in range(len(n))])


def hex_rows(n_y: int) -> int:
    """Rows of a hex lattice on ``n_y`` intervals of dx: ``J + 1`` with ``J = floor(n_y
    dx / dy) = floor(2 n_y / sqrt(3))``, rounded to the nearest whole number when
    within 1e-9 (relative) of it, so that a row landing on the top face counts."""
    ratio = 2.0 * n_y / math.sqrt(3.0)
    near = round(ratio)
    j = near if abs(ratio - near) <= _ROW_TOL * max(1.0, ratio) else math.floor(ratio)
    return int(j) + 1


def _hex_count(n, params) -> int:
    rows = hex_rows(n[1])
    return rows * n[0] + (rows + 1) // 2


def _hex(a, b, n, dx, rng):
    dy = dx * math.sqrt(3.0) / 2.0
    even = _nodes(a[0], b[0], n[0], dx, rng)
    odd = _cells(a[0], b[0], n[0], dx, rng)
    rows = []
    for j in range(hex_rows(n[1])):
        y = min(a[1] + j * dy, b[1])
        xs = odd if j % 2 else even
        rows.append(np.column_stack((xs, np.full(xs.size, y))))
    return np.concatenate(rows)


def _jittered_nd(a, b, n, dx, rng, jitter, base):
    x = (_nodes_nd if base == "nodes" else _cells_nd)(a, b, n, dx, rng)
    shift = rng.uniform(-jitter, jitter, size=x.shape) * dx
    if base == "nodes":
        # The nodes on a face hold a_k or b_k exactly (_nodes): keep that component.
        shift[(x == np.asarray(a)) | (x == np.asarray(b))] = 0.0
    return x + shift


def _random_nd(a, b, n, dx, rng):
    return rng.uniform(np.asarray(a), np.asarray(b), size=(math.prod(k + 1 for k in n), len(n)))


def _nodes_count(n, params) -> int:
    return math.prod(k + 1 for k in n)


def _cells_count(n, params) -> int:
    return math.prod(n)


_JITTER = LayoutParam("jitter", 0.25, _real("jitter", 0.0, 0.5, hi_open=True,
                                              why=" so that each particle stays in its cell"),
                      "largest shift of a particle per component, in units of dx", sweep=True)
_BASE = LayoutParam("base", "nodes", _one_of("jitter base", ("nodes", "cells")),
                    "the lattice that is jittered: nodes (face components stay) or cells")

_ASPECT = LayoutParam("aspect", 4.0, _real("stretched aspect", 0.0, lo_open=True),
                      "spacing of the axes >= 1 in units of dx (axis 0 is spaced dx)",
                      sweep=True)
_TWINS = LayoutParam("twins", "centre",
                     _one_of("pinched twins", ("centre", "face", "corner", "all")),
                     "the nodes that get a twin gap dx away: centre, face, corner or all")


def _no_cell_volume(dx, d):
    raise ValueError("the volume of layout 'stretched' depends on aspect: use "
                     "LayoutND.uniform_volume(dx, d, params)")


LAYOUTS_ND: dict[str, LayoutND] = {lay.name: lay for lay in (
    LayoutND("nodes", _nodes_nd, "tensor lattice a_k + i dx, prod(n_k + 1) particles",
             uniform_volumes=True, count=_nodes_count),
    LayoutND("cells", _cells_nd, "the prod(n_k) cell centres", uniform_volumes=True,
             count=_cells_count),
    LayoutND("hex", _hex, "hexagonal rows dy = dx sqrt(3)/2 apart, odd rows shifted dx/2",
             uniform_volumes=True, count=_hex_count, dims=(2,),
             cell_volume=lambda dx, d: dx * (dx * math.sqrt(3.0) / 2.0)),
    LayoutND("jittered", _jittered_nd, "nodes or cells moved by U(-jitter, jitter) dx per "
             "component, face components kept", (_JITTER, _BASE), seeded=True,
             uniform_volumes=True,
             count=lambda n, p: (_nodes_count if p["base"] == "nodes" else _cells_count)(n, p)),
    LayoutND("random", _random_nd, "uniform in the box, as many as the nodes", seeded=True,
             uniform_volumes=True, count=_nodes_count),
    LayoutND("ball", stress.ball, "the nodes inside the box's largest inscribed ball (a "
             "disc in 2D): a curved free surface", uniform_volumes=True,
             count=stress.ball_count, limit=stress.ball_limit,
             classifier=stress.ball_classify),
    LayoutND("stretched", stress.stretched, "spacing dx on axis 0, aspect dx on the others",
             (_ASPECT,), uniform_volumes=True, count=stress.stretched_count,
             limit=stress.stretched_limit,
             cell_volume=_no_cell_volume, param_volume=stress.stretched_volume),
    LayoutND("pinched", stress.pinched, "nodes plus twins gap dx from the centre, a face "
             "or a corner node", (_GAP, _TWINS), uniform_volumes=True,
             count=stress.pinched_count, limit=stress.pinched_limit),
)}


def layout_param_defaults_nd() -> dict:
    """Every parameter name of every layout, 1D (:data:`sphconv.particles.line.LAYOUTS`) and
    d >= 2 (:data:`LAYOUTS_ND`), with its default, 1D names first: the layout keys of a
    study file in any dimension.  Raises if two layouts give one name two defaults."""
    return layout_param_defaults(LAYOUTS, LAYOUTS_ND)


def get_layout_nd(name: str) -> LayoutND:
    """The d >= 2 registry entry of ``name``; ValueError naming the layouts otherwise."""
    return lookup(LAYOUTS_ND, name, "layout in dim 2 or 3")


def layout_for(name, dim: int):
    """The registry entry of layout ``name`` in dimension ``dim`` (checked): a 1D
    :class:`~sphconv.particles.line.Layout` for ``dim == 1``, a :class:`LayoutND` otherwise.
    ValueError naming the dims a layout supports when it exists in another dimension,
    and the allowed names otherwise."""
    dim = check_dim(dim)
    if dim == 1:
        if isinstance(name, str) and name not in LAYOUTS and name in LAYOUTS_ND:
            LAYOUTS_ND[name].check_dim(1)
        return lookup(LAYOUTS, name, "layout")
    if isinstance(name, str) and name not in LAYOUTS_ND and name in LAYOUTS:
        raise ValueError(f"layout {name!r} is 1D only; got dim={dim} (layouts for dim {dim}: "
                         f"{', '.join(k for k, v in LAYOUTS_ND.items() if dim in v.dims)})")
    entry = get_layout_nd(name)
    entry.check_dim(dim)
    return entry


def box(a, b, dim: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The box ``(a, b)`` as two tuples of ``dim`` floats: a number is the same end on
    every axis, a sequence gives one per axis.  ValueError naming ``a``/``b`` (or
    ``a[k]``/``b[k]``) for anything but finite real numbers of the right count, and for
    an axis with ``a_k >= b_k``."""
    def axes(name, v):
        if isinstance(v, (str, bytes)) or np.ndim(v) == 0:
            return (_finite(name, v),) * dim
        items = list(v)
        if np.ndim(v) != 1 or len(items) != dim:
            raise ValueError(f"{name} must be a number or a sequence of {dim} numbers (one "
                             f"per axis, dim={dim}); got {v!r}")
        return tuple(_finite(f"{name}[{k}]", c) for k, c in enumerate(items))

    lo, hi = axes("a", a), axes("b", b)
    for k in range(dim):
        if not hi[k] > lo[k]:
            raise ValueError(f"the box is empty or reversed on axis {k}: a[{k}] = {lo[k]!r}, "
                             f"b[{k}] = {hi[k]!r}; need a[{k}] < b[{k}]")
    return lo, hi


def n_intervals_nd(a, b, dx) -> tuple[int, ...]:
    """The interval count of every axis of the box (tuples ``a``, ``b`` from
    :func:`box`): :func:`sphconv.particles.line.n_intervals` per axis, its error prefixed
    with the axis (a :class:`SpacingTooFine` stays one)."""
    out = []
    for k, (lo, hi) in enumerate(zip(a, b)):
        try:
            out.append(n_intervals(lo, hi, dx))
        except ValueError as e:
            raise type(e)(f"axis {k} ([{lo!r}, {hi!r}]): {e}") from None
    return tuple(out)


# ------------------------------------------------------------------ volumes


def _positive(name, v) -> float:
    if isinstance(v, bool) or not isinstance(v, _REAL) or not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number; got {v!r}")
    return float(v)


def check_volumes(volumes, dim: int, default: str, h=None, kernel="cubic_spline",
                  kappa=None) -> str:
    """The volume rule (``default`` for None), checked for ``dim``: one of uniform,
    voronoi (1D only), shepard.  Shepard needs ``h`` (positive, finite) and takes a
    kernel name and ``kappa`` (None or positive, finite); the other rules take none of
    them (a non-default one is refused, not ignored).  ValueError naming the argument
    and the allowed values."""
    rules = ("uniform", "voronoi", "shepard") if dim == 1 else ("uniform", "shepard")
    allowed = f"{', '.join(map(repr, rules))} (or None: the layout's default, {default!r})"
    if volumes is None:
        volumes = default
    if volumes == "voronoi" and dim > 1:
        raise ValueError(f"volumes='voronoi' is not available in dim {dim} (sphconv has "
                         f"Voronoi volumes in 1D only); volumes must be one of {allowed}")
    if not isinstance(volumes, str) or volumes not in rules:
        raise ValueError(f"volumes must be one of {allowed}; got {volumes!r}"
                         f"{did_you_mean(volumes, rules)}")
    if volumes != "shepard":
        if h is not None or kappa is not None or kernel != "cubic_spline":
            raise ValueError(f"h, kernel and kappa are used only by volumes='shepard'; got "
                             f"volumes={volumes!r} with h={h!r}, kernel={kernel!r}, "
                             f"kappa={kappa!r}")
        return volumes
    if h is None:
        raise ValueError("volumes='shepard' needs h, the smoothing length of the number "
                         "density sum_j W_ij (e.g. h = 1.3 * dx); got h=None")
    _positive("h", h)
    if kappa is not None:
        _positive("kappa", kappa)
    from sphconv.kernels import get_kernel
    get_kernel(kernel)
    return volumes


def shepard_volumes(x, h, kernel="cubic_spline", kappa=None) -> np.ndarray:
    """``V_i = 1 / sum_j W_ij``, the inverse SPH number density (self included), with the
    kernel of x's dimension (x (N,) or (N, d)), through
    :func:`sphconv.api.kernel_sums` (which validates x, h, kernel and kappa).

    Returns float64 (N,), every value positive and finite; ValueError when ``h`` is so
    small that a sum overflows (``W(0) = sigma_d / h^d``)."""
    from sphconv.api import kernel_sums

    sums = np.asarray(kernel_sums(x, h, kernel=kernel, kappa=kappa), dtype=np.float64)
    with np.errstate(divide="ignore", over="ignore"):
        vol = 1.0 / sums
    if not (np.all(np.isfinite(sums)) and np.all(vol > 0) and np.all(np.isfinite(vol))):
        raise ValueError(f"h = {h!r} gives a kernel sum sum_j W_ij that is not a positive "
                         "finite number (sigma_d / h^d overflows?); choose a larger h")
    return vol


# ------------------------------------------------------------------ the entry point


def make_particles_nd(layout, a, b, dx, *, dim, seed=0, volumes=None, h=None,
                      kernel="cubic_spline", kappa=None, **params):
    """``sphconv.make_particles`` for ``dim`` in (2, 3): see the module docstring.

    Every argument is checked before anything is built, in this order: ``dim``, the
    layout (and that it supports ``dim``), ``a`` and ``b`` (:func:`box`), ``dx`` per axis
    (:func:`n_intervals_nd`), the layout's parameters, the size
    (:meth:`LayoutND.check_size`), ``seed`` (a whole number >= 0) and the volume rule
    (:func:`check_volumes`).  Returns ``(x, volume)``: float64 (N, dim) C-contiguous
    and float64 (N,) > 0.
    """
    dim = check_dim(dim)
    entry = layout_for(layout, dim)
    if dim == 1:
        raise ValueError("make_particles_nd builds dim 2 and 3; use make_particles for dim=1")
    lo, hi = box(a, b, dim)
    n = n_intervals_nd(lo, hi, dx)
    dx = float(dx)
    checked = entry.check_params(params)
    entry.check_size(n, checked)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a whole number >= 0; got {seed!r}")
    rule = check_volumes(volumes, dim, "uniform", h, kernel, kappa)
    rng = np.random.default_rng(seed)
    x = np.ascontiguousarray(entry.build(lo, hi, n, dx, rng, **checked), dtype=np.float64)
    if rule == "uniform":
        vol = np.full(x.shape[0], entry.uniform_volume(dx, dim, checked))
    else:
        vol = shepard_volumes(x, h, kernel, kappa)
    return x, vol
