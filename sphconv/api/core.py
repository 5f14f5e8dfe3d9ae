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
    >>> a = sphconv.api.core.run_prepared("rk2", prep, np.sin(x))
    >>> bool(np.array_equal(a.grad, sphconv.gradient("rk2", x, vol, np.sin(x), 0.3).grad))
    True

``bind`` goes one step further for a timing loop: it validates and allocates once and
returns a zero-argument call that only runs the routine.  ``evaluate_into`` is the one
place that calls a routine (``_run``: ``Method.routine`` of the line engine with its 14
plain arguments; ``_run_nd``: ``Method.nd_routine`` of the cells engine with its 17);
everything in sphconv and benchmarks/ goes through it.

Two and three dimensions
------------------------
x of shape (N, d), d = 1, 2, 3, runs on the cells engine (``sphconv.api.nd``: a cell
list instead of windows, ``Prepared`` becomes ``api_nd.PreparedND``); ``grad`` then has
shape (N, d), or (N, m, d) for m fields given as f of shape (N, m).  x of shape (N,)
stays on the line engine unless the method has no line routine (``rk1_ig``,
``rk2_ig``) or f has m columns; such calls run on the cells engine with d = 1 and keep
the 1D result shapes, (N,) or (N, m).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike

from sphconv.api.checks import first_nonfinite, flag_overflow, flag_overflow_rows, scan_particles
from sphconv.compilenote import first_call, is_warm
from sphconv.api.nd import PreparedND, bind_nd, prepare_nd, take_rows
from sphconv.kernels import Kernel, get_kernel
from sphconv.methods import Method, get_method
from sphconv.methods.cells.rk import rk_tables
from sphconv.neighbours import windows_and_pairs
from sphconv.statuses import FLAG_NAMES
from sphconv.threads import limit_threads, threads_for

__all__ = ["gradient", "GradientResult", "DEFAULT_COND_LIMIT", "prepare", "Prepared", "Windows",
           "bind", "run_prepared", "evaluate_into", "BoundCall"]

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
    grad : ndarray of float64, shape (n,), (n, d) or (n, m, d)
        The gradient at every particle (shapes: module docstring); NaN where
        ``flag != 0`` (unless a singular policy of a study filled it in, which that study
        counts).
    cond : ndarray of float64, shape (n,)
        Scaled condition number of the particle's correction (NaN for methods that
        invert nothing).
    flag : ndarray of int8, shape (n,)
        0 ok, else a code of ``sphconv.statuses.FLAG_NAMES`` (too few neighbours,
        singular, ill-conditioned).
    n_neighbours : ndarray of int64, shape (n,)
        Neighbours of each particle, the particle itself included (read-only; computed
        on first access from ``neighbours`` and shared by every result on them).
    neighbours : Windows or CellList
        The neighbour structure the evaluation used (``CellList`` on the cells engine).
    """

    grad: np.ndarray
    cond: np.ndarray
    flag: np.ndarray
    neighbours: "Windows"
    #: Internal: the cells engine's buffers ``(grad3, f_cells)`` (None on the line engine).
    work: tuple | None = None

    @property
    def n_neighbours(self) -> np.ndarray:
        return self.neighbours.n_neighbours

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

    The d-dimensional sibling is ``sphconv.neighbours.cells.CellList``, with the same
    ``n_neighbours`` and ``n_pairs``, read by the routines of the cells engine.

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
    def build(cls, x: np.ndarray, radius: float) -> "Windows":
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

    @property
    def pairs_estimate(self) -> int:
        """Pairs an evaluation visits (exact here), for the threads choice."""
        return self.neighbours.n_pairs

    @functools.cached_property
    def as_nd(self):
        """These particles on the cells engine (``sphconv.api.nd``), as x of shape (n, 1):
        what a method without a line routine, or a field of shape (n, m), runs on.
        Results keep the 1D shapes."""
        return prepare_nd(self.x, self.volume, self.h, self.kernel.name, self.kappa,
                          shape_1d=True)

    def new_result(self) -> GradientResult:
        """Output arrays for one evaluation (uninitialised; every routine writes all of them)."""
        n = self.n
        return GradientResult(np.empty(n), np.empty(n), np.empty(n, dtype=np.int8),
                              self.neighbours)


def _array(name, a, n=None):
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


def _finite(name, arr):
    bad = first_nonfinite(arr)
    if bad >= 0:
        raise ValueError(f"{name} must be finite; {name}[{bad}] = {arr[bad]!r}")


def _positive_number(name, value, finite=True):
    if isinstance(value, bool) or not (
            isinstance(value, (int, float, np.integer, np.floating)) and value > 0
            and (not finite or math.isfinite(value))):
        kind = "a positive finite number" if finite else "a positive number"
        raise ValueError(f"{name} must be {kind}; got {value!r}")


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


def prepare(x: ArrayLike, volume: ArrayLike, h: float, kernel: str = "cubic_spline",
            kappa: float | None = None) -> Prepared | PreparedND:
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
    >>> grads = {(m, name): sphconv.api.core.run_prepared(m, prep, f).grad
    ...          for m in ("kgc", "rk2") for name, f in fields.items()}
    >>> grads["rk2", "cube"].shape == x.shape
    True
    >>> call, res = sphconv.api.core.bind("rk2", prep, fields["sin"])
    >>> call()  # the routine alone, into res.grad, res.cond, res.flag
    >>> bool(np.array_equal(res.grad, grads["rk2", "sin"]))
    True
    """
    if np.ndim(x) >= 2:  # (N, d); more axes get api_nd's message naming the shapes
        return prepare_nd(x, volume, h, kernel, kappa)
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
    nd = out.work is not None
    routine = method.nd_routine if nd else method.routine
    run = (_run_plugin if method.engine == "plugin" else _run_nd) if nd else _run
    if not is_warm(routine):  # the first call in this process: compiles, or loads the cache
        with first_call(routine, f"{method.name} ({routine.__name__})"):
            run(prepared, routine, method.order, f, cond_limit, out)
        return
    run(prepared, routine, method.order, f, cond_limit, out)


def _run(prepared, routine, order, f, cond_limit, out):
    w = prepared.neighbours
    routine(prepared.x, prepared.volume, f, prepared.h, prepared.kernel.index, prepared.qscale,
            prepared.norm, w.lo, w.hi, order, float(cond_limit), out.grad, out.cond, out.flag)
    flag_overflow(out.grad, out.flag)  # what no flag explains yet: an overflowed sum


def _run_nd(prepared, routine, order, f, cond_limit, out):
    """The cells engine (``sphconv.api.nd``): f (n, m) in the caller's order is gathered
    into cell order, the results are written in the caller's order."""
    grad3, fs = out.work
    cl = prepared.neighbours
    take_rows(f, cl.order, fs)
    routine(prepared.x, prepared.volume, fs, prepared.h, prepared.kernel.index, prepared.qscale,
            prepared.norm, prepared.radius, cl.start, cl.shape, order,
            rk_tables(prepared.dim, order), float(cond_limit), cl.order, grad3, out.cond,
            out.flag)
    flag_overflow_rows(grad3.reshape(prepared.n, -1), out.flag)


def _run_plugin(prepared, routine, order, f, cond_limit, out):
    """A user's method (``sphconv.plugin.run.PluginRoutine``), on the cells engine's
    prepared particles."""
    routine.run(prepared, f, cond_limit, out)


class BoundCall:
    """A validated evaluation, ready to run: ``call()`` runs ``evaluate_into`` into
    ``call.result`` with the thread count of ``call.threads`` (``sphconv.threads``:
    1 below the parallel crossover).  Made by ``bind``.

    Calling it inside ``limit_threads(call.threads)`` (what a study's timing loop does)
    skips the per-call switch of Numba's thread count.
    """

    __slots__ = ("prepared", "method", "f", "cond_limit", "result", "threads")

    def __init__(self, prepared, method, f, cond_limit, result):
        self.prepared, self.method, self.f = prepared, method, f
        self.cond_limit, self.result = cond_limit, result
        self.threads = threads_for(method.name, prepared.n, prepared.pairs_estimate)

    def __call__(self) -> None:
        if self.threads < numba.get_num_threads():
            with limit_threads(self.threads):
                evaluate_into(self.prepared, self.method, self.f, self.cond_limit, self.result)
        else:
            evaluate_into(self.prepared, self.method, self.f, self.cond_limit, self.result)


def bind(method: str, prepared: Prepared | PreparedND, f: ArrayLike,
         cond_limit: float = DEFAULT_COND_LIMIT,
         out: GradientResult | None = None) -> tuple[BoundCall, GradientResult]:
    """Validate once; return ``(call, result)``, where ``call()`` (a ``BoundCall``)
    re-runs the routine into ``result`` (a ``GradientResult``).

    ``call`` does nothing but ``evaluate_into`` with outputs preallocated (and the
    serial/parallel choice of ``sphconv.threads``), which is what a study times.
    ``method`` is a name of ``sphconv.METHODS``; ``f`` has shape (n,), finite.  ``out``:
    a ``GradientResult`` of an earlier call on the same ``prepared`` to write into again
    (no allocation; its arrays are overwritten), else a new one.
    """
    meth = get_method(method)
    _positive_number("cond_limit", cond_limit, finite=False)
    if isinstance(prepared, Prepared) and (meth.routine is None or np.ndim(f) == 2):
        prepared = prepared.as_nd
    if not isinstance(prepared, Prepared):
        return bind_nd(meth, prepared, f, float(cond_limit), out)
    f = _array("f", f, prepared.n)
    _finite("f", f)
    if out is None:
        out = prepared.new_result()
    elif not (isinstance(out, GradientResult) and out.neighbours is prepared.neighbours):
        raise ValueError("out must be a GradientResult of an earlier call on the same "
                         "Prepared (run_prepared(..., out=res) with res from that Prepared)")
    call = BoundCall(prepared, meth, f, float(cond_limit), out)
    return call, out


def run_prepared(method: str, prepared: Prepared | PreparedND, f: ArrayLike,
                 cond_limit: float = DEFAULT_COND_LIMIT,
                 out: GradientResult | None = None) -> GradientResult:
    """Gradient of ``f`` (shape (n,)) by ``method`` on ``prepared`` particles (see ``prepare``).

    The same numbers as ``gradient`` on the same inputs; only ``f``, ``method`` and
    ``cond_limit`` are checked (the particles were, by ``prepare``).  With ``out`` (a
    result of an earlier call on this ``prepared``) nothing is allocated: the call then
    costs the routine plus one pass over ``f``.
    """
    call, res = bind(method, prepared, f, cond_limit, out)
    call()
    return res


def gradient(method: str, x: ArrayLike, volume: ArrayLike, f: ArrayLike, h: float,
             kernel: str = "cubic_spline", kappa: float | None = None,
             cond_limit: float = DEFAULT_COND_LIMIT) -> GradientResult:
    """Gradient of the field ``f`` sampled at the particles ``x``.

    Parameters
    ----------
    method : str
        A name of ``sphconv.METHODS`` (``sphconv list`` prints them).
    x : array_like, shape (n,) or (n, d)
        Positions: strictly increasing in 1D (as in ``prepare``); any finite
        positions in d = 1, 2, 3 dimensions (``sphconv.api.nd``).
    volume : array_like, shape (n,)
        Volumes, positive.
    f : array_like, shape (n,) or (n, m)
        Field values at the particles, finite; m columns are m fields, all served by
        one factorisation per particle.
    h, kernel, kappa
        Smoothing length, kernel name and support in units of ``h``, as in ``prepare``.
    cond_limit : float, optional
        A particle whose scaled condition number exceeds it is flagged
        (``DEFAULT_COND_LIMIT``).

    Returns
    -------
    GradientResult
        ``grad`` of shape (n,) for 1D x, (n, d) for x of shape (n, d), with an axis of m
        after n for f of shape (n, m); ``cond``, ``flag`` and ``n_neighbours`` of
        shape (n,).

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
    meth = get_method(method)
    _positive_number("cond_limit", cond_limit, finite=False)
    prepared = prepare(x, volume, h, kernel, kappa)
    if isinstance(prepared, Prepared) and (meth.routine is None or np.ndim(f) == 2):
        prepared = prepared.as_nd
    return run_prepared(method, prepared, f, cond_limit)
