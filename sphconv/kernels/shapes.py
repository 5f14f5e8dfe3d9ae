"""Smoothing kernels: jitted shape functions and their registry.

Contract
--------
A kernel is the 1D function ``W(r, h) = sigma / h * w(|r| / h)`` with a
natural support ``|r| < kappa * h``.  Each entry of ``KERNELS`` holds two jitted
scalar functions of ``q = |r| / h >= 0``:

* ``w(q)``    the shape, zero for ``q >= kappa``;
* ``dw(q)``   its derivative ``dw/dq``, zero for ``q >= kappa``;

and the constants ``kappa`` (natural support radius in units of h) and
``sigma`` (the 1D normalisation, so that the kernel integrates to one).

Jitted code reaches a kernel through its registry index ``Kernel.kid`` (Numba cannot
cache code that takes jitted functions as arguments across processes).  The index is a
``KernelIndex``: an int to Python; to Numba, one type for every kernel, passed as the
machine address of that kernel's own compiled pair table (``_kernel_table``, compiled
for the index as a literal).  So a routine is compiled once for all kernels with no
kernel's code in it, and each kernel's pair table once, when it is first used (both
cached).  Compiling every kernel into every routine, as before, made each routine's
first compile twice as long; compiling a routine per kernel made a study of several
kernels pay for every routine once per kernel.  One function, ``_shapes``, maps an
index to the two shape functions, straight from ``_KERNEL_LIST``; an index outside
the registry raises ValueError (in jitted code too), never a silent default.
``pair_table`` (what the gradient routines call) goes through it once per block of
particles.

Overriding kappa (the paper's kappa is a parameter) stretches the shape so its
support becomes ``kappa_new * h`` while it still integrates to one::

    W(r, h; kappa_new) = sigma * s / h * w(s |r| / h),   s = kappa / kappa_new

``Kernel.scaled(kappa_new)`` returns ``(qscale, norm) = (s, sigma * s)``; the
gradient methods take exactly these two numbers.

``pair_table`` fills, for a block of particles, the scaled offset and the two shape
values of every unordered pair ``(b, b + k)`` in one vectorisable loop per offset
``k``; the gradient methods read it instead of evaluating the kernel once per ordered
pair (half the evaluations, and a loop that SIMD can run).

To add a kernel, write its two jitted functions and add one ``Kernel`` line to
``_KERNEL_LIST``, both in this file (its position is its index); tests/test_kernels.py
then checks ``pair_table`` for it against ``Kernel.w`` and ``Kernel.dw``, and
tests/reference.py needs its textbook formula.
"""
from __future__ import annotations

import math
import operator
from dataclasses import dataclass

from numba import literally, types, uint64
from numba.extending import overload

from sphconv._jit import JIT_OPTIONS, NativeFunction, call_native, jit
from sphconv.kernels.dims import AddressIndex, ShapeIndex, for_dim, literal_address
from sphconv.util import lookup

__all__ = ["Kernel", "KERNELS", "get_kernel", "pair_table"]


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


_GAUSS_CUT = 3.0
_GAUSS_TAIL = math.exp(-_GAUSS_CUT * _GAUSS_CUT)


@jit
def _gaussian_w(q):
    # Shifted by its value at the cut so that it is continuous there.
    if q >= 3.0:
        return 0.0
    return math.exp(-q * q) - _GAUSS_TAIL


@jit
def _gaussian_dw(q):
    if q >= 3.0:
        return 0.0
    return -2.0 * q * math.exp(-q * q)


class KernelIndex(AddressIndex):
    """A kernel's registry index as jitted code receives it (``Kernel.kid``).

    In Python it is the int (``int(k)``, ``operator.index(k)``, ``k == 0``, hashing).
    Numba types every ``KernelIndex`` alike (``_numba_type_``) and passes it as the
    machine address of the pair table compiled for this kernel alone (``address``):
    a routine is compiled once for all kernels, with no kernel's code in it, and each
    kernel's pair table once, the first time it is used (both are cached).  The first
    routine call with a kernel not ``loaded`` spends about 0.5 s compiling its table,
    or a hundredth of a second loading it from the cache.
    """

    __slots__ = ()

    def _compile_address(self) -> int:
        return _table_address(self._value)


_UNKNOWN = "unknown kernel index: not a position of kernels._KERNEL_LIST"


def _shapes(k: int):
    """``(w, dw)``, the shape functions of the kernel at registry index ``k``, or None
    for an index outside the registry: the one place that maps an index to functions."""
    k = operator.index(k)
    return (_KERNEL_LIST[k].w, _KERNEL_LIST[k].dw) if 0 <= k < len(_KERNEL_LIST) else None


@jit(inline=True)
def _fill_rows(x, h, qscale, c0, c1, kmax, S, Wt, Dt, w, dw, with_w):
    """Rows k = 0..kmax of the pair table for the bases b in [c0, c1) (see pair_table)."""
    n = uint64(x.size)
    ncol = uint64(c1 - c0)
    first = uint64(c0)
    # row k = 0 (each particle with itself): s = (x_b - x_b) / h = +0 for finite x,
    # the same values for every b
    s0 = (x[first] - x[first]) / h
    w0 = w(abs(s0) * qscale) if with_w else 0.0
    dw0 = dw(abs(s0) * qscale)
    for b in range(ncol):
        S[b] = s0
        Dt[b] = dw0
        if with_w:
            Wt[b] = w0
    for k in range(uint64(1), uint64(kmax) + uint64(1)):
        row = k * ncol
        stop = min(uint64(c1), n - k) if k < n else first
        for b in range(first, stop):
            s = (x[b] - x[b + k]) / h
            q = abs(s) * qscale
            # values first, then the stores: a store between the two evaluations makes
            # LLVM split it into masked stores per branch of w, which are slow
            wv = w(q) if with_w else 0.0
            dv = dw(q)
            S[row + (b - first)] = s
            Dt[row + (b - first)] = dv
            if with_w:
                Wt[row + (b - first)] = wv


def _fill(kid, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
    """``_fill_rows`` with the shape functions of kernel ``kid``; ValueError for an
    index outside the registry.  This body runs under NUMBA_DISABLE_JIT; jitted code
    gets ``_fill_jit``."""
    shapes = _shapes(kid)
    if shapes is None:
        raise ValueError(_UNKNOWN)
    _fill_rows(x, h, qscale, c0, c1, kmax, S, Wt, Dt, shapes[0], shapes[1], with_w)


def _shape_w(k):
    """The ``w`` of the kernel at registry index ``k``; jitted, for a literal ``k``."""
    return _shapes(k)[0]


def _shape_dw(k):
    """The ``dw`` of the kernel at registry index ``k``; jitted, for a literal ``k``."""
    return _shapes(k)[1]


def _shape_jit(which):
    """The overload of ``_shape_w`` (``which`` 0) or ``_shape_dw`` (1): for a literal
    index, that kernel's function itself, as a value."""
    def typer(k):
        if isinstance(k, types.IntegerLiteral) and _shapes(k.literal_value) is not None:
            fn = _shapes(k.literal_value)[which]
            return lambda k: fn
    return typer


overload(_shape_w, prefer_literal=True)(_shape_jit(0))
overload(_shape_dw, prefer_literal=True)(_shape_jit(1))


@jit(wrappers=False)
def _kernel_table(kid, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
    """``pair_table`` compiled for one kernel (``kid`` a literal), both ``with_w``
    variants in it: what a ``KernelIndex`` points at (``_table_address``)."""
    w = _shape_w(kid)
    dw = _shape_dw(kid)
    if with_w:
        _fill_rows(x, h, qscale, c0, c1, kmax, S, Wt, Dt, w, dw, True)
    else:
        _fill_rows(x, h, qscale, c0, c1, kmax, S, Wt, Dt, w, dw, False)


# The argument types of _kernel_table after kid (a literal, passed as an int64 and not
# read): Numba's type of every KernelIndex is the address of a function of these.
_ARRAY = types.Array(types.float64, 1, "C")
_TABLE_ARGS = (_ARRAY, types.float64, types.float64, types.int64, types.int64, types.int64,
               _ARRAY, _ARRAY, _ARRAY, types.boolean)
KernelIndex._numba_type_ = NativeFunction((types.int64, *_TABLE_ARGS))


def _table_address(k: int) -> int:
    """Address of the native code of ``_kernel_table`` for kernel ``k`` (a literal),
    compiled on first use or loaded from the cache."""
    return literal_address(_kernel_table, k, _TABLE_ARGS)


@overload(_fill, prefer_literal=True, jit_options=JIT_OPTIONS)
def _fill_jit(kid, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
    """Jitted ``_fill``, chosen while typing.

    * a ``KernelIndex``: the kernel's own compiled table, through its address
      (``call_native``), so the caller holds no kernel's code;
    * a literal index: ``_kernel_table`` for it, called directly; an index outside the
      registry raises ValueError when run, as the Python body does;
    * a plain int: retried as a literal (``literally``).  That works, but Numba re-types
      such a call every time, so pass ``Kernel.kid``.
    """
    if isinstance(kid, NativeFunction):
        def by_address(kid, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
            call_native(kid, 0, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w)
        return by_address
    if not isinstance(kid, types.IntegerLiteral):
        return lambda kid, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w: literally(kid)
    if _shapes(kid.literal_value) is None:
        def unknown(kid, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
            raise ValueError(_UNKNOWN)
        return unknown

    def direct(kid, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
        _kernel_table(kid, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w)
    return direct


@jit
def pair_table(kid, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
    """Shape values of the unordered pairs (b, b + k), b in [c0, c1), 0 <= k <= kmax.

    With ``ncol = c1 - c0`` and ``e = k * ncol + (b - c0)`` it writes
    ``S[e] = (x[b] - x[b + k]) / h``, ``Dt[e] = dw(|S[e]| qscale)`` and, if
    ``with_w``, ``Wt[e] = w(|S[e]| qscale)`` for every ``b + k < x.size``: exactly the
    numbers the per-pair formula gives, since ``x_i - x_j = -(x_j - x_i)`` in floating
    point (x finite, as validated by the API).  ``kid`` is ``Kernel.kid``: the kernel is
    chosen when the call is compiled (``_fill``), not in the loops.  ValueError for an
    index outside the registry.
    """
    _fill(kid, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w)


@dataclass(frozen=True)
class Kernel:
    """A registered smoothing kernel (see the module docstring for the contract)."""

    name: str
    w: object
    dw: object
    kappa: float
    sigma: float
    note: str
    #: Registry index, a ``KernelIndex`` (what jitted code receives), set by the registry.
    kid: KernelIndex | int = -1
    #: Spatial dimension of ``w``, ``dw`` and ``sigma`` (``for_dim``; 1 in the registry).
    dim: int = 1
    #: The shape's index for the cells engine, a ``kernels_nd.ShapeIndex``.
    sid: ShapeIndex | int = -1

    def scaled(self, kappa: float | None = None) -> tuple[float, float]:
        """Return ``(qscale, norm)`` for support ``kappa * h`` (default: natural):
        ``(s, sigma s^dim)`` with ``s = kappa_natural / kappa``."""
        if kappa is None:
            return 1.0, self.sigma
        s = self.kappa / float(kappa)
        return s, self.sigma * s ** self.dim

    def for_dim(self, d: int) -> "Kernel":
        """This kernel in ``d`` dimensions (``sphconv.kernels.dims``): its d-dimensional
        normalisation, and for the Wendland kernels their d >= 2 shape."""
        return for_dim(self, d)

    def value_nd(self, r, h, kappa=None) -> float:
        """W(r, h) for an offset vector ``r`` of length ``dim``, in plain Python (slow)."""
        s, norm = self.scaled(kappa)
        dist = math.sqrt(sum(float(c) * float(c) for c in r))
        return norm / h ** self.dim * self.w(dist / h * s)

    def gradient_nd(self, r, h, kappa=None):
        """grad W(r, h) with respect to the first particle's position (r = x_i - x_j),
        a list of ``dim`` floats, zero at r = 0; plain Python (slow)."""
        s, norm = self.scaled(kappa)
        dist = math.sqrt(sum(float(c) * float(c) for c in r))
        if dist == 0.0:
            return [0.0] * len(r)
        g = norm * s / h ** (self.dim + 1) * self.dw(dist / h * s)
        return [g * float(c) / dist for c in r]

    def value(self, r, h, kappa=None):
        """W(r, h) in plain Python (slow; for tests and plots)."""
        s, norm = self.scaled(kappa)
        return norm / h * self.w(abs(r) / h * s)

    def derivative(self, r, h, kappa=None):
        """dW/dr in plain Python (slow; for tests and plots)."""
        s, norm = self.scaled(kappa)
        sign = 1.0 if r > 0 else (-1.0 if r < 0 else 0.0)
        return norm * s / (h * h) * self.dw(abs(r) / h * s) * sign


_KERNEL_LIST = (
        Kernel("cubic_spline", _cubic_w, _cubic_dw, 2.0, 2.0 / 3.0,
               "M4 cubic B-spline (the paper's kernel)"),
        Kernel("quintic_spline", _quintic_w, _quintic_dw, 3.0, 1.0 / 120.0,
               "M6 quintic B-spline"),
        Kernel("wendland_c2", _wendland_c2_w, _wendland_c2_dw, 2.0, 5.0 / 8.0,
               "Wendland C2, 1D form (1-q/2)^3 (1+3q/2)"),
        Kernel("wendland_c4", _wendland_c4_w, _wendland_c4_dw, 2.0, 3.0 / 4.0,
               "Wendland C4, 1D form"),
        Kernel("wendland_c6", _wendland_c6_w, _wendland_c6_dw, 2.0, 55.0 / 64.0,
               "Wendland C6, 1D form"),
        Kernel("gaussian", _gaussian_w, _gaussian_dw, _GAUSS_CUT,
               1.0 / (math.sqrt(math.pi) * math.erf(_GAUSS_CUT) - 2.0 * _GAUSS_CUT * _GAUSS_TAIL),
               "exp(-q^2) - exp(-9), cut at q = 3 and renormalised"),
)
# Jitted code reaches a kernel through its position here, as a KernelIndex (see the
# module docstring).
KERNELS: dict[str, Kernel] = {
    k.name: Kernel(k.name, k.w, k.dw, k.kappa, k.sigma, k.note, KernelIndex(kid), 1,
                   ShapeIndex(kid))
    for kid, k in enumerate(_KERNEL_LIST)
}


def get_kernel(name: str) -> Kernel:
    """Look a kernel up by name; ValueError names the allowed ones."""
    return lookup(KERNELS, name, "kernel")
