"""Evaluations: ``gradient``, ``run_prepared``, ``bind`` and ``evaluate_into``, one of
each whatever the dimension.

Contract
--------
``gradient(method, x, volume, f, h, ...)`` is ``prepare`` (``sphconv.api.prepared``)
then one call of the method's routine on the engine ``prepare`` chose.
``run_prepared(method, prepared, f)`` evaluates on a ``Prepared`` (only the field,
method and ``cond_limit`` are checked); ``bind`` validates and allocates once and
returns a zero-argument call that only runs the routine, for a timing loop.
``evaluate_into`` is the one place that calls a routine (``_run``: ``Method.routine``
of the line engine with its 14 plain arguments; ``_run_cells``: ``Method.nd_routine``
of the cells engine with its 17; ``_run_plugin``: a user's method); everything in
sphconv and benchmarks/ goes through it.

Shapes: ``f`` of shape (n,) is one field, (n, m) m fields on the same particles (one
factorisation per particle serves every component, on the cells engine).  ``grad`` has
shape (n,) or (n, m) for 1D x of shape (n,), (n, d) or (n, m, d) for x of shape (n, d).
On the cells engine the routine reads ``f`` permuted to cell order (one gather per call,
into a buffer of the bound call) and writes each particle's results at its original
index.  A line ``Prepared`` runs on its ``as_cells`` twin a method without a line
routine or a field of shape (n, m).

Method names are resolved by ``sphconv.plugin.run.get_method``: a built-in one of
``sphconv.METHODS``, else a user's (``sphconv.plugin``).
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike

from sphconv.api.checks import first_nonfinite, flag_overflow, flag_overflow_rows
from sphconv.api.prepared import (Prepared, check_finite, positive_number, prepare, prepare_cells,
                                  real_array)
from sphconv.api.result import GradientResult
from sphconv.compilenote import first_call, is_warm
from sphconv.methods import Method
from sphconv.methods.cells.engine import take_rows
from sphconv.methods.cells.plain import kernel_sum_nd
from sphconv.methods.cells.rk import rk_tables
from sphconv.plugin.contract import Context, read_only
from sphconv.plugin.run import get_method
from sphconv.statuses import FLAG_ILLCOND
from sphconv.threads import limit_threads, threads_for

__all__ = ["gradient", "DEFAULT_COND_LIMIT", "bind", "run_prepared", "evaluate_into",
           "BoundCall", "kernel_sums"]

#: Default bound on the scaled condition number.  Round-off in the corrected
#: gradient grows like cond * eps; 1e12 keeps that below about 1e-4 relative,
#: and every healthy case of the paper's study stays orders of magnitude below
#: it (see docs, stability matrix).
DEFAULT_COND_LIMIT = 1e12


def evaluate_into(prepared: Prepared, method: Method, f: np.ndarray, cond_limit: float,
                  out: GradientResult) -> None:
    """Run ``method``'s jitted routine on ``prepared`` particles, writing into ``out``.

    The one call of a routine in sphconv: no validation and no allocation, so that a
    timed loop measures the routine alone.  ``f`` must be a contiguous float64 array of
    shape (n,) (``bind`` and ``run_prepared`` check it), ``out`` a ``GradientResult`` of
    ``prepared.new_result()`` (line engine) or of ``bind`` (cells engine); ``out.grad``,
    ``out.cond`` and ``out.flag`` are overwritten.  The engine is ``prepared``'s.
    """
    cells = prepared.engine == "cells"
    routine = method.nd_routine if cells else method.routine
    run = (_run_plugin if method.engine == "plugin" else _run_cells) if cells else _run
    if not is_warm(routine):  # the first call in this process: compiles, or loads the cache
        with first_call(routine, f"{method.name} ({routine.__name__})"):
            run(prepared, routine, method.order, f, cond_limit, out)
        return
    run(prepared, routine, method.order, f, cond_limit, out)


def _run(prepared, routine, order, f, cond_limit, out):
    """The line engine: the routine's 14 plain arguments (``sphconv.methods.registry``)."""
    w = prepared.neighbours
    routine(prepared.x, prepared.volume, f, prepared.h, prepared.kernel.index, prepared.qscale,
            prepared.norm, w.lo, w.hi, order, float(cond_limit), out.grad, out.cond, out.flag)
    flag_overflow(out.grad, out.flag)  # what no flag explains yet: an overflowed sum


def _run_cells(prepared, routine, order, f, cond_limit, out):
    """The cells engine: f (n, m) in the caller's order is gathered into cell order, the
    results are written in the caller's order."""
    grad3, fs = out.work
    cl = prepared.neighbours
    take_rows(f, cl.order, fs)
    routine(prepared.x, prepared.volume, fs, prepared.h, prepared.kernel.index, prepared.qscale,
            prepared.norm, prepared.radius, cl.start, cl.shape, order,
            rk_tables(prepared.dim, order), float(cond_limit), cl.order, grad3, out.cond,
            out.flag)
    flag_overflow_rows(grad3.reshape(prepared.n, -1), out.flag)


def _run_plugin(prepared, routine, order, f, cond_limit, out):
    """A user's method (``routine`` a ``sphconv.plugin.run.PluginRoutine``) on the cells
    engine's particles, the counterpart of ``_run_cells``: the field is gathered into
    cell order, the user's function fills fresh outputs (NaN, NaN, 0), and the results
    are written back in the caller's order, flagged particles set to NaN and non-finite
    unflagged ones flagged ``overflow`` (``checks.flag_overflow_rows``)."""
    grad3, fs = out.work
    perm = prepared.neighbours.order
    take_rows(f, perm, fs)
    n, m, d = grad3.shape
    g = np.full((n, m, d), np.nan)
    c = np.full(n, np.nan)
    fl = np.zeros(n, dtype=np.int8)
    routine.user(Context(prepared, read_only(fs), float(cond_limit), g, c, fl))
    bad = (fl < 0) | (fl > FLAG_ILLCOND)
    if bad.any():
        i = int(np.argmax(bad))
        raise RuntimeError(f"method {routine.__name__!r} wrote flag {int(fl[i])} at particle "
                           f"{int(perm[i])}; a method's flags are 0 (ok) to "
                           f"{FLAG_ILLCOND} (sphconv.statuses)")
    grad3[perm] = g
    out.cond[perm] = c
    out.flag[perm] = fl
    grad3[out.flag != 0] = np.nan  # rule 6: a flagged particle returns NaN
    flag_overflow_rows(grad3.reshape(n, -1), out.flag)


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


def _cells_field(prepared: Prepared, f) -> tuple[np.ndarray, int | None]:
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


def _bind_cells(meth, prepared, f, cond_limit, out):
    """``bind`` on the cells engine (``prepared.engine == "cells"``)."""
    if prepared.dim not in meth.dims:
        raise ValueError(f"method {meth.name!r} runs in {meth.dims} dimensions, not "
                         f"{prepared.dim}")
    f2, m = _cells_field(prepared, f)
    if out is None:
        grad3, view, cond, flag = prepared.new_buffers(m)
        out = GradientResult(view, cond, flag, prepared.neighbours,
                             (grad3, np.empty_like(f2)))
    elif not (isinstance(out, GradientResult) and out.neighbours is prepared.neighbours
              and out.work is not None and out.work[1].shape == f2.shape):
        raise ValueError("out must be a GradientResult of an earlier call on the same "
                         "Prepared with a field of the same shape")
    return BoundCall(prepared, meth, f2, cond_limit, out), out


def bind(method: str, prepared: Prepared, f: ArrayLike,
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
    positive_number("cond_limit", cond_limit)
    if not isinstance(prepared, Prepared):
        raise ValueError(f"prepared must be what sphconv.prepare returns; got "
                         f"{type(prepared).__name__}")
    if prepared.engine == "line" and (meth.routine is None or np.ndim(f) == 2):
        prepared = prepared.as_cells
    if prepared.engine == "cells":
        return _bind_cells(meth, prepared, f, float(cond_limit), out)
    f = real_array("f", f, prepared.n)
    check_finite("f", f)
    if out is None:
        out = prepared.new_result()
    elif not (isinstance(out, GradientResult) and out.neighbours is prepared.neighbours):
        raise ValueError("out must be a GradientResult of an earlier call on the same "
                         "Prepared (run_prepared(..., out=res) with res from that Prepared)")
    call = BoundCall(prepared, meth, f, float(cond_limit), out)
    return call, out


def run_prepared(method: str, prepared: Prepared, f: ArrayLike,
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
        positions in d = 1, 2, 3 dimensions (the cells engine).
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
    get_method(method)
    positive_number("cond_limit", cond_limit)
    return run_prepared(method, prepare(x, volume, h, kernel, kappa), f, cond_limit)


def kernel_sums(x, h, kernel="cubic_spline", kappa=None) -> np.ndarray:
    """``sum_j W_ij`` at every particle (self included), the SPH number density, for x
    of shape (N,) or (N, d): what Shepard volumes ``1 / sum_j W_ij`` are made of."""
    arr = np.asarray(x)
    prep = prepare_cells(arr, np.ones(arr.shape[0]), h, kernel, kappa, shape_1d=arr.ndim == 1)
    grad3, _, out, flag = prep.new_buffers(None)
    cl = prep.neighbours
    kernel_sum_nd(prep.x, prep.volume, np.zeros((prep.n, 1)), prep.h, prep.kernel.index,
                  prep.qscale, prep.norm, prep.radius, cl.start, cl.shape, 0,
                  rk_tables(prep.dim, 0), math.inf, cl.order, grad3, out, flag)
    return out
