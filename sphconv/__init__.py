"""sphconv: convergence benchmarks of corrected SPH kernels and kernel gradients.

The public API: ``gradient`` (one call: validate, prepare, evaluate), ``prepare`` and
``run_prepared`` (prepare particles and neighbours once as a ``Prepared``, then evaluate
any method or field on them), ``GradientResult``, ``make_particles``, and the registries
``KERNELS``, ``METHODS``, ``LAYOUTS`` with their lookups.  Conventions and formulas:
docs/conventions.md.

``LAYOUTS`` and ``LAYOUTS_ND`` are read-only, live views of the one layout registry,
``sphconv.particles.LAYOUTS`` (name -> entry, each saying its dims), kept as they were
before it: ``LAYOUTS`` the layouts built in 1D (so that ``for name in LAYOUTS:
make_particles(name, a, b, dx)`` builds each), ``LAYOUTS_ND`` those built in d >= 2,
name -> their :class:`sphconv.particles.Layout` in that dimension.
"""
from sphconv.api import (DEFAULT_COND_LIMIT, GradientResult, Prepared, gradient, prepare,
                         run_prepared)
from sphconv.kernels import KERNELS, get_kernel
from sphconv.methods import METHODS
from sphconv.plugin.run import get_method
from sphconv.neighbours import windows
from sphconv.particles import LAYOUTS_ND, layouts_in, load_particles, make_particles
from sphconv.fields.user import check_function

#: The layouts built in 1D: a view of sphconv.particles.LAYOUTS (see above).
LAYOUTS = layouts_in(1)

__version__ = "0.1.0"
__all__ = ["gradient", "prepare", "run_prepared", "Prepared", "GradientResult",
           "DEFAULT_COND_LIMIT", "KERNELS", "get_kernel", "METHODS", "get_method", "windows",
           "LAYOUTS", "LAYOUTS_ND", "make_particles", "load_particles", "check_function"]
