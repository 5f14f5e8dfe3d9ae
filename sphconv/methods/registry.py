"""The method contract and the registry of gradient methods.

A method is one jitted routine plus the facts the rest of sphconv relies on (its
``Method`` entry).  Every routine, whatever its engine, obeys these rules:

1. **Signature.**  ``routine(x, vol, f, h, index, qscale, norm, lo, hi, order,
   cond_limit, grad, cond, flag)``, all plain arrays and numbers, returning nothing:

   * ``x, vol, f``: float64, shape ``(N,)``, C-contiguous: positions (strictly
     increasing for the line engine), volumes (> 0) and field values, all finite;
   * ``h``: float, the smoothing length (> 0);
   * ``index, qscale, norm``: ``Kernel.index`` (a ``KernelIndex``, which jitted code
     receives as the address of that kernel's compiled code, so a routine is compiled
     once for every kernel: ``sphconv.kernels.index``), float, float: the two numbers
     of ``Kernel.scaled`` (``sphconv.kernels.registry``);
   * ``lo, hi``: int64, shape ``(N,)``: the neighbour window of each particle,
     ``lo[i] <= j < hi[i]`` (``sphconv.neighbours.windows``), self included;
   * ``order``: int, the polynomial order p of the reproducing-kernel family
     (``Method.order``; other routines ignore it);
   * ``cond_limit``: float (> 0), the largest acceptable scaled condition number;
   * ``grad, cond``: float64, shape ``(N,)``, and ``flag``: int8, shape ``(N,)``:
     outputs, every element written.

   The API (``sphconv.api``) validates everything before the call; a routine checks
   nothing of its inputs.

   The cells engine's routine (``nd_routine``, any d = 1, 2, 3) takes
   ``(x, vol, f, h, index, qscale, norm, radius, start, shape, order, tabs, cond_limit,
   perm, grad, cond, flag)``: ``x`` (N, d), ``vol`` and ``f`` (N, m) in the cell
   list's order; ``index`` the ``Kernel.index`` of the kernel viewed in dimension d
   (the same ``KernelIndex`` type); ``radius = kappa h``; ``start``, ``shape`` (a tuple of
   d ints) and ``perm`` (its ``order``) from ``sphconv.neighbours.cells.CellList``;
   ``tabs`` the monomial tables ``sphconv.methods.cells.rk.rk_tables(d, order)``; outputs ``grad``
   (N, m, d), ``cond``, ``flag`` (N,) written at ``perm[i]``, the caller's order
   (``sphconv.methods.cells.engine``).
2. **Scaled offsets.**  Moments are built in ``s = (x_i - x_j) / h``, so every matrix
   is O(1) whatever dx and eta are; singularity is judged by the scaled condition
   number, never by an absolute threshold (scaling x, vol and h by a power of two
   scales grad exactly).
3. **Declared exact degree.**  ``degree``: the highest polynomial degree whose
   gradient the method reproduces at every unflagged particle, to round-off of the
   order ``n_i * cond_i * eps`` (-1: not even constants).  tests/test_methods.py
   checks it for every registered method.
4. **Minimum neighbours.**  ``min_neighbours``: the fewest neighbours (self included)
   with which its system can be non-singular (in d dimensions ``min_neighbours_for(d)``:
   d + 1 for a d x d correction, C(p + d, d) for a basis of order p).  A particle with
   fewer gets flag ``FLAG_FEW`` whatever its moments are.
5. **Flags.**  ``flag[i]`` is the first that holds of ``FLAG_FEW`` (rule 4),
   ``FLAG_SINGULAR`` (a zero or non-positive pivot or determinant) and
   ``FLAG_ILLCOND`` (``cond[i] > cond_limit``), else ``FLAG_OK``
   (``sphconv.statuses``).
6. **A flagged particle returns NaN** in ``grad``, never a silent finite value (a
   scene's singular policy may replace it afterwards, counted).  ``cond`` is still
   written (inf when singular).
7. **cond.**  The 1-norm condition number of the moment matrix in s for the
   reproducing kernels and the implicit gradients; ``1 / |A_i|`` for kgc (the 1x1
   normalisation, continuum value 1 inside, 1/2 at an end), ``max(1 / |A_i|, 1 /
   M_0)`` for cgck; NaN for methods that invert nothing (sph, sph_diff).  On the cells
   engine kgc reports ``max(cond_1(M), ||M^-1||_1)`` of its d x d matrix (in 1D:
   ``max(1, 1 / |A|)``) and cgck also ``1 / M_0``.
8. **Determinism.**  Results do not depend on the thread count or on how particles
   are chunked: IEEE arithmetic with fastmath off (``sphconv._jit``), every particle's
   terms summed in a fixed order.
9. **Engine and dimensions.**  ``engine`` names the machinery that runs ``routine``
   (``"line"``: ``sphconv.methods.line.engine``, sorted 1D windows; ``"cells"`` for a method
   with no line routine), ``nd_routine`` the cells engine's routine and ``dims`` the
   spatial dimensions the method accepts.  In 1D the line routine is the fast path;
   the cells routine runs there too (x of shape (N, 1)), a free cross-check.

To add a method: write its routine (for the line engine usually an accumulator for
the sweep of ``line.engine`` and a finish loop, see ``line.plain``; for the cells engine
a body for ``cells.engine.sweep_cells``, see ``cells.plain``), then add one ``Method``
to ``METHODS`` below; the test suite then holds it to rules 3-6.  ``METHODS`` is the
low-level table of built-in methods; names are resolved, user methods included, by
``sphconv.plugin.run.get_method``.
"""
from __future__ import annotations

from dataclasses import dataclass

from math import comb

from sphconv.methods.cells.plain import cgck_nd, kgc_nd, sph_diff_nd, sph_nd
from sphconv.methods.cells.rk import rk_ig_nd, rk_nd
from sphconv.methods.line.closed import rk1_routine, rk2_routine
from sphconv.methods.line.plain import cgck_routine, kgc_routine, sph_diff_routine, sph_routine
from sphconv.methods.line.rkp import rkp_routine

__all__ = ["Method", "METHODS", "MAX_ORDER"]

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
    #: Spatial dimensions the method accepts (rule 9).
    dims: tuple = (1, 2, 3)
    #: The engine of ``routine``: ``"line"``, the 1D sweep of ``sphconv.methods.line.engine``.
    engine: str = "line"
    #: The cells engine's routine (``sphconv.methods.cells.engine``: any d, x of shape (N, d)).
    nd_routine: object = None
    #: What its minimum neighbour count grows with in d dimensions: ``"one"``,
    #: ``"linear"`` (d + 1: a d x d correction) or ``"basis"`` (C(order + d, d)).
    need: str = "one"

    def min_neighbours_for(self, d: int) -> int:
        """Rule 4 in ``d`` dimensions (``min_neighbours`` in 1D)."""
        if self.need == "basis":
            return comb(self.order + d, d)
        return d + 1 if self.need == "linear" else 1


def _rk_solved(p: int) -> Method:
    return Method(
        f"rk{p}" if p not in (1, 2) else f"rk{p}_solve", rkp_routine,
        "docs/conventions.md: sum_j V_j r^k W~_j = delta_k0, k <= p", p, p + 1, p,
        f"reproducing kernel of order {p}, from the (p+1)x(p+1) moment system", "solve",
        nd_routine=rk_nd, need="basis")


def _rk_ig(p: int) -> Method:
    return Method(
        f"rk{p}_ig", None, "conventions 11.6: M a = sum V W P(t) f, grad = a_(e_k) / h", p, p + 1,
        p, f"implicit gradient of order {p} (moving least squares, no derivative of M)",
        "solve", engine="cells", nd_routine=rk_ig_nd, need="basis")


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("sph", sph_routine, "eq. 3b", -1, 1, 0, "plain SPH gradient, no correction", "plain",
               nd_routine=sph_nd),
        Method("sph_diff", sph_diff_routine, "eq. 6 with L = 1", 0, 1, 0,
               "difference form sum V (f_j - f_i) grad W", "plain", nd_routine=sph_diff_nd),
        Method("kgc", kgc_routine, "eqs. 4-6", 1, 2, 0,
               "corrected kernel gradient L grad W, difference form", "closed",
               nd_routine=kgc_nd, need="linear"),
        Method("cgck", cgck_routine, "eqs. 7-12", 1, 2, 0,
               "corrected gradient of the Shepard-corrected kernel (Bonet and Lok)", "closed",
               nd_routine=cgck_nd, need="linear"),
        Method("rk1", rk1_routine, "eqs. 13-15", 1, 2, 1,
               "gradient of the first-order corrected kernel W1 (paper's closed form)", "closed",
               nd_routine=rk_nd, need="basis"),
        Method("rk2", rk2_routine, "eqs. 16-19 (errata applied)", 2, 3, 2,
               "gradient of the second-order corrected kernel W2 (paper's closed form)", "closed",
               nd_routine=rk_nd, need="basis"),
        *(_rk_solved(p) for p in range(MAX_ORDER + 1)),
        _rk_ig(1), _rk_ig(2),
    )
}

