"""The kernels' shape functions ``w(q)`` and ``dw(q) = dw/dq``, jitted, and the table of
every shape jitted code can reach.

Contract
--------
Each shape is a pair of jitted scalar functions of ``q = |r| / h >= 0``: ``w(q)``, zero
for ``q >= kappa``, and its derivative ``dw(q)``, zero for ``q >= kappa``.  A kernel
(``sphconv.kernels.registry.Kernel``) uses one shape per dimension: the 1D shapes below
serve d = 1, and d = 2, 3 for the splines and the Gaussian; the Wendland kernels have a
second shape for d >= 2 (docs/conventions.md, the d-dimensional kernels):

* C2 ``(1 - q/2)^4 (2q + 1)``;
* C4 ``(1 - q/2)^6 (35/12 q^2 + 3q + 1)``;
* C6 ``(1 - q/2)^8 (4q^3 + 25/4 q^2 + 4q + 1)``.

``SHAPES`` lists every shape by its kernel index (``sphconv.kernels.index``): the 1D
shapes in the registry's order (so a kernel's index in 1D is its position in
``sphconv.KERNELS``), then the d >= 2 Wendland shapes.  ``shape_of(k)`` maps an index to
its pair, or None outside the table: the one place that does.

The Gaussian ``exp(-q^2) - exp(-9)`` is shifted by its value at the cut ``q = 3`` so
that it is continuous there (``GAUSS_CUT``, ``GAUSS_TAIL``).
"""
from __future__ import annotations

import math
import operator

from sphconv._jit import jit

__all__ = ["SHAPES", "shape_of", "GAUSS_CUT", "GAUSS_TAIL", "ND_SHAPES"]

@jit
def _cubic_w(q):
    if q < 1.0:
        return 1.0 - 1.5 * q * q + 0.75 * q * q * q
    if q < 2.0:
        t = 2.0 - q
        return 0.25 * t * t * t
    return 0.0


@jit
def _cubic_dw(q):
    if q < 1.0:
        return -3.0 * q + 2.25 * q * q
    if q < 2.0:
        t = 2.0 - q
        return -0.75 * t * t
    return 0.0


@jit
def _quintic_w(q):
    if q >= 3.0:
        return 0.0
    t3 = 3.0 - q
    v = t3 * t3 * t3 * t3 * t3
    if q < 2.0:
        t2 = 2.0 - q
        v -= 6.0 * t2 * t2 * t2 * t2 * t2
        if q < 1.0:
            t1 = 1.0 - q
            v += 15.0 * t1 * t1 * t1 * t1 * t1
    return v


@jit
def _quintic_dw(q):
    if q >= 3.0:
        return 0.0
    t3 = 3.0 - q
    v = t3 * t3 * t3 * t3
    if q < 2.0:
        t2 = 2.0 - q
        v -= 6.0 * t2 * t2 * t2 * t2
        if q < 1.0:
            t1 = 1.0 - q
            v += 15.0 * t1 * t1 * t1 * t1
    return -5.0 * v


# Wendland functions for d = 1, written in s = q / 2 on the support q < 2.
@jit
def _wendland_c2_w(q):
    if q >= 2.0:
        return 0.0
    s = 0.5 * q
    t = 1.0 - s
    return t * t * t * (1.0 + 3.0 * s)


@jit
def _wendland_c2_dw(q):
    if q >= 2.0:
        return 0.0
    s = 0.5 * q
    t = 1.0 - s
    return -6.0 * s * t * t


@jit
def _wendland_c4_w(q):
    if q >= 2.0:
        return 0.0
    s = 0.5 * q
    t = 1.0 - s
    t2 = t * t
    return t2 * t2 * t * (1.0 + 5.0 * s + 8.0 * s * s)


@jit
def _wendland_c4_dw(q):
    if q >= 2.0:
        return 0.0
    s = 0.5 * q
    t = 1.0 - s
    t2 = t * t
    return -7.0 * s * (1.0 + 4.0 * s) * t2 * t2


@jit
def _wendland_c6_w(q):
    if q >= 2.0:
        return 0.0
    s = 0.5 * q
    t = 1.0 - s
    t2 = t * t
    t4 = t2 * t2
    return t4 * t2 * t * (1.0 + s * (7.0 + s * (19.0 + 21.0 * s)))


@jit
def _wendland_c6_dw(q):
    if q >= 2.0:
        return 0.0
    s = 0.5 * q
    t = 1.0 - s
    t2 = t * t
    return -3.0 * s * t2 * t2 * t2 * (3.0 + s * (18.0 + 35.0 * s))


#: Where the Gaussian is cut, and its value there (subtracted from it).
GAUSS_CUT = 3.0
GAUSS_TAIL = math.exp(-GAUSS_CUT * GAUSS_CUT)


@jit
def _gaussian_w(q):
    # Shifted by its value at the cut so that it is continuous there.
    if q >= 3.0:
        return 0.0
    return math.exp(-q * q) - GAUSS_TAIL


@jit
def _gaussian_dw(q):
    if q >= 3.0:
        return 0.0
    return -2.0 * q * math.exp(-q * q)


# ----------------------------------------------- Wendland functions for d >= 2, q < 2
@jit
def _wc2_w(q):
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    t2 = t * t
    return t2 * t2 * (2.0 * q + 1.0)


@jit
def _wc2_dw(q):
    # d/dq (1 - q/2)^4 (2q + 1) = -5 q (1 - q/2)^3
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    return -5.0 * q * t * t * t


@jit
def _wc4_w(q):
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    t2 = t * t
    return t2 * t2 * t2 * (35.0 / 12.0 * q * q + 3.0 * q + 1.0)


@jit
def _wc4_dw(q):
    # d/dq (1 - q/2)^6 (35/12 q^2 + 3q + 1) = -(14/3) q (1 + 5q/2) (1 - q/2)^5
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    t2 = t * t
    return -14.0 / 3.0 * q * (1.0 + 2.5 * q) * t2 * t2 * t


@jit
def _wc6_w(q):
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    t2 = t * t
    t4 = t2 * t2
    return t4 * t4 * (((4.0 * q + 6.25) * q + 4.0) * q + 1.0)


@jit
def _wc6_dw(q):
    # d/dq (1 - q/2)^8 (4q^3 + 25/4 q^2 + 4q + 1) = -(11/2) q (1 + 7q/2 + 4q^2) (1 - q/2)^7
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    t2 = t * t
    t4 = t2 * t2
    return -5.5 * q * ((4.0 * q + 3.5) * q + 1.0) * t4 * t2 * t


#: The d >= 2 shapes of the kernels whose shape changes with the dimension, by name.
ND_SHAPES = {"wendland_c2": (_wc2_w, _wc2_dw), "wendland_c4": (_wc4_w, _wc4_dw),
             "wendland_c6": (_wc6_w, _wc6_dw)}

#: Every shape by kernel index: the 1D shapes in registry order (cubic_spline,
#: quintic_spline, wendland_c2, wendland_c4, wendland_c6, gaussian), then ``ND_SHAPES``.
SHAPES = ((_cubic_w, _cubic_dw), (_quintic_w, _quintic_dw),
          (_wendland_c2_w, _wendland_c2_dw), (_wendland_c4_w, _wendland_c4_dw),
          (_wendland_c6_w, _wendland_c6_dw), (_gaussian_w, _gaussian_dw),
          *ND_SHAPES.values())


def shape_of(k):
    """``(w, dw)`` of kernel index ``k`` (an int or a ``KernelIndex``), or None for an
    index outside ``SHAPES``."""
    k = operator.index(k)
    return SHAPES[k] if 0 <= k < len(SHAPES) else None
