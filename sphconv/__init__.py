"""sphconv: convergence benchmarks of corrected SPH kernels and kernel gradients."""
from .api import DEFAULT_COND_LIMIT, GradientResult, gradient, prepare
from .kernels import KERNELS, get_kernel
from .methods import METHODS, get_method
from .neighbours import windows
from .particles import LAYOUTS, make_particles

__version__ = "0.1.0"
__all__ = ["gradient", "prepare", "GradientResult", "DEFAULT_COND_LIMIT", "KERNELS",
           "get_kernel", "METHODS", "get_method", "windows", "LAYOUTS", "make_particles"]
