"""The layouts in a box in d = 2 and 3 (the box forms of the registry).

Contract
--------
``sphconv.make_particles(layout, a, b, dx, dim=d, ...)`` with ``d`` in (2, 3) builds
these (:data:`FORMS`, registered in :data:`sphconv.particles.LAYOUTS`) and returns
``(x, volume)``: ``x`` float64, shape
(N, d), C-contiguous, every particle inside the box ``[a_0, b_0] x ... x [a_(d-1),
b_(d-1)]`` (closed); ``volume`` float64, shape (N,), every value > 0.  ``a`` and ``b``
are numbers (the same interval on every axis) or sequences of ``d`` numbers (one per
axis).  Every axis must hold a whole number ``n_k = (b_k - a_k) / dx`` of intervals
(:func:`sphconv.particles.spacing.n_intervals`, axis by axis).  Conventions:
docs/conventions.md, "Particles".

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
spacings on ``stretched``: :meth:`Layout.uniform_volume`); ``"shepard"`` gives ``V_i = 1 / sum_j
W_ij``, the inverse SPH number density with the d-dimensional kernel (self included;
:func:`sphconv.particles.volumes.shepard_volumes`), and needs ``h``.  ``"voronoi"`` is 1D only and
refused here.

Sizes
-----
Each axis is held to :data:`sphconv.limits.MAX_INTERVALS` by ``n_intervals``; the
particle count ``Layout.count(n, params)`` (exact Python ints) is held to
:data:`sphconv.limits.MAX_PARTICLES` by :meth:`Layout.check_size`, before anything
is built.  A study reader checks a scene the same way as in 1D: ``n =
n_intervals(a, b, dx, dim)`` then ``get_layout(name, dim).check_size(n, params)``;
``len(n)`` is the dimension, which ``check_size`` also checks against the form's ``dims``.

Adding a layout
---------------
One :class:`sphconv.particles.registry.Layout` in :data:`FORMS` with ``dims`` within
(2, 3): ``build(a, b, n, dx, rng, **params) -> x`` with ``a``, ``b``, ``n`` tuples (one
item per axis), the :class:`sphconv.particles.registry.LayoutParam` of each parameter (a
name shared with a 1D layout keeps its 1D default: ``layout_param_defaults()`` holds
every name once), ``count`` and, if needed, ``limit``, ``cell_volume`` (or
``param_volume``) and ``classifier`` (the error classes, when the set's boundary is not
the box).  A name that has a 1D form too is one registry entry with both.
"""
from __future__ import annotations

import math

import numpy as np

from sphconv.particles import stress
from sphconv.particles.interval import GAP, interval_cells, interval_nodes
from sphconv.particles.registry import Layout, LayoutParam, choice_check, real_check

__all__ = ["FORMS", "hex_rows"]

#: Relative tolerance of a hex row landing on the top face (as n_intervals' 1e-9).
_ROW_TOL = 1e-9


# ------------------------------------------------------------------ the layouts


def _tensor(coords) -> np.ndarray:
    """The tensor product of per-axis coordinates, axis 0 fastest, as (N, d)."""
    grids = np.meshgrid(*coords, indexing="ij")
    return np.stack([g.ravel(order="F") for g in grids], axis=1)


def _box_nodes(a, b, n, dx, rng):
    return _tensor([interval_nodes(a[k], b[k], n[k], dx, rng) for k in range(len(n))])


def _box_cells(a, b, n, dx, rng):
    return _tensor([interval_cells(a[k], b[k], n[k], dx, rng) for k in range(len(n))])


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
    even = interval_nodes(a[0], b[0], n[0], dx, rng)
    odd = interval_cells(a[0], b[0], n[0], dx, rng)
    rows = []
    for j in range(hex_rows(n[1])):
        y = min(a[1] + j * dy, b[1])
        xs = odd if j % 2 else even
        rows.append(np.column_stack((xs, np.full(xs.size, y))))
    return np.concatenate(rows)


def _box_jittered(a, b, n, dx, rng, jitter, base):
    x = (_box_nodes if base == "nodes" else _box_cells)(a, b, n, dx, rng)
    shift = rng.uniform(-jitter, jitter, size=x.shape) * dx
    if base == "nodes":
        # The nodes on a face hold a_k or b_k exactly (interval_nodes): keep that component.
        shift[(x == np.asarray(a)) | (x == np.asarray(b))] = 0.0
    return x + shift


def _box_random(a, b, n, dx, rng):
    return rng.uniform(np.asarray(a), np.asarray(b), size=(math.prod(k + 1 for k in n), len(n)))


def _nodes_count(n, params) -> int:
    return math.prod(k + 1 for k in n)


def _cells_count(n, params) -> int:
    return math.prod(n)


_JITTER = LayoutParam("jitter", 0.25,
                      real_check("jitter", 0.0, 0.5, hi_open=True,
                                 why=" so that each particle stays in its cell"),
                      "largest shift of a particle per component, in units of dx", sweep=True)
_BASE = LayoutParam("base", "nodes", choice_check("jitter base", ("nodes", "cells")),
                    "the lattice that is jittered: nodes (face components stay) or cells")

_ASPECT = LayoutParam("aspect", 4.0, real_check("stretched aspect", 0.0, lo_open=True),
                      "spacing of the axes >= 1 in units of dx (axis 0 is spaced dx)",
                      sweep=True)
_TWINS = LayoutParam("twins", "centre",
                     choice_check("pinched twins", ("centre", "face", "corner", "all")),
                     "the nodes that get a twin gap dx away: centre, face, corner or all")


def _no_cell_volume(dx, d):
    raise ValueError("the volume of layout 'stretched' depends on aspect: use "
                     "Layout.uniform_volume(dx, d, params)")


def _box_layout(*args, dims=(2, 3), **kwargs) -> Layout:
    """A box form: a :class:`Layout` whose ``dims`` default to (2, 3)."""
    return Layout(*args, dims=dims, **kwargs)


#: The box forms, in registry order.
FORMS = (
    _box_layout("nodes", _box_nodes, "tensor lattice a_k + i dx, prod(n_k + 1) particles",
                uniform_volumes=True, count=_nodes_count),
    _box_layout("cells", _box_cells, "the prod(n_k) cell centres", uniform_volumes=True,
                count=_cells_count),
    _box_layout("hex", _hex, "hexagonal rows dy = dx sqrt(3)/2 apart, odd rows shifted dx/2",
                uniform_volumes=True, count=_hex_count, dims=(2,),
                cell_volume=lambda dx, d: dx * (dx * math.sqrt(3.0) / 2.0)),
    _box_layout("jittered", _box_jittered, "nodes or cells moved by U(-jitter, jitter) dx per "
                "component, face components kept", (_JITTER, _BASE), seeded=True,
                uniform_volumes=True,
                count=lambda n, p: (_nodes_count if p["base"] == "nodes" else _cells_count)(n, p)),
    _box_layout("random", _box_random, "uniform in the box, as many as the nodes", seeded=True,
                uniform_volumes=True, count=_nodes_count),
    _box_layout("ball", stress.ball, "the nodes inside the box's largest inscribed ball (a "
                "disc in 2D): a curved free surface", uniform_volumes=True,
                count=stress.ball_count, limit=stress.ball_limit,
                classifier=stress.ball_classify),
    _box_layout("stretched", stress.stretched, "spacing dx on axis 0, aspect dx on the others",
                (_ASPECT,), uniform_volumes=True, count=stress.stretched_count,
                limit=stress.stretched_limit,
                cell_volume=_no_cell_volume, param_volume=stress.stretched_volume),
    _box_layout("pinched", stress.pinched, "nodes plus twins gap dx from the centre, a face "
                "or a corner node", (GAP, _TWINS), uniform_volumes=True,
                count=stress.pinched_count, limit=stress.pinched_limit),
)
