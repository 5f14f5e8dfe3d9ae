"""The registry of smoothing kernels: one ``Kernel`` record per kernel, for every dimension.

Contract
--------
A kernel is ``W(r, h) = sigma_d / h^d * w_d(|r| / h)`` in d = 1, 2, 3 dimensions, with
natural support ``|r| < kappa * h``.  Its ``Kernel`` record holds what does not depend
on d (``name``, ``kappa``) and, per dimension, the normalisation ``sigmas[d - 1]``
(``sphconv.kernels.normalise``), the shape ``shapes[d - 1] = (w, dw)`` (jitted functions
of ``q = |r| / h``, ``sphconv.kernels.shapes``) and its kernel index ``indices[d - 1]``
(a ``KernelIndex``, what jitted code receives, ``sphconv.kernels.index``).  A record is
viewed in one dimension, ``dim``: ``w``, ``dw``, ``sigma``, ``index`` and ``note`` are
those of ``dim``.  ``KERNELS`` holds the records viewed in 1D; ``for_dim(d)`` is the same
record viewed in d (``for_dim(1)`` of a 1D view is that view itself).  In 1D the index
is the kernel's position in ``KERNELS``.

Overriding kappa (the paper's kappa is a parameter) stretches the shape so its support
becomes ``kappa_new * h`` while it still integrates to one in d dimensions::

    W(r, h; kappa_new) = sigma_d s^d / h^d w_d(s |r| / h),   s = kappa / kappa_new

``Kernel.scaled(kappa_new)`` returns ``(qscale, norm) = (s, sigma_d * s^d)``; the
gradient methods take exactly these two numbers.

To add a kernel, write its shape functions in ``shapes`` (and add them to ``SHAPES``),
its normalisations in ``normalise``, and one line to ``_RECORDS`` here (its position is
its 1D index, the position of its 1D shape in ``SHAPES``); tests/test_kernels.py then
checks its pair table against ``w`` and ``dw``, and tests/reference.py and
tests/reference_nd.py need its textbook formula.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from sphconv.kernels.index import KernelIndex
from sphconv.kernels.normalise import SIGMA
from sphconv.kernels.shapes import GAUSS_CUT, ND_SHAPES, SHAPES
from sphconv.util import lookup
from sphconv.values import is_whole

__all__ = ["Kernel", "KERNELS", "get_kernel", "DIMS"]

#: The spatial dimensions the kernels are defined in.
DIMS = (1, 2, 3)


@dataclass(frozen=True)
class Kernel:
    """A registered smoothing kernel, viewed in dimension ``dim`` (module docstring)."""

    name: str
    kappa: float
    #: ``sigma_d`` for d = 1, 2, 3 (None: not defined in that dimension).
    sigmas: tuple
    #: ``(w, dw)`` for d = 1, 2, 3.
    shapes: tuple
    #: The ``KernelIndex`` of each shape, for d = 1, 2, 3.
    indices: tuple
    #: One line per dimension for ``sphconv list`` and the docs.
    notes: tuple
    #: The dimension this record is viewed in.
    dim: int = 1

    @property
    def w(self):
        """The shape ``w(q)`` in ``dim`` dimensions (jitted)."""
        return self.shapes[self.dim - 1][0]

    @property
    def dw(self):
        """Its derivative ``dw/dq`` (jitted)."""
        return self.shapes[self.dim - 1][1]

    @property
    def sigma(self) -> float:
        """The normalisation in ``dim`` dimensions."""
        return self.sigmas[self.dim - 1]

    @property
    def index(self) -> KernelIndex:
        """The kernel index of the shape in ``dim`` dimensions (what routines receive)."""
        return self.indices[self.dim - 1]

    @property
    def note(self) -> str:
        return self.notes[self.dim - 1]

    def for_dim(self, d: int) -> Kernel:
        """This kernel viewed in ``d`` dimensions; ValueError for a dimension outside
        1..3 or one the kernel has no normalisation in."""
        if not is_whole(d) or d not in DIMS:  # the one rule of sphconv.values
            raise ValueError(f"dimension must be one of {', '.join(map(str, DIMS))}; got {d!r}")
        d = int(d)
        if d == self.dim:
            return self
        if self.sigmas[d - 1] is None:
            raise ValueError(f"kernel {self.name!r} has no normalisation in {d}D")
        return replace(self, dim=d)

    def scaled(self, kappa: float | None = None) -> tuple[float, float]:
        """Return ``(qscale, norm)`` for support ``kappa * h`` (default: natural):
        ``(s, sigma s^dim)`` with ``s = kappa_natural / kappa``."""
        if kappa is None:
            return 1.0, self.sigma
        s = self.kappa / float(kappa)
        return s, self.sigma * s ** self.dim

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
        """W(r, h) in 1D, plain Python (slow; for tests and plots)."""
        s, norm = self.scaled(kappa)
        return norm / h * self.w(abs(r) / h * s)

    def derivative(self, r, h, kappa=None):
        """dW/dr in 1D, plain Python (slow; for tests and plots)."""
        s, norm = self.scaled(kappa)
        sign = 1.0 if r > 0 else (-1.0 if r < 0 else 0.0)
        return norm * s / (h * h) * self.dw(abs(r) / h * s) * sign


#: ``(name, kappa, 1D note)`` in registry order: position k uses ``SHAPES[k]`` in 1D.
_RECORDS = (
    ("cubic_spline", 2.0, "M4 cubic B-spline (the paper's kernel)"),
    ("quintic_spline", 3.0, "M6 quintic B-spline"),
    ("wendland_c2", 2.0, "Wendland C2, 1D form (1-q/2)^3 (1+3q/2)"),
    ("wendland_c4", 2.0, "Wendland C4, 1D form"),
    ("wendland_c6", 2.0, "Wendland C6, 1D form"),
    ("gaussian", GAUSS_CUT, "exp(-q^2) - exp(-9), cut at q = 3 and renormalised"),
)


def _record(k: int, name: str, kappa: float, note: str) -> Kernel:
    """The record of the kernel at 1D position ``k``: its 1D shape serves d >= 2 too
    unless ``ND_SHAPES`` has a d >= 2 shape for it (placed after the 1D shapes)."""
    if name in ND_SHAPES:
        nd = len(_RECORDS) + list(ND_SHAPES).index(name)
        nd_note = f"{name.replace('_', ' ').title()}, d >= 2 form"
    else:
        nd, nd_note = k, note
    ids = (k, nd, nd)
    return Kernel(name, kappa, SIGMA[name], tuple(SHAPES[i] for i in ids),
                  tuple(KernelIndex(i) for i in ids), (note, nd_note, nd_note))


KERNELS: dict[str, Kernel] = {name: _record(k, name, kappa, note)
                              for k, (name, kappa, note) in enumerate(_RECORDS)}


def get_kernel(name: str) -> Kernel:
    """Look a kernel up by name (viewed in 1D); ValueError names the allowed ones."""
    return lookup(KERNELS, name, "kernel")
