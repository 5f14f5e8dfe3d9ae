"""Bring your own gradient method: the contract, and the building blocks to write one.

A user method is a Python function of one argument, a ``Context``, decorated with
:func:`method`::

    import numpy as np
    import sphconv.plugin as sp

    @sp.method(degree=0, needs="one", description="difference-form SPH, in NumPy")
    def my_sph_diff(ctx):
        p = ctx.pairs                                   # the neighbour map
        i = np.repeat(np.arange(ctx.n), p.counts)       # the particle of each pair
        df = ctx.f[p.j] - ctx.f[i]                      # (P, m)
        for k in range(ctx.dim):
            ctx.grad[:, :, k] = np.add.reduceat(df * p.gw[:, k:k + 1], p.start[:-1]) / ctx.h
        ctx.flag[:] = 0

and named in a study file as ``methods = ["mymodule:my_sph_diff"]`` (the module beside
the study file or importable), or, from an installed distribution, by the name it
registers under the entry-point group ``sphconv.methods`` (``sphconv.plugin.discover``).  The
same function runs from Python: ``sphconv.gradient("mymodule:my_sph_diff", x, vol, f, h)``.

The contract
------------
**Inputs** (read-only attributes of the ``Context``; particles in *cell order*, the order
of the cell list, which keeps neighbours close in memory; sphconv permutes the results
back to the caller's order):

* ``x`` float64 (n, d), ``vol`` float64 (n,) > 0, ``f`` float64 (n, m) (m fields, one
  column each; m = 1 for a single field), all finite; ``h`` > 0; ``dim`` = d in the
  method's ``dims``; ``n``; ``m``; ``radius`` = kappa h, the support radius;
  ``kernel`` (a ``sphconv.kernels.Kernel`` viewed in dimension d); ``cond_limit`` > 0.
* ``pairs``: a ``sphconv.plugin.pairs.Pairs``, built on first access (in the timed
  call): for each particle its neighbours within the support (self included), the scaled
  offsets ``s = (x_i - x_j) / h``, ``w = V_j W_ij`` and ``gw = h V_j grad_i W_ij``.
* ``order``: int64 (n,), ``order[i]`` is the caller's index of particle i.

**Outputs** (arrays of the ``Context`` to fill in place, cell order): ``grad`` float64
(n, m, d), NaN on entry; ``cond`` float64 (n,), NaN on entry (the condition number of
what the method inverts, scaled to be O(1) on a healthy support; NaN if it inverts
nothing); ``flag`` int8 (n,), 0 on entry: ``FLAG_FEW`` when the particle has fewer
neighbours than ``min_neighbours``, else ``FLAG_SINGULAR`` (a zero pivot or
determinant), else ``FLAG_ILLCOND`` (``cond > cond_limit``), else ``FLAG_OK`` (0).
A flagged particle's ``grad`` is NaN (sphconv sets it NaN whatever the method wrote).
An unflagged particle whose ``grad`` is not finite is flagged ``overflow`` by sphconv.

**Declared facts** (the decorator's arguments): ``degree``, the highest polynomial
degree whose gradient the method reproduces at every unflagged particle to round-off
(-1: not even constants); ``needs``, its minimum neighbour count: ``"one"`` (1),
``"linear"`` (d + 1, a d x d correction) or ``"basis"`` (C(order + d, d) for a basis of
polynomials of degree ``order``); ``dims``, the dimensions it runs in.  Results must not
depend on the thread count (sum each particle's terms in a fixed order).
``sphconv verify-method NAME`` (``sphconv.testing.check_method``) checks all of it.

**Timing**: a study times the whole call, building ``pairs`` included (the built-in
methods' time includes their neighbour gather too), exactly as it times the built-in
methods: calibrated repeats after a warm-up call, which is where Numba compiles.

Building blocks for Numba
-------------------------
``jit`` (sphconv's ``numba.njit``: cache on, fastmath off; ``jit(parallel=True)`` for a
``numba.prange`` loop over particles; ``jit(cache=False)`` for a function that calls
jitted functions of another file: Numba's on-disk cache checks only the decorated
function's own file, so after editing such a callee it could load stale machine code)
and the small dense solvers of
``sphconv.methods.small``, usable inside jitted code on flat row-major arrays: ``lu``,
``lu_solve`` (partial pivoting), ``cholesky``, ``chol_solve``, ``norm1``,
``inverse_norm1_lu``, ``inverse_norm1_chol`` (so ``cond = norm1(A) * inverse_norm1_lu``
after factoring a copy).  examples/cspm/ is a complete plugin written with them.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sphconv._jit import jit
from sphconv.methods.small import (chol_solve, cholesky, inverse_norm1_chol, inverse_norm1_lu, lu,
                            lu_solve, norm1)
from sphconv.plugin.pairs import Pairs, build_pairs
from sphconv.statuses import FLAG_FEW, FLAG_ILLCOND, FLAG_OK, FLAG_SINGULAR
from sphconv.values import is_whole

__all__ = ["method", "UserMethod", "Context", "Pairs", "jit", "lu", "lu_solve", "cholesky",
           "chol_solve", "norm1", "inverse_norm1_lu", "inverse_norm1_chol", "FLAG_OK",
           "FLAG_FEW", "FLAG_SINGULAR", "FLAG_ILLCOND", "NEEDS"]

#: The minimum-neighbour rules a method may declare (``Method.need``).
NEEDS = ("one", "linear", "basis")


@dataclass(frozen=True)
class UserMethod:
    """A user's gradient method: the function and its declared facts (:func:`method`).
    Calling it calls the function."""

    fn: object
    degree: int
    needs: str = "one"
    order: int = 0
    dims: tuple = (1, 2, 3)
    description: str = ""
    reference: str = ""

    def __call__(self, ctx):
        return self.fn(ctx)

    @property
    def name(self) -> str:
        return getattr(self.fn, "__name__", "method")


def method(*, degree: int, needs: str = "one", order: int = 0, dims: tuple = (1, 2, 3),
           description: str = "", reference: str = "") -> Callable[[Callable], UserMethod]:
    """Decorator: declare a function ``fn(ctx)`` a sphconv method (module docstring).

    ``degree`` (int >= -1), ``needs`` (one of :data:`NEEDS`), ``order`` (the polynomial
    degree of the basis, for ``needs="basis"``), ``dims`` (a subset of (1, 2, 3)),
    ``description`` (one line for ``sphconv list``), ``reference`` (where its formula
    comes from).  TypeError/ValueError name a wrong declaration."""
    if not is_whole(degree) or degree < -1:  # the one rule of sphconv.values
        raise ValueError(f"degree must be a whole number >= -1; got {degree!r}")
    degree = int(degree)  # a NumPy int is taken, and stored as an int (it goes to JSON)
    if needs not in NEEDS:
        raise ValueError(f"needs must be one of {', '.join(NEEDS)}; got {needs!r}")
    if not is_whole(order) or not 0 <= order <= 6:
        raise ValueError(f"order must be a whole number in [0, 6]; got {order!r}")
    order = int(order)
    dims = tuple(dims)
    if (not dims or any(not is_whole(d) or d not in (1, 2, 3) for d in dims)
            or len(set(dims)) != len(dims)):
        raise ValueError(f"dims must list distinct dimensions of 1, 2, 3; got {dims!r}")
    dims = tuple(int(d) for d in dims)

    def wrap(fn):
        if not callable(fn):
            raise TypeError(f"@sphconv.plugin.method decorates a function; got {fn!r}")
        return UserMethod(fn, degree, needs, order, tuple(sorted(dims)),
                          str(description or (fn.__doc__ or "").strip().split("\n")[0]),
                          str(reference))

    return wrap


@dataclass(frozen=True)
class Context:
    """What a user method reads and writes (module docstring); made by sphconv, with
    read-only inputs (a method that writes into ``x``, ``vol`` or ``f`` gets NumPy's
    "assignment destination is read-only")."""

    prepared: object
    f: np.ndarray
    cond_limit: float
    grad: np.ndarray
    cond: np.ndarray
    flag: np.ndarray
    _pairs: Pairs | None = field(default=None, repr=False)

    @property
    def x(self) -> np.ndarray:
        return read_only(self.prepared.x)

    @property
    def vol(self) -> np.ndarray:
        return read_only(self.prepared.volume)

    @property
    def h(self) -> float:
        return self.prepared.h

    @property
    def radius(self) -> float:
        return self.prepared.radius

    @property
    def kernel(self):
        return self.prepared.kernel

    @property
    def dim(self) -> int:
        return self.prepared.dim

    @property
    def n(self) -> int:
        return self.prepared.n

    @property
    def m(self) -> int:
        return int(self.f.shape[1])

    @property
    def order(self) -> np.ndarray:
        return read_only(self.prepared.neighbours.order)

    @property
    def pairs(self) -> Pairs:
        if self._pairs is None:
            object.__setattr__(self, "_pairs",
                               Pairs(*(read_only(a) for a in build_pairs(self.prepared))))
        return self._pairs


def read_only(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (inputs a method must not change)."""
    v = a.view()
    v.flags.writeable = False
    return v
