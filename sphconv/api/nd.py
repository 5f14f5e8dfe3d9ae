"""The API in d = 1, 2, 3 dimensions: particles as an (N, d) array, on the cells engine.

    >>> import numpy as np, sphconv
    >>> x, vol = sphconv.make_particles("nodes", 0.0, 1.0, 0.1, dim=2)
    >>> f = (x[:, 0] - 0.5) ** 2 + x[:, 0] * x[:, 1]
    >>> res = sphconv.gradient("rk2", x, vol, f, h=0.13)
    >>> exact = np.stack([2 * (x[:, 0] - 0.5) + x[:, 1], x[:, 0]], axis=1)
    >>> float(np.max(np.abs(res.grad - exact))) < 1e-10
    True

``sphconv.api.core.prepare`` with x of shape (N, d) returns a ``PreparedND``: the positions
and volumes in cell order (``sphconv.neighbours.cells.CellList``), the kernel of
dimension d (``Kernel.for_dim``) and the cell list.  Results come back in the caller's
order: the routine reads ``f`` permuted to cell order (one gather per call, into a
buffer of the bound call) and writes each particle's gradient, cond and flag at its
original index.  ``f`` of shape (N, m) is m fields on the same particles: one
factorisation per particle serves every component, and ``grad`` has shape (N, m, d)
((N, d) for f of shape (N,)).

Inputs a 1D caller gives as x of shape (N,) run here too when the line engine cannot
serve them (a method without a line routine, such as ``rk1_ig``, or a field of shape
(N, m)); their results keep the 1D shapes, (N,) or (N, m).  x of shape (N, 1) always
runs here: that is how the cells engine is checked against the line engine in 1D.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sphconv._jit import jit
from sphconv.api.checks import first_nonfinite
from sphconv.kernels import Kernel, get_kernel
from sphconv.neighbours.cells import CellList

__all__ = ["PreparedND", "prepare_nd", "bind_nd", "kernel_sums", "MAX_COORD"]

#: Largest |coordinate| and support radius, smallest support radius: squared distances
#: must neither overflow nor vanish in float64 (1e150^2 = 1e300 < 1.8e308).
MAX_COORD = 1e150
MIN_RADIUS = 1e-150


@dataclass(frozen=True)
class PreparedND:
    """Particles in d dimensions, ready for any method and field (``prepare``).

    Attributes
    ----------
    x : ndarray of float64, shape (n, d)
        Positions in cell order (``neighbours.x``).
    volume : ndarray of float64, shape (n,)
        Volumes in cell order.
    h, kernel, kappa, qscale, norm
        As in ``Prepared``; ``kernel`` is of dimension d (``Kernel.for_dim``).
    neighbours : CellList
        The cell list for ``radius``; ``neighbours.order`` maps cell order to the
        caller's.
    shape_1d : bool
        The caller gave x of shape (N,): results drop the axis of length d = 1.
    """

    x: np.ndarray
    volume: np.ndarray
    h: float
    kernel: Kernel
    kappa: float
    qscale: float
    norm: float
    neighbours: CellList
    shape_1d: bool = False

    @property
    def radius(self) -> float:
        return self.kappa * self.h

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    @property
    def dim(self) -> int:
        return int(self.x.shape[1])

    @property
    def pairs_estimate(self) -> int:
        """A cheap upper estimate of the pairs an evaluation visits (threads choice)."""
        return self.neighbours.n_pairs_estimate

    def new_buffers(self, m: int | None):
        """``(grad3, grad, cond, flag)``: the routine's output (n, max(m, 1), d), the view
        the caller sees ((n, d), (n, m, d), or without the d axis for a 1D caller), and
        cond and flag."""
        n, d = self.n, self.dim
        grad3 = np.empty((n, m or 1, d))
        if m is None:
            view = grad3.reshape(n) if self.shape_1d else grad3.reshape(n, d)
        else:
            view = grad3.reshape(n, m) if self.shape_1d else grad3
        return grad3, view, np.empty(n), np.empty(n, dtype=np.int8)


def _positions(x, shape_1d: bool) -> np.ndarray:
    if np.iscomplexobj(x):
        raise ValueError("x must be real; got a complex array")
    try:
        arr = np.ascontiguousarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"x must be an array of real numbers; got {type(x).__name__} "
                         f"({exc})") from None
    if shape_1d:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2 or arr.shape[1] not in (1, 2, 3):
        raise ValueError(f"x must have shape (N,) or (N, d) with d = 1, 2 or 3; got shape "
                         f"{arr.shape}")
    if arr.shape[0] == 0:
        raise ValueError("x is empty; give at least one particle")
    bad = first_nonfinite(arr)
    if bad >= 0:
        i, k = divmod(bad, arr.shape[1])
        raise ValueError(f"x must be finite; x[{i}, {k}] = {arr[i, k]!r}")
    big = max(-float(arr.min()), float(arr.max()))  # max |x| without a temporary array
    if big > MAX_COORD:
        raise ValueError(f"x has a coordinate of magnitude {big:.3g}, beyond {MAX_COORD:g}: "
                         "squared distances would overflow; rescale the particles")
    return arr


def _volumes(volume, n: int) -> np.ndarray:
    if np.iscomplexobj(volume):
        raise ValueError("volume must be real; got a complex array")
    try:
        vol = np.ascontiguousarray(volume, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"volume must be an array of real numbers ({exc})") from None
    if vol.shape != (n,):
        raise ValueError(f"volume must have shape ({n},), one value per particle; got "
                         f"shape {vol.shape}")
    bad = first_nonfinite(vol)
    if bad >= 0:
        raise ValueError(f"volume must be finite; volume[{bad}] = {vol[bad]!r}")
    neg = np.flatnonzero(~(vol > 0))
    if neg.size:
        raise ValueError(f"volume must be positive at every particle; volume[{neg[0]}] = "
                         f"{vol[neg[0]]!r}")
    return vol


def prepare_nd(x, volume, h, kernel="cubic_spline", kappa=None, shape_1d=False) -> PreparedND:
    """Validate particles of shape (N, d) (or (N,) with ``shape_1d``), h and the kernel;
    build the cell list once (``sphconv.api.core.prepare`` calls this for 2D x).

    Raises ValueError naming the argument and what is allowed."""
    from sphconv.api.core import _positive_number

    pos = _positions(x, shape_1d)
    vol = _volumes(volume, pos.shape[0])
    _positive_number("h", h)
    if kappa is not None:
        _positive_number("kappa", kappa)
    kern = get_kernel(kernel).for_dim(pos.shape[1])
    qscale, norm = kern.scaled(kappa)
    support = kern.kappa if kappa is None else float(kappa)
    radius = support * float(h)
    if not MIN_RADIUS <= radius <= MAX_COORD:
        raise ValueError(f"the support radius kappa h = {radius:.3g} must lie in "
                         f"[{MIN_RADIUS:g}, {MAX_COORD:g}] so that squared distances stay "
                         "in float64's range; rescale the particles and h")
    cells = CellList.build(pos, radius)
    return PreparedND(cells.x, np.ascontiguousarray(vol[cells.order]), float(h), kern,
                      support, qscale, norm, cells, shape_1d)


@jit
def take_rows(f, order, out):
    """``out[p] = f[order[p]]`` for 2D f (the field in cell order)."""
    for p in range(order.size):
        for c in range(f.shape[1]):
            out[p, c] = f[order[p], c]


def field(prepared: PreparedND, f) -> tuple[np.ndarray, int | None]:
    """``(f2, m)``: the validated field as a contiguous (n, max(m, 1)) array and its
    component count (None for f of shape (n,)); ValueError naming what is wrong."""
    if np.iscomplexobj(f):
        raise ValueError("f must be real; got a complex array (differentiate the real and "
                         "imaginary parts as two fields)")
    try:
        arr = np.ascontiguousarray(f, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"f must be an array of real numbers ({exc})") from None
    n = prepared.n
    if arr.ndim == 1 and arr.shape[0] == n:
        m, arr = None, arr.reshape(n, 1)
    elif arr.ndim == 2 and arr.shape[0] == n and arr.shape[1] >= 1:
        m = arr.shape[1]
    else:
        raise ValueError(f"f must have shape ({n},) or ({n}, m), one row per particle; got "
                         f"shape {arr.shape}")
    bad = first_nonfinite(arr)
    if bad >= 0:
        i, c = divmod(bad, arr.shape[1])
        where = f"f[{i}]" if m is None else f"f[{i}, {c}]"
        raise ValueError(f"f must be finite; {where} = {arr[i, c]!r}")
    return arr, m


def bind_nd(meth, prepared, f, cond_limit, out):
    """``bind`` on the cells engine (``prepared`` a ``PreparedND``)."""
    from sphconv.api.core import BoundCall, GradientResult

    if not isinstance(prepared, PreparedND):
        raise ValueError(f"prepared must be what sphconv.prepare returns; got "
                         f"{type(prepared).__name__}")
    if prepared.dim not in meth.dims:
        raise ValueError(f"method {meth.name!r} runs in {meth.dims} dimensions, not "
                         f"{prepared.dim}")
    f2, m = field(prepared, f)
    if out is None:
        grad3, view, cond, flag = prepared.new_buffers(m)
        out = GradientResult(view, cond, flag, prepared.neighbours,
                             (grad3, np.empty_like(f2)))
    elif not (isinstance(out, GradientResult) and out.neighbours is prepared.neighbours
              and out.work is not None and out.work[1].shape == f2.shape):
        raise ValueError("out must be a GradientResult of an earlier call on the same "
                         "Prepared with a field of the same shape")
    return BoundCall(prepared, meth, f2, cond_limit, out), out


def kernel_sums(x, h, kernel="cubic_spline", kappa=None) -> np.ndarray:
    """``sum_j W_ij`` at every particle (self included), the SPH number density, for x
    of shape (N,) or (N, d): what Shepard volumes ``1 / sum_j W_ij`` are made of."""
    from sphconv.methods.cells.plain import kernel_sum_nd
    from sphconv.methods.cells.rk import rk_tables

    arr = np.asarray(x)
    prep = prepare_nd(arr, np.ones(arr.shape[0]), h, kernel, kappa, shape_1d=arr.ndim == 1)
    grad3, _, out, flag = prep.new_buffers(None)
    cl = prep.neighbours
    kernel_sum_nd(prep.x, prep.volume, np.zeros((prep.n, 1)), prep.h, prep.kernel.index,
                  prep.qscale, prep.norm, prep.radius, cl.start, cl.shape, 0,
                  rk_tables(prep.dim, 0), math.inf, cl.order, grad3, out, flag)
    return out
