"""Particle sets: the layouts sphconv builds, in 1, 2 and 3 dimensions, and the user's files.

Contract
--------
``make_particles(layout, a, b, dx, *, dim=1, seed=0, volumes=None, h=None, kernel=...,
kappa=None, **params)`` returns ``(x, volume)``: float64 positions, shape (N,) in 1D
(strictly increasing inside [a, b]) or (N, dim) in 2D and 3D (inside the closed box),
and float64 volumes (N,), every one > 0.  Every argument is checked before anything is
built; a failure is a ValueError naming the argument and what is allowed.
``load_particles(path, dim=None, domain=None)`` reads and validates a user's set.

:data:`LAYOUTS` is the one registry: name -> :class:`LayoutEntry`, whose ``dims`` say
the dimensions the layout supports and whose ``form(dim)`` is the :class:`Layout` built
there (the interval form in 1D, a box form in 2D and 3D; a name such as ``nodes`` has
both).  It is filled here, in this order, from :data:`sphconv.particles.interval.FORMS`
and :data:`sphconv.particles.box.FORMS`.  ``get_layout(name, dim)`` gives a form, or a
ValueError naming the dimensions the layout supports.

For the API of before the one registry: :data:`LAYOUTS_ND` is a read-only, live view of
the layouts supporting d >= 2 (name -> their box form), and ``sphconv.LAYOUTS`` the
view of those supporting d = 1 (``layouts_in(1)``): a loop over it builds every layout
in 1D, as it always did.

Modules
-------
* :mod:`~sphconv.particles.registry`: :class:`Layout`, :class:`LayoutEntry`,
  :class:`LayoutParam`, :data:`LAYOUTS`, :func:`get_layout`, :func:`make_particles`,
  :func:`layout_param_defaults` (the layout keys of a study file).
* :mod:`~sphconv.particles.spacing`: ``dim``, the box and :func:`n_intervals` (the whole
  number of intervals of dx, per axis), :class:`SpacingTooFine`.
* :mod:`~sphconv.particles.interval`: the 1D layouts; :mod:`~sphconv.particles.box`: the
  layouts in a box; :mod:`~sphconv.particles.stress`: the arithmetic of the box's
  stress layouts (ball, stretched, pinched).
* :mod:`~sphconv.particles.volumes`: the volume rules (uniform, voronoi, shepard).
* :mod:`~sphconv.particles.files`: particle files (CSV, Parquet, NPZ);
  :mod:`~sphconv.config.particle_files`: a study scene on such files.

Imports run one way: spacing and volumes <- registry <- interval <- stress <- box <-
this package (which registers); files <- config.particle_files (a scene on files).
"""
from sphconv.particles import box, interval
from sphconv.particles.files import load_particles
from sphconv.particles.registry import (LAYOUTS, Layout, LayoutEntry, LayoutParam,
                                        describe_layout_params, get_layout,
                                        layout_param_defaults, layouts_in, make_particles,
                                        register)
from sphconv.particles.spacing import DIMS, SpacingTooFine, box as box_ends, check_dim, n_intervals
from sphconv.particles.volumes import shepard_volumes, voronoi_volumes

__all__ = ["LAYOUTS", "LAYOUTS_ND", "Layout", "LayoutEntry", "LayoutParam", "DIMS",
           "SpacingTooFine", "make_particles", "load_particles", "get_layout", "layouts_in",
           "register", "layout_param_defaults", "describe_layout_params", "n_intervals",
           "check_dim", "box_ends", "shepard_volumes", "voronoi_volumes"]

#: The registry's order: each filtered view keeps the order its dimension always had.
_ORDER = ("nodes", "cells", "hex", "jittered", "graded", "random", "ball", "stretched",
          "pinched")


def _fill() -> None:
    forms = [*interval.FORMS, *box.FORMS]
    for name in _ORDER:
        for form in forms:
            if form.name == name:
                register(form)
    missing = {f.name for f in forms} - set(LAYOUTS)
    if missing:
        raise RuntimeError(f"layouts {sorted(missing)} are not in _ORDER")


_fill()

#: A read-only, live view of :data:`LAYOUTS`: the layouts supporting d >= 2, name -> box
#: form (kept for the API of before the one registry, as ``sphconv.LAYOUTS_ND``).
LAYOUTS_ND = layouts_in(2, 3)
