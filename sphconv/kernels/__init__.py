"""Smoothing kernels in d = 1, 2, 3 dimensions: one registry whatever the dimension.

Contract
--------
A kernel is ``W(r, h) = sigma_d / h^d * w_d(|r| / h)`` with natural support
``kappa * h``; its ``Kernel`` record (``registry``) holds ``kappa`` and, per dimension,
the normalisation ``sigma_d``, the jitted shape ``(w_d, dw_d)`` and the ``KernelIndex``
through which jitted code reaches that shape.  ``KERNELS`` holds each record viewed in
1D and ``Kernel.for_dim(d)`` views it in d; ``Kernel.scaled(kappa)`` gives the two
numbers ``(qscale, norm)`` every routine takes.  The engines evaluate kernels only
through an index: ``pair_table`` (the line engine's table of unordered pairs) and
``shape_eval`` (the cells engine's batched evaluation), both in ``index``.

Modules
-------
* ``shapes``     the jitted shape functions and ``SHAPES``, every shape by index;
* ``normalise``  ``SIGMA``, the normalisations per kernel and dimension;
* ``index``      ``KernelIndex``, ``pair_table``, ``shape_eval``;
* ``registry``   ``Kernel``, ``KERNELS``, ``get_kernel``, ``DIMS``.

Exports ``Kernel``, ``KERNELS``, ``get_kernel``, ``DIMS``, ``KernelIndex``,
``pair_table`` and ``shape_eval``.
"""
from sphconv.kernels.index import KernelIndex, pair_table, shape_eval
from sphconv.kernels.registry import DIMS, KERNELS, Kernel, get_kernel

__all__ = ["Kernel", "KERNELS", "get_kernel", "DIMS", "KernelIndex", "pair_table", "shape_eval"]
