"""The operations the test functions are built from, chosen so that their values are the
same on every machine: whole powers by repeated multiplication and the C library's
sin, cos, exp and tanh, one call per element.

Contract
--------
* :func:`ipow` ``(r, p)``: ``r**p`` for a whole ``p >= 0`` by products from the left.
* :func:`libm` ``(kind, a)``: sin, cos, exp or tanh (:data:`SIN`, :data:`COS`,
  :data:`EXP`, :data:`TANH`) of every element of ``a`` through the C library, a new
  float64 array of ``a``'s shape (:func:`libm_loop` is the jitted loop behind it).

The same values on every machine
--------------------------------
NumPy picks SIMD code for many float64 ufuncs at run time from the CPU's instruction
sets (``np.power``, ``np.sin``, ``np.cos``, ``np.exp``, ``np.tanh`` among them; AVX-512
CPUs get their own versions), and those are not the C library's functions: on an
AVX-512 CPU ``np.power(x - 1, 3)`` differed from ``pow`` in 488 of the 20481 values of
the paper's finest level, and ``np.exp`` / ``np.tanh`` from ``exp`` / ``tanh`` in 5% /
27% of random arguments in [-5, 5].  The evaluators here therefore use only:

* IEEE-754 float64 ``+ - * /``, one NumPy ufunc each (never fused into an FMA).  Each
  is correctly rounded, so its result does not depend on the CPU, the SIMD width, the
  compiler or the library: **machine-independent**.
* Whole-number powers by repeated multiplication from the left (``ipow``):
  ``r^0 = 1``, ``r^1 = r``, ``r^p = (((r * r) * r) ...) * r`` with p - 1 products.
  ``power`` evaluates ``r = x - c``, f as ``scale * r^p + offset`` and f' as
  ``(scale * p) * r^(p-1)``, in that order; ``poly`` evaluates f and f' together by
  Horner's scheme (``d = d * r + f; f = f * r + coeffs[k]`` from the top coefficient).
  Multiplication and addition only: **machine-independent**.
* ``sin``, ``cos``, ``exp``, ``tanh`` through the C library's scalar functions, one call
  per element (``libm``: a jitted loop over ``math.sin`` etc., which Numba compiles to
  calls of libm with fastmath off; the same loop run by the interpreter if Numba uses
  Intel SVML, which would vectorise it into SVML's own functions, see :data:`SVML`).  The
  arguments (``k x + phase``, ``k (x - c)``, ``(x - c) / width``) and everything after
  the call are IEEE arithmetic as above.  These values are **the same for the same C
  library on CPUs with the same FMA support**, not beyond: libm's functions are not
  correctly rounded everywhere (glibc 2.36's tanh is not in 5% of arguments in
  [-10, 10]), another libm or version may round differently, and glibc chooses at load time
  between builds of sin, cos, exp and expm1 (behind tanh) for CPUs with and without
  FMA + AVX2 -- with that choice forced to the non-FMA build, glibc 2.36 gave different
  sin, cos, exp and tanh in 170 to 296 of 400000 arguments.  The manifest records the
  C library (``libc``), the CPU's flags (``cpu_flags``, ``fma`` and ``avx2`` among them)
  and ``numba_svml``, see ``sphconv.results.machine``.

So ``power`` and ``poly`` -- every 1D function of the paper study -- give the same bits on
every IEEE-754 machine; ``sin``, ``exp`` and ``tanh`` give the same bits for a given C
library on x86-64 CPUs with FMA and AVX2 (most made since 2015, every AVX-512 CPU).
tests/test_fields.py pins values of each.
"""
from __future__ import annotations

import math

import numpy as np

from sphconv._jit import jit, numba_svml

__all__ = ["ipow", "libm", "libm_loop", "SIN", "COS", "EXP", "TANH", "SVML"]

#: True when Numba vectorises loops of math functions with Intel SVML (its ``_ha``
#: variants with fastmath off), which are not libm; :func:`libm` then runs its loop in
#: the interpreter, which calls libm once per element.
SVML = numba_svml()

#: The functions of :func:`libm`.
SIN, COS, EXP, TANH = 0, 1, 2, 3


def ipow(r, p: int):
    """``r**p`` for a whole number ``p >= 0``: ``1``, ``r``, or ``(((r * r) * r) ...) * r``
    (p - 1 products from the left, each correctly rounded), never ``np.power``."""
    if p == 0:
        return np.ones_like(r)
    out = r
    for _ in range(p - 1):
        out = out * r
    return out


@jit
def _libm_one(kind, v):
    """sin, cos, exp or tanh (``kind`` 0, 1, 2, 3) of one float64: one C-library call."""
    if kind == 0:
        return math.sin(v)
    if kind == 1:
        return math.cos(v)
    if kind == 2:
        return math.exp(v)
    if kind == 3:
        return math.tanh(v)
    raise ValueError("unknown function index (0 sin, 1 cos, 2 exp, 3 tanh)")


@jit
def libm_loop(kind, a, out):
    """``out[i] = g(a[i])`` for the function ``kind`` of ``_libm_one``, element by element."""
    for i in range(a.size):
        out[i] = _libm_one(kind, a[i])


def libm(kind: int, a):
    """Apply sin, cos, exp or tanh (:data:`SIN` ... :data:`TANH`) element by element
    through the C library; returns a new float64 array of the shape of ``a``."""
    a = np.asarray(a, dtype=np.float64)
    flat = np.ascontiguousarray(a).reshape(-1)
    out = np.empty_like(flat)
    loop = getattr(libm_loop, "py_func", libm_loop) if SVML else libm_loop
    loop(kind, flat, out)
    return out.reshape(a.shape)
