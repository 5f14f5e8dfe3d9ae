"""sphconv: convergence benchmarks of corrected SPH kernels and kernel gradients.

The public API: ``gradient`` (one call: validate, prepare, evaluate), ``prepare`` and
``run_prepared`` (prepare particles and neighbours once as a ``Prepared``, then evaluate
any method or field on them), ``GradientResult``, ``make_particles``, and the registries
``KERNELS``, ``METHODS``, ``LAYOUTS`` with their lookups.  Conventions and formulas:
docs/conventions.md.
"""
from sphconv.api import (DEFAULT_COND_LIMIT, GradientResult, Prepared, gradient, prepare,
                         run_prepared)
from sphconv.kernels import KERNELS, get_kernel
from sphconv.methods import METHODS
from sphconv.plugin.run import get_method
from sphconv.neighbours import windows
from sphconv.particles.line import LAYOUTS, make_particles
from sphconv.particles.box import LAYOUTS_ND
from sphconv.particles.files import load_particles
from sphconv.fields.user import check_function

__version__ = "0.1.0"
__all__ = ["gradient", "prepare", "run_prepared", "Prepared", "GradientResult",
           "DEFAULT_COND_LIMIT", "KERNELS", "get_kernel", "METHODS", "get_method", "windows",
           "LAYOUTS", "LAYOUTS_ND", "make_particles", "load_particles", "check_function"]
