"""The method contract and the registry of gradient methods.

A method is one jitted routine plus the facts the rest of sphconv relies on (its
``Method`` entry).  Every routine, whatever its engine, obeys these rules:

1. **Signature.**  ``routine(x, vol, f, h, kid, qscale, norm, lo, hi, order,
   cond_limit, grad, cond, flag)``, all plain arrays and numbers, returning nothing:

   * ``x, vol, f``: float64, shape ``(N,)``, C-contiguous: positions (strictly
     increasing for the line engine), volumes (> 0) and field values, all finite;
   * ``h``: float, the smoothing length (> 0);
   * ``kid, qscale, norm``: ``Kernel.kid`` (a ``KernelIndex``: the kernel's index in
     ``sphconv.KERNELS``, which jitted code receives as the address of that kernel's
     compiled pair table, so a routine is compiled once for every kernel), float,
     float: the two numbers of ``Kernel.scaled`` (kernels.py);
   * ``lo, hi``: int64, shape ``(N,)``: the neighbour window of each particle,
     ``lo[i] <= j < hi[i]`` (``sphconv.neighbours.windows``), self included;
   * ``order``: int, the polynomial order p of the reproducing-kernel family
     (``Method.order``; other routines ignore it);
   * ``cond_limit``: float (> 0), the largest acceptable scaled condition number;
   * ``grad, cond``: float64, shape ``(N,)``, and ``flag``: int8, shape ``(N,)``:
     outputs, every element written.

   The API (``sphconv.api``) validates everything before the call; a routine checks
   nothing of its inputs.
2. **Scaled offsets.**  Moments are built in ``s = (x_i - x_j) / h``, so every matrix
   is O(1) whatever dx and eta are; singularity is judged by the scaled condition
   number, never by an absolute threshold (scaling x, vol and h by a power of two
   scales grad exactly).
3. **Declared exact degree.**  ``degree``: the highest polynomial degree whose
   gradient the method reproduces at every unflagged particle, to round-off of the
   order ``n_i * cond_i * eps`` (-1: not even constants).  tests/test_methods.py
   checks it for every registered method.
4. **Minimum neighbours.**  ``min_neighbours``: the fewest neighbours (self included)
   with which its system can be non-singular.  A particle with fewer gets flag
   ``FLAG_FEW`` whatever its moments are.
5. **Flags.**  ``flag[i]`` is the first that holds of ``FLAG_FEW`` (rule 4),
   ``FLAG_SINGULAR`` (a zero or non-positive pivot or determinant) and
   ``FLAG_ILLCOND`` (``cond[i] > cond_limit``), else ``FLAG_OK``
   (``sphconv.statuses``).
6. **A flagged particle returns NaN** in ``grad``, never a silent finite value (a
   scene's singular policy may replace it afterwards, counted).  ``cond`` is still
   written (inf when singular).
7. **cond.**  The 1-norm condition number of the moment matrix in s for the
   reproducing kernels; ``1 / |A_i|`` for kgc (the 1x1 normalisation, continuum value
   1 inside, 1/2 at an end), ``max(1 / |A_i|, 1 / M_0)`` for cgck; NaN for methods
   that invert nothing (sph, sph_diff).
8. **Determinism.**  Results do not depend on the thread count or on how particles
   are chunked: IEEE arithmetic with fastmath off (``sphconv._jit``), every particle's
   terms summed in a fixed order.
9. **Engine and dimensions.**  ``engine`` names the machinery that runs the routine
   (``"line"``: ``sphconv.methods.line``, sorted 1D windows) and ``dims`` the spatial
   dimensions it accepts; a d-dimensional engine adds its own entries.

To add a method: write its routine (for the line engine usually an accumulator for
``line._sweep`` and a finish loop, see ``line_plain``), then add one ``Method`` to
``METHODS`` below; the test suite then holds it to rules 3-6.
"""
from __future__ import annotations

from dataclasses import dataclass

from .line_closed import rk1_routine, rk2_routine
from .line_plain import cgck_routine, kgc_routine, sph_diff_routine, sph_routine
from ..util import lookup
from .line_rkp import rkp_routine

__all__ = ["Method", "METHODS", "get_method", "MAX_ORDER"]

#: Highest order p of the reproducing-kernel family in the registry (rk0 ... rk6).
MAX_ORDER = 6


@dataclass(frozen=True)
class Method:
    """A registered gradient method (the numbered rules of the module docstring)."""

    #: Registry key, e.g. ``"rk2"``.
    name: str
    #: The jitted routine with the shared signature (rule 1).
    routine: object
    #: Where it comes from: the paper's equations, or docs/conventions.md.
    equation: str
    #: Highest polynomial degree whose gradient it reproduces exactly (rule 3; -1: none).
    degree: int
    #: Fewest neighbours, self included, for a non-singular system (rule 4).
    min_neighbours: int
    #: The ``order`` argument passed to the routine (p of the rk_p family, else 0).
    order: int
    #: One line for ``sphconv list``.
    description: str
    #: ``"plain"`` (no correction), ``"closed"`` (paper's formulas) or ``"solve"``
    #: (moment system).
    form: str
    #: Spatial dimensions the routine accepts (rule 9).
    dims: tuple = (1,)
    #: The engine that runs it: ``"line"``, the 1D sweep of ``sphconv.methods.line``.
    engine: str = "line"


def _rk_solved(p: int) -> Method:
    return Method(
        f"rk{p}" if p not in (1, 2) else f"rk{p}_solve", rkp_routine,
        "docs/conventions.md: sum_j V_j r^k W~_j = delta_k0, k <= p", p, p + 1, p,
        f"reproducing kernel of order {p}, from the (p+1)x(p+1) moment system", "solve")


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("sph", sph_routine, "eq. 3b", -1, 1, 0, "plain SPH gradient, no correction", "plain"),
        Method("sph_diff", sph_diff_routine, "eq. 6 with L = 1", 0, 1, 0,
               "difference form sum V (f_j - f_i) grad W", "plain"),
        Method("kgc", kgc_routine, "eqs. 4-6", 1, 2, 0,
               "corrected kernel gradient L grad W, difference form", "closed"),
        Method("cgck", cgck_routine, "eqs. 7-12", 1, 2, 0,
               "corrected gradient of the Shepard-corrected kernel (Bonet and Lok)", "closed"),
        Method("rk1", rk1_routine, "eqs. 13-15", 1, 2, 1,
               "gradient of the first-order corrected kernel W1 (paper's closed form)", "closed"),
        Method("rk2", rk2_routine, "eqs. 16-19 (errata applied)", 2, 3, 2,
               "gradient of the second-order corrected kernel W2 (paper's closed form)", "closed"),
        *(_rk_solved(p) for p in range(MAX_ORDER + 1)),
    )
}


def get_method(name: str) -> Method:
    """Look a method up by name; ValueError names the allowed ones."""
    return lookup(METHODS, name, "method")
