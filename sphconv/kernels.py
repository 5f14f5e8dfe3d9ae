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

Jitted code reaches a shape through the kernel's index ``kid`` in the registry (Numba
cannot cache code that takes jitted functions as arguments across processes).  One
jitted helper, ``_with_shapes``, maps an index to the two functions, with one branch
per kernel; an index with no branch raises ValueError (in jitted code too), never a
silent default.  ``pair_table`` (what the gradient routines call) goes through it once
per block of particles.

Overriding kappa (the paper's kappa is a parameter) stretches the shape so its
support becomes ``kappa_new * h`` while it still integrates to one::

    W(r, h; kappa_new) = sigma * s / h * w(s |r| / h),   s = kappa / kappa_new

``Kernel.scaled(kappa_new)`` returns ``(qscale, norm) = (s, sigma * s)``; the
gradient methods take exactly these two numbers.

``pair_table`` fills, for a block of particles, the scaled offset and the two shape
values of every unordered pair ``(b, b + k)`` in one vectorisable loop per offset
``k``; the gradient methods read it instead of evaluating the kernel once per ordered
pair (half the evaluations, and a loop free of the ``kid`` branch that SIMD can run).

To add a kernel, write its two jitted functions, add one ``Kernel`` line to
``_KERNEL_LIST`` and one branch to ``_with_shapes`` (same position), all in this file;
tests/test_kernels.py then checks ``pair_table`` for it against ``Kernel.w`` and
``Kernel.dw``, and tests/reference.py needs its textbook formula.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from numba import uint64

from ._jit import jit
from .util import lookup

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


@jit(inline=True)
def _with_shapes(kid, use, args):
    """``use(w, dw, args)`` with the shape functions of the kernel of registry index
    ``kid``: the one place that maps an index to functions.

    One branch per entry of ``_KERNEL_LIST``, in its order; an index without a branch
    raises ValueError, so a kernel added to the registry but not here fails loudly
    (tests/test_kernels.py runs ``pair_table`` for every registered kernel) instead of
    computing another kernel's values.
    """
    if kid == 0:
        return use(_cubic_w, _cubic_dw, args)
    elif kid == 1:
        return use(_quintic_w, _quintic_dw, args)
    elif kid == 2:
        return use(_wendland_c2_w, _wendland_c2_dw, args)
    elif kid == 3:
        return use(_wendland_c4_w, _wendland_c4_dw, args)
    elif kid == 4:
        return use(_wendland_c6_w, _wendland_c6_dw, args)
    elif kid == 5:
        return use(_gaussian_w, _gaussian_dw, args)
    else:
        raise ValueError("unknown kernel index: no branch in kernels._with_shapes")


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


@jit(inline=True)
def _use_fill(w, dw, args):
    x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w = args
    if with_w:
        _fill_rows(x, h, qscale, c0, c1, kmax, S, Wt, Dt, w, dw, True)
    else:
        _fill_rows(x, h, qscale, c0, c1, kmax, S, Wt, Dt, w, dw, False)


@jit
def pair_table(kid, x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w):
    """Shape values of the unordered pairs (b, b + k), b in [c0, c1), 0 <= k <= kmax.

    With ``ncol = c1 - c0`` and ``e = k * ncol + (b - c0)`` it writes
    ``S[e] = (x[b] - x[b + k]) / h``, ``Dt[e] = dw(|S[e]| qscale)`` and, if
    ``with_w``, ``Wt[e] = w(|S[e]| qscale)`` for every ``b + k < x.size``: exactly the
    numbers the per-pair formula gives, since ``x_i - x_j = -(x_j - x_i)`` in floating
    point (x finite, as validated by the API).  The kernel branch is taken once per
    call, outside the loops.  ValueError for an index with no kernel.
    """
    _with_shapes(kid, _use_fill, (x, h, qscale, c0, c1, kmax, S, Wt, Dt, with_w))


@dataclass(frozen=True)
class Kernel:
    """A registered smoothing kernel (see the module docstring for the contract)."""

    name: str
    w: object
    dw: object
    kappa: float
    sigma: float
    note: str
    kid: int = -1  # registry index (the branch of _with_shapes), set by the registry

    def scaled(self, kappa: float | None = None) -> tuple[float, float]:
        """Return ``(qscale, norm)`` for support ``kappa * h`` (default: natural)."""
        if kappa is None:
            return 1.0, self.sigma
        s = self.kappa / float(kappa)
        return s, self.sigma * s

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
# Jitted code cannot cache calls through function arguments across processes, so
# the kernels reach it as an index: _with_shapes branches on it in this order.
KERNELS: dict[str, Kernel] = {
    k.name: Kernel(k.name, k.w, k.dw, k.kappa, k.sigma, k.note, kid)
    for kid, k in enumerate(_KERNEL_LIST)
}


def get_kernel(name: str) -> Kernel:
    """Look a kernel up by name; ValueError names the allowed ones."""
    return lookup(KERNELS, name, "kernel")
