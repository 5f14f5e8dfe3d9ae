"""The public Python API: validate in Python, then call the jitted routine with plain arrays.

    >>> import numpy as np, sphconv
    >>> x, vol = sphconv.make_particles("nodes", 0.0, 2.0, 0.1)
    >>> res = sphconv.gradient("rk2", x, vol, (x - 1) ** 2, h=0.3)
    >>> float(np.max(np.abs(res.grad - 2 * (x - 1)))) < 1e-10
    True

Prepared state
--------------
``gradient`` does two things: ``prepare`` (validate the particles, find the neighbour
windows, scale the kernel), which returns a frozen ``Prepared``, and one call of the
method's jitted routine.  Everything ``prepare`` builds depends only on the particles,
``h`` and the kernel, so a caller that evaluates several methods or fields on the same
particles prepares once and reuses it; every further evaluation then costs only the
routine (see ``prepare`` for an example):

    >>> prep = sphconv.prepare(x, vol, h=0.3)
    >>> a = sphconv.api.run_prepared("rk2", prep, np.sin(x))
    >>> bool(np.array_equal(a.grad, sphconv.gradient("rk2", x, vol, np.sin(x), 0.3).grad))
    True

``bind`` goes one step further for a timing loop: it validates and allocates once and
returns a zero-argument call that only runs the routine.  ``evaluate_into`` is the one
place that calls a routine (``Method.routine``, with its 14 plain arguments); everything
in sphconv and benchmarks/ goes through it.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .kernels import Kernel, get_kernel
from .methods import Method, get_method
from .neighbours import windows
from .statuses import FLAG_NAMES

__all__ = ["gradient", "GradientResult", "DEFAULT_COND_LIMIT", "prepare", "Prepared", "Windows",
           "bind", "run_prepared", "evaluate_into"]

#: Default bound on the scaled condition number.  Round-off in the corrected
#: gradient grows like cond * eps; 1e12 keeps that below about 1e-4 relative,
#: and every healthy case of the paper's study stays orders of magnitude below
#: it (see README, stability matrix).
DEFAULT_COND_LIMIT = 1e12


@dataclass(frozen=True)
class GradientResult:
    """Per-particle gradient and diagnostics of one evaluation.

    Attributes
    ----------
    grad : ndarray of float64, shape (n,)
        The gradient at every particle; NaN where ``flag != 0`` (unless a singular
        policy of a study filled it in, which that study counts).
    cond : ndarray of float64, shape (n,)
        Scaled condition number of the particle's correction (NaN for methods that
        invert nothing).
    flag : ndarray of int8, shape (n,)
        0 ok, else a code of ``sphconv.statuses.FLAG_NAMES`` (too few neighbours,
        singular, ill-conditioned).
    n_neighbours : ndarray of int64, shape (n,)
        Neighbours of each particle, the particle itself included.
    """

    grad: np.ndarray
    cond: np.ndarray
    flag: np.ndarray
    n_neighbours: np.ndarray

    @property
    def n_singular(self) -> int:
        """Number of flagged particles (any nonzero flag)."""
        return int(np.count_nonzero(self.flag))

    def flag_counts(self) -> dict[str, int]:
        """Particles per flag name, for every nonzero flag (a flag no particle has counts 0)."""
        return {name: int(np.count_nonzero(self.flag == code))
                for code, name in FLAG_NAMES.items() if code}


@dataclass(frozen=True)
class Windows:
    """Neighbour structure of sorted 1D particles: the neighbours of particle i are the
    contiguous window ``lo[i] <= j < hi[i]`` (see ``sphconv.neighbours``).

    A d-dimensional neighbour structure (a cell list) would be a sibling of this class
    with the same ``n_neighbours`` and ``n_pairs``, read by the routines of its engine.

    Attributes
    ----------
    lo, hi : ndarray of int64, shape (n,)
        First neighbour and one past the last neighbour of each particle.
    """

    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def build(cls, x: np.ndarray, radius: float) -> "Windows":
        """The windows of sorted positions ``x`` (shape (n,)) for support ``radius``."""
        return cls(*windows(x, radius))

    @functools.cached_property
    def n_neighbours(self) -> np.ndarray:
        """Neighbours of each particle, itself included: int64, shape (n,), computed once
        and shared (read-only) by every result on these windows."""
        n = self.hi - self.lo
        n.flags.writeable = False
        return n

    @property
    def n_pairs(self) -> int:
        """Ordered pairs (i, j) an evaluation visits, ``(i, i)`` included."""
        return int(self.n_neighbours.sum())


@dataclass(frozen=True)
class Prepared:
    """Everything a gradient evaluation needs except the field: build it with ``prepare``.

    It depends only on the particles, ``h`` and the kernel, so one ``Prepared`` serves
    every method, field and ``cond_limit`` on those particles (see the module docstring).
    Its arrays are shared, not copied: do not modify them.

    Attributes
    ----------
    x : ndarray of float64, shape (n,)
        Particle positions, strictly increasing.
    volume : ndarray of float64, shape (n,)
        Particle volumes, positive.
    h : float
        Smoothing length.
    kernel : Kernel
        The smoothing kernel (``sphconv.get_kernel``).
    kappa : float
        Support of the kernel in units of ``h`` (the kernel's natural one unless given).
    radius : float
        Support radius ``kappa * h`` (a property).
    qscale, norm : float
        The kernel scaled to support ``kappa * h`` (``Kernel.scaled``).
    neighbours : Windows
        The neighbour structure for ``radius``.
    """

    x: np.ndarray
    volume: np.ndarray
    h: float
    kernel: Kernel
    kappa: float
    qscale: float
    norm: float
    neighbours: Windows

    @property
    def radius(self) -> float:
        """Support radius ``kappa * h``."""
        return self.kappa * self.h

    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.x.size)

    def new_result(self) -> GradientResult:
        """Output arrays for one evaluation (uninitialised; every routine writes all of them)."""
        n = self.n
        return GradientResult(np.empty(n), np.empty(n), np.empty(n, dtype=np.int8),
                              self.neighbours.n_neighbours)


def _array(name, a, n=None):
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1D array; got shape {arr.shape}")
    if n is not None and arr.size != n:
        raise ValueError(f"{name} has {arr.size} values but x has {n}; they must match")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f"{name} must be finite; {name}[{bad}] = {arr[bad]!r}")
    return arr


def _positive_number(name, value, finite=True):
    if isinstance(value, bool) or not (
            isinstance(value, (int, float, np.integer, np.floating)) and value > 0
            and (not finite or math.isfinite(value))):
        kind = "a positive finite number" if finite else "a positive number"
        raise ValueError(f"{name} must be {kind}; got {value!r}")


def _check_positions(x, volume):
    if np.any(volume <= 0):
        raise ValueError("volume must be positive at every particle")
    if x.size > 1 and np.any(np.diff(x) <= 0):
        bad = int(np.flatnonzero(np.diff(x) <= 0)[0])
        raise ValueError(
            f"x must be strictly increasing; x[{bad}] = {x[bad]!r} >= x[{bad + 1}] = {x[bad + 1]!r}"
            " (sort the particles and merge coincident ones)")


def prepare(x, volume, h, kernel="cubic_spline", kappa=None) -> Prepared:
    """Validate particles, ``h`` and the kernel; find the neighbours once.

    Parameters
    ----------
    x : array_like, shape (n,)
        Particle positions, finite and strictly increasing, n >= 1.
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
        ``run_prepared`` or ``bind`` as often as needed.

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
    x = _array("x", x)
    if x.size == 0:
        raise ValueError("x is empty; give at least one particle")
    volume = _array("volume", volume, x.size)
    _check_positions(x, volume)
    _positive_number("h", h)
    kern = get_kernel(kernel)
    if kappa is not None:
        _positive_number("kappa", kappa)
    qscale, norm = kern.scaled(kappa)
    support = kern.kappa if kappa is None else float(kappa)
    radius = support * float(h)
    return Prepared(x, volume, float(h), kern, support, qscale, norm, Windows.build(x, radius))


def evaluate_into(prepared: Prepared, method: Method, f: np.ndarray, cond_limit: float,
                  out: GradientResult) -> None:
    """Run ``method``'s jitted routine on ``prepared`` particles, writing into ``out``.

    The one call of a routine in sphconv: no validation and no allocation, so that a
    timed loop measures the routine alone.  ``f`` must be a contiguous float64 array of
    shape (n,) (``bind`` and ``run_prepared`` check it), ``out`` a ``GradientResult`` of
    ``prepared.new_result()``; ``out.grad``, ``out.cond`` and ``out.flag`` are overwritten.
    """
    w = prepared.neighbours
    method.routine(prepared.x, prepared.volume, f, prepared.h, prepared.kernel.kid,
                   prepared.qscale, prepared.norm, w.lo, w.hi, method.order, float(cond_limit),
                   out.grad, out.cond, out.flag)


def bind(method, prepared: Prepared, f, cond_limit=DEFAULT_COND_LIMIT):
    """Validate once; return ``(call, result)``, where ``call()`` re-runs the routine into
    ``result`` (a ``GradientResult``).

    ``call`` does nothing but ``evaluate_into`` with outputs preallocated, which is
    what a study times.  ``method`` is a name of ``sphconv.METHODS``; ``f`` has shape (n,).
    """
    meth = get_method(method)
    _positive_number("cond_limit", cond_limit, finite=False)
    f = _array("f", f, prepared.n)
    res = prepared.new_result()
    return functools.partial(evaluate_into, prepared, meth, f, float(cond_limit), res), res


def run_prepared(method, prepared: Prepared, f, cond_limit=DEFAULT_COND_LIMIT) -> GradientResult:
    """Gradient of ``f`` (shape (n,)) by ``method`` on ``prepared`` particles (see ``prepare``).

    The same numbers as ``gradient`` on the same inputs; only ``f``, ``method`` and
    ``cond_limit`` are checked (the particles were, by ``prepare``).
    """
    call, res = bind(method, prepared, f, cond_limit)
    call()
    return res


def gradient(method, x, volume, f, h, kernel="cubic_spline", kappa=None,
             cond_limit=DEFAULT_COND_LIMIT) -> GradientResult:
    """Gradient of the field ``f`` sampled at the particles ``x``.

    Parameters
    ----------
    method : str
        A name of ``sphconv.METHODS`` (``sphconv list`` prints them).
    x, volume : array_like, shape (n,)
        Positions (strictly increasing) and volumes (positive), as in ``prepare``.
    f : array_like, shape (n,)
        Field values at the particles, finite.
    h, kernel, kappa
        Smoothing length, kernel name and support in units of ``h``, as in ``prepare``.
    cond_limit : float, optional
        A particle whose scaled condition number exceeds it is flagged
        (``DEFAULT_COND_LIMIT``).

    Returns
    -------
    GradientResult
        ``grad``, ``cond``, ``flag`` and ``n_neighbours``, each of shape (n,).

    Raises
    ------
    ValueError
        Naming the problem and what is allowed, for unknown names, mismatched
        lengths, non-finite values, unsorted or coincident positions, non-positive
        volumes, h, kappa or cond_limit.

    See Also
    --------
    prepare, run_prepared : the same in two steps, to reuse the particles.
    """
    get_method(method)
    _positive_number("cond_limit", cond_limit, finite=False)
    prepared = prepare(x, volume, h, kernel, kappa)
    return run_prepared(method, prepared, f, cond_limit)
