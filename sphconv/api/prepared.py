"""``prepare``: particles, ``h`` and the kernel validated once, as a ``Prepared``.

Contract
--------
``prepare(x, volume, h, kernel, kappa)`` validates everything that depends only on the
particles, ``h`` and the kernel, finds the neighbours and scales the kernel, and returns
one frozen ``Prepared``.  The engine is chosen there, by the shape of x:

* x of shape (n,), strictly increasing: the line engine, on sorted 1D windows
  (``Windows``; ``Prepared.engine == "line"``);
* x of shape (n, d), d = 1, 2, 3: the cells engine, on a cell list
  (``sphconv.neighbours.cells.CellList``; ``engine == "cells"``), positions and volumes
  kept in cell order.  x of shape (n, 1) runs here too: that is how the cells engine is
  checked against the line engine in 1D.

The one other path is fixed by the particles too: a 1D ``Prepared`` also carries the
same particles on the cells engine (``Prepared.as_cells``, built on first use), for a
method without a line routine (``rk1_ig``, ``rk2_ig``, a user's method) or a field of
shape (n, m); results then keep the 1D shapes, (n,) or (n, m).

ValueError names the argument and what is allowed, for every input refused.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from sphconv.api.checks import first_nonfinite, scan_particles
from sphconv.api.result import GradientResult
from sphconv.kernels import Kernel, get_kernel
from sphconv.neighbours import windows_and_pairs
from sphconv.neighbours.cells import CellList
from sphconv.values import is_finite_real

__all__ = ["Prepared", "Windows", "prepare", "prepare_cells", "positive_number", "real_array", "check_finite",
           "MAX_COORD", "MIN_RADIUS"]

#: Largest |coordinate| and support radius, smallest support radius, on the cells
#: engine: squared distances must neither overflow nor vanish in float64
#: (1e150^2 = 1e300 < 1.8e308).
MAX_COORD = 1e150
MIN_RADIUS = 1e-150


@dataclass(frozen=True)
class Windows:
    """Neighbour structure of sorted 1D particles: the neighbours of particle i are the
    contiguous window ``lo[i] <= j < hi[i]`` (see ``sphconv.neighbours``).

    The cells engine's structure is ``sphconv.neighbours.cells.CellList``, with the same
    ``n_neighbours``.

    Attributes
    ----------
    lo, hi : ndarray of int64, shape (n,)
        First neighbour and one past the last neighbour of each particle.
    n_pairs : int
        Ordered pairs (i, j) an evaluation visits, ``(i, i)`` included.
    """

    lo: np.ndarray
    hi: np.ndarray
    n_pairs: int

    @classmethod
    def build(cls, x: np.ndarray, radius: float) -> Windows:
        """The windows of sorted positions ``x`` (shape (n,)) for support ``radius``."""
        return cls(*windows_and_pairs(x, radius))

    @functools.cached_property
    def n_neighbours(self) -> np.ndarray:
        """Neighbours of each particle, itself included: int64, shape (n,), computed once
        and shared (read-only) by every result on these windows."""
        n = self.hi - self.lo
        n.flags.writeable = False
        return n


@dataclass(frozen=True)
class Prepared:
    """Everything a gradient evaluation needs except the field: build it with ``prepare``.

    It depends only on the particles, ``h`` and the kernel, so one ``Prepared`` serves
    every method, field and ``cond_limit`` on those particles.  Its arrays are shared,
    not copied: do not modify them.

    Attributes
    ----------
    x : ndarray of float64, shape (n,) or (n, d)
        Positions: strictly increasing (line engine), or in cell order (cells engine,
        ``neighbours.x``).
    volume : ndarray of float64, shape (n,)
        Volumes, positive, in the order of ``x``.
    h : float
        Smoothing length.
    kernel : Kernel
        The smoothing kernel viewed in dimension ``dim`` (``Kernel.for_dim``).
    kappa : float
        Support of the kernel in units of ``h`` (the kernel's natural one unless given).
    qscale, norm : float
        The kernel scaled to support ``kappa * h`` (``Kernel.scaled``).
    neighbours : Windows or CellList
        The neighbour structure for ``radius``: it says the engine (``engine``).  A
        ``CellList``'s ``order`` maps cell order to the caller's.
    shape_1d : bool
        Cells engine only: the caller gave x of shape (n,), so results drop the axis of
        length d = 1.
    """

    x: np.ndarray
    volume: np.ndarray
    h: float
    kernel: Kernel
    kappa: float
    qscale: float
    norm: float
    neighbours: Windows | CellList
    shape_1d: bool = False

    @property
    def engine(self) -> str:
        """``"line"`` (sorted 1D windows) or ``"cells"`` (a cell list)."""
        return "line" if isinstance(self.neighbours, Windows) else "cells"

    @property
    def radius(self) -> float:
        """Support radius ``kappa * h``."""
        return self.kappa * self.h

    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.x.shape[0])

    @property
    def dim(self) -> int:
        """Spatial dimension d (1 on the line engine)."""
        return 1 if self.x.ndim == 1 else int(self.x.shape[1])

    @property
    def pairs_estimate(self) -> int:
        """Pairs an evaluation visits (exact on the line engine, a cheap upper estimate
        on the cells engine), for the threads choice."""
        if isinstance(self.neighbours, Windows):
            return self.neighbours.n_pairs
        return self.neighbours.n_pairs_estimate

    @functools.cached_property
    def as_cells(self) -> Prepared:
        """These particles on the cells engine: itself there; for a line ``Prepared``,
        x of shape (n, 1) (built once), what a method without a line routine or a field
        of shape (n, m) runs on, results keeping the 1D shapes."""
        if self.engine == "cells":
            return self
        return prepare_cells(self.x, self.volume, self.h, self.kernel.name, self.kappa,
                              shape_1d=True)

    def new_result(self) -> GradientResult:
        """Output arrays of one line-engine evaluation (uninitialised; every routine
        writes all of them)."""
        n = self.n
        return GradientResult(np.empty(n), np.empty(n), np.empty(n, dtype=np.int8),
                              self.neighbours)

    def new_buffers(self, m: int | None):
        """Cells engine: ``(grad3, grad, cond, flag)``, the routine's output
        (n, max(m, 1), d), the view the caller sees ((n, d), (n, m, d), or without the d
        axis for a 1D caller), and cond and flag."""
        n, d = self.n, self.dim
        grad3 = np.empty((n, m or 1, d))
        if m is None:
            view = grad3.reshape(n) if self.shape_1d else grad3.reshape(n, d)
        else:
            view = grad3.reshape(n, m) if self.shape_1d else grad3
        return grad3, view, np.empty(n), np.empty(n, dtype=np.int8)


def real_array(name, a, n=None):
    """``a`` as a C-contiguous float64 array of shape (n,), or ValueError naming ``name``
    (finiteness is checked by the callers, in one jitted pass: ``sphconv.api.checks``)."""
    if np.iscomplexobj(a):
        raise ValueError(f"{name} must be real; got a complex array (differentiate the real "
                         "and imaginary parts as two fields)")
    try:
        arr = np.ascontiguousarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of real numbers; got {type(a).__name__} "
                         f"({exc})") from None
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1D array; got shape {arr.shape}")
    if n is not None and arr.size != n:
        raise ValueError(f"{name} has {arr.size} values but x has {n}; they must match")
    return arr


def check_finite(name, arr):
    """ValueError naming ``name`` and the first non-finite element of ``arr``."""
    bad = first_nonfinite(arr)
    if bad >= 0:
        raise ValueError(f"{name} must be finite; {name}[{bad}] = {arr[bad]!r}")


def positive_number(name, value):
    """ValueError naming ``name`` unless ``value`` is a positive finite real number (the
    one rule of sphconv.values: no bool, no complex, no NaN, no inf)."""
    if not (is_finite_real(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number; got {value!r}")


def _check_positions(x, volume):
    """The particle checks of ``prepare``, in this order: finite x, finite volume,
    positive volume, strictly increasing x (one jitted pass, ``checks.scan_particles``)."""
    bad_x, bad_v, bad_pos, bad_order = scan_particles(x, volume)
    if bad_x >= 0:
        raise ValueError(f"x must be finite; x[{bad_x}] = {x[bad_x]!r}")
    if bad_v >= 0:
        raise ValueError(f"volume must be finite; volume[{bad_v}] = {volume[bad_v]!r}")
    if bad_pos >= 0:
        raise ValueError(f"volume must be positive at every particle; volume[{bad_pos}] = "
                         f"{volume[bad_pos]!r}")
    if bad_order >= 0:
        b = bad_order
        raise ValueError(
            f"x must be strictly increasing; x[{b}] = {x[b]!r} >= x[{b + 1}] = {x[b + 1]!r}"
            " (sort the particles and merge coincident ones)")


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


def prepare_cells(x, volume, h, kernel, kappa, shape_1d=False) -> Prepared:
    """``prepare`` on the cells engine: x of shape (N, d) (or (N,) with ``shape_1d``,
    results then dropping the axis of length 1); the cell list is built once."""
    pos = _positions(x, shape_1d)
    vol = _volumes(volume, pos.shape[0])
    positive_number("h", h)
    if kappa is not None:
        positive_number("kappa", kappa)
    kern = get_kernel(kernel).for_dim(pos.shape[1])
    qscale, norm = kern.scaled(kappa)
    support = kern.kappa if kappa is None else float(kappa)
    radius = support * float(h)
    if not MIN_RADIUS <= radius <= MAX_COORD:
        raise ValueError(f"the support radius kappa h = {radius:.3g} must lie in "
                         f"[{MIN_RADIUS:g}, {MAX_COORD:g}] so that squared distances stay "
                         "in float64's range; rescale the particles and h")
    cells = CellList.build(pos, radius)
    return Prepared(cells.x, np.ascontiguousarray(vol[cells.order]), float(h), kern,
                    support, qscale, norm, cells, shape_1d)


def prepare(x: ArrayLike, volume: ArrayLike, h: float, kernel: str = "cubic_spline",
            kappa: float | None = None) -> Prepared:
    """Validate particles, ``h`` and the kernel; find the neighbours once.

    Parameters
    ----------
    x : array_like, shape (n,) or (n, d)
        Particle positions, n >= 1: finite and strictly increasing for shape (n,) (the
        line engine); any finite positions of d = 1, 2, 3 coordinates for shape (n, d)
        (the cells engine).
    volume : array_like, shape (n,)
        Particle volumes, finite and positive.
    h : float
        Smoothing length, positive and finite.
    kernel : str, optional
        A name of ``sphconv.KERNELS`` (default the cubic spline).
    kappa : float, optional
        Support radius in units of ``h``; default the kernel's natural support.

    Returns
    -------
    Prepared
        Shared by every method and field on these particles: pass it to
        ``run_prepared`` or ``bind`` as often as needed.  Its ``engine`` is ``"line"``
        for x of shape (n,), ``"cells"`` for x of shape (n, d).

    Raises
    ------
    ValueError
        Naming the problem and what is allowed, for an empty, non-1D, non-finite,
        mismatched or unsorted input, a non-positive volume, h or kappa, or an
        unknown kernel.

    Notes
    -----
    The cost of ``gradient`` is this validation and neighbour search, O(n), plus the
    routine, O(n x neighbours).  A ``Prepared`` holds the first part for any number of
    evaluations: ``run_prepared`` then checks only the field (O(n)) before the routine,
    and the call returned by ``bind`` runs the routine alone.  A new ``h``, kernel or
    ``kappa`` needs a new ``Prepared`` (the neighbours depend on them); a new field,
    method or ``cond_limit`` does not.

    Examples
    --------
    >>> import numpy as np, sphconv
    >>> x, vol = sphconv.make_particles("cells", 0.0, 1.0, 0.01)
    >>> prep = sphconv.prepare(x, vol, h=0.03)
    >>> fields = {"sin": np.sin(x), "cube": x * x * x}
    >>> grads = {(m, name): sphconv.api.run_prepared(m, prep, f).grad
    ...          for m in ("kgc", "rk2") for name, f in fields.items()}
    >>> grads["rk2", "cube"].shape == x.shape
    True
    >>> call, res = sphconv.api.bind("rk2", prep, fields["sin"])
    >>> call()  # the routine alone, into res.grad, res.cond, res.flag
    >>> bool(np.array_equal(res.grad, grads["rk2", "sin"]))
    True
    """
    if np.ndim(x) >= 2:  # (N, d); more axes get _positions' message naming the shapes
        return prepare_cells(x, volume, h, kernel, kappa)
    x = real_array("x", x)
    if x.size == 0:
        raise ValueError("x is empty; give at least one particle")
    volume = real_array("volume", volume, x.size)
    _check_positions(x, volume)
    positive_number("h", h)
    kern = get_kernel(kernel)
    if kappa is not None:
        positive_number("kappa", kappa)
    qscale, norm = kern.scaled(kappa)
    support = kern.kappa if kappa is None else float(kappa)
    radius = support * float(h)
    return Prepared(x, volume, float(h), kern, support, qscale, norm, Windows.build(x, radius))
