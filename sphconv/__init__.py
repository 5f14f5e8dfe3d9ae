"""sphconv: convergence benchmarks of corrected SPH kernels and kernel gradients.

The public API: ``gradient`` (one call: validate, prepare, evaluate), ``prepare`` and
``run_prepared`` (prepare particles and neighbours once as a ``Prepared``, then evaluate
any method or field on them), ``GradientResult``, ``make_particles``, and the registries
``KERNELS``, ``METHODS``, ``LAYOUTS`` with their lookups.  Conventions and formulas:
docs/conventions.md.
"""
from .api import DEFAULT_COND_LIMIT, GradientResult, Prepared, gradient, prepare, run_prepared
from .kernels import KERNELS, get_kernel
from .methods import METHODS, get_method
from .neighbours import windows
from .particles import LAYOUTS, make_particles
from .particles_nd import LAYOUTS_ND
from .particle_files import load_particles
from .user_fields import check_function

__version__ = "0.1.0"
__all__ = ["gradient", "prepare", "run_prepared", "Prepared", "GradientResult",
           "DEFAULT_COND_LIMIT", "KERNELS", "get_kernel", "METHODS", "get_method", "windows",
           "LAYOUTS", "LAYOUTS_ND", "make_particles", "load_particles", "check_function"]
