"""Scenes to cases, shared set-up, evaluation and timing of one group of cases.

Contract
--------
``expand(study)`` turns every scene into exactly the cases it asks for (the
per-method eta lists are honoured, a layout's swept parameters and seeds multiply
only the layouts that take them) and merges identical cases across scenes.
``compute_group`` computes one group of cases that share their particles: particles
once, neighbour windows once per (kernel, kappa, eta), each field once, then times
every method on them and returns one row per case (the columns of
``sphconv.schema``).  Running a whole study into a results folder (cache, plan,
signals, tables) is ``sphconv.runner.run_study``.

One row per (scene, case) goes into the tables; a case shared by two scenes is
computed once and appears under both scene names with the same ``case_id``.
"""
from __future__ import annotations

import functools
import hashlib
import json
import math
from dataclasses import asdict, make_dataclass
from pathlib import Path

import numpy as np

from .api import bind, prepare
from .config import Scene, Study
from .fields import FieldSpec, make_field
from .kernels import get_kernel
from .particles import get_layout, make_particles, n_intervals
from .policy import apply_policy
from .schema import COLUMNS, failed_row, result_row
from .statuses import FLAG_FEW, FLAG_ILLCOND, FLAG_OVERFLOW, FLAG_SINGULAR, ROUNDOFF_FACTOR
from .threads import limit_threads
from .timing import Timing, measure

__all__ = ["Case", "expand", "evaluate_case", "compute_group", "group_cases", "by_windows",
           "failed_case_row", "code_version"]

_EPS = np.finfo(np.float64).eps


@functools.cache
def code_version() -> str:
    """Hash of every source file of the package (:func:`source_hash` of sphconv/): a
    change to any module, or a module split or renamed, gives a new version, so the
    cache never serves a case computed by other code.  No list of modules to keep up:
    a change to plots or the CLI also gives a new version (it recomputes; it is never
    wrong).  Computed once per process: the code a process runs is the code it loaded."""
    return source_hash(Path(__file__).resolve().parent)


def source_hash(root: Path) -> str:
    """16 hex digits of the SHA-256 of every ``*.py`` below ``root`` (subfolders
    included), each as its relative path and its bytes, in sorted order of the paths."""
    h = hashlib.sha256()
    for rel in sorted(p.relative_to(root).as_posix() for p in root.rglob("*.py")):
        h.update(rel.encode() + b"\0" + (root / rel).read_bytes() + b"\0")
    return h.hexdigest()[:16]


class _CaseMethods:
    """What a ``Case`` derives from its fields."""

    __slots__ = ()

    @property
    def layout_kwargs(self) -> dict:
        """The layout parameters as keyword arguments of ``make_particles``."""
        return json.loads(self.layout_params)

    @property
    def particles_key(self) -> tuple:
        """Cases with equal keys have the same particles."""
        return (self.layout, self.layout_params, self.seed, self.a, self.b, self.dx, self.volumes)

    @property
    def windows_key(self) -> tuple:
        """Cases with equal keys have the same neighbour windows."""
        return self.particles_key + (self.kernel, self.kappa, self.eta)

    @property
    def h(self) -> float:
        return self.eta * self.dx

    @property
    def n_particles(self) -> int:
        return get_layout(self.layout).count(n_intervals(self.a, self.b, self.dx),
                                             self.layout_kwargs)

    def field(self) -> FieldSpec:
        return make_field(self.function_name, **json.loads(self.function_params))

    def key(self, version: str) -> str:
        """The cache key (and ``case_id``): a hash of every field and the code version."""
        blob = json.dumps(asdict(self), sort_keys=True) + version
        return hashlib.sha256(blob.encode()).hexdigest()[:20]


#: One computation: a field, a method, and everything that fixes the particles.  A
#: frozen dataclass whose fields are the "case" columns of ``sphconv.schema`` (declared
#: there once, with their types and meaning), in table order.
Case = make_dataclass(
    "Case", [(c.name, c.type) for c in COLUMNS if c.group == "case"], bases=(_CaseMethods,),
    frozen=True, namespace={"__module__": __name__, "__doc__": "One computation: a field, a "
                            "method, and everything that fixes the particles (fields: the "
                            "'case' columns of sphconv.schema)."})


def _scene_cases(scene: Scene):
    vol = scene.volumes or ("uniform" if get_layout(scene.layout).uniform_volumes else "voronoi")
    for fspec in scene.functions:
        for method in scene.methods:
            for eta in scene.eta[method]:
                for dx in scene.dx:
                    for kname in scene.kernels:
                        kern = get_kernel(kname)
                        kappa = kern.kappa if scene.kappa is None else scene.kappa
                        for layout_params in scene.layout_params:
                            for seed in scene.seeds:
                                yield Case(
                                    function=fspec.label, function_name=fspec.name,
                                    function_params=fspec.params_json, method=method,
                                    kernel=kname, kappa=float(kappa), eta=float(eta),
                                    layout=scene.layout, layout_params=layout_params,
                                    seed=int(seed), a=scene.domain[0], b=scene.domain[1],
                                    dx=float(dx), volumes=vol,
                                    cond_limit=float(scene.cond_limit),
                                    singular=scene.singular)


def expand(study: Study):
    """Return ``(rows, unique)``: (scene name, case) pairs and the merged case -> Timing."""
    rows, unique = [], {}
    for scene in study.scenes:
        for case in _scene_cases(scene):
            rows.append((scene.name, case))
            unique.setdefault(case, scene.timing)
    return rows, unique


# --------------------------------------------------------------- evaluation


def _rms(e):
    """Root mean square of ``e``; NaN if empty.  Where the squares overflow although every
    value is finite (errors above ~1e154), the same mean is taken of ``e / max|e|`` and
    scaled back, so a finite error never has an infinite RMS."""
    if not e.size:
        return math.nan
    with np.errstate(over="ignore"):
        r = float(np.sqrt(np.mean(e * e)))
    if math.isinf(r) and np.isfinite(e).all():
        m = float(np.max(np.abs(e)))
        r = m * float(np.sqrt(np.mean((e / m) ** 2)))
    return r


def evaluate_case(case: Case, prepared, f, exact, timing: Timing):
    """Run and time one case on prepared particles; return ``(row, result)``."""
    x = prepared.x
    call, res = bind(case.method, prepared, f, case.cond_limit)
    fixed = {"n": 0, "used": "", "grad": None}

    def evaluate():  # what is timed: the jitted gradient and the singular policy
        call()
        fixed["n"], fixed["used"] = apply_policy(case.singular, case.method, prepared, f,
                                                 case.cond_limit, res)
        if fixed["grad"] is None:  # the first call's result is the one kept
            fixed["grad"] = res.grad.copy()

    with limit_threads(call.threads):  # the whole timing at the thread count it uses
        timed = measure(evaluate, timing)
    grad = fixed["grad"]
    if not np.array_equal(grad, res.grad, equal_nan=True):
        raise RuntimeError("repeated evaluations gave different results")
    with np.errstate(all="ignore"):  # inf and NaN are counted below, never warned about
        err = grad - exact
        finite = np.isfinite(grad)
        radius = prepared.radius
        interior = (x - case.a >= radius) & (case.b - x >= radius)
        cond = res.cond[~np.isnan(res.cond)]
        cond_max = float(np.max(cond)) if cond.size else math.nan
        floor = _roundoff_floor(prepared, f, case.h, cond)
        n_sing = res.n_singular
        n_nonfinite = int(np.count_nonzero(~finite))
        rmse_finite = _rms(err[finite])
        status = _status(res.flag, finite, fixed["n"], rmse_finite, floor)
        norms = dict(rmse=_rms(err), rmse_finite=rmse_finite, rmse_interior=_rms(err[interior]),
                     max_error=float(np.max(np.abs(err))), l1=float(np.mean(np.abs(err))))
    row = result_row(
        n_particles=int(x.size), h=case.h,
        **norms, n_interior=int(np.count_nonzero(interior)),
        n_nonfinite=n_nonfinite, n_singular=n_sing,
        n_few=int(np.count_nonzero(res.flag == FLAG_FEW)),
        n_overflow=int(np.count_nonzero(res.flag == FLAG_OVERFLOW)),
        n_illcond=int(np.count_nonzero((res.flag == FLAG_SINGULAR) | (res.flag == FLAG_ILLCOND))),
        cond_max=cond_max, nbr_min=int(res.n_neighbours.min()), nbr_max=int(res.n_neighbours.max()),
        n_pairs=prepared.neighbours.n_pairs, roundoff_floor=floor,
        time_s=timed.median, time_min_s=timed.min, time_max_s=timed.max,
        time_iqr_s=timed.iqr, repeats=timed.samples, loops=timed.loops,
        time_unstable=int(timed.unstable), compile_s=max(0.0, timed.first_s - timed.median),
        threads=int(call.threads),
        n_fixed=int(fixed["n"]), fallback=fixed["used"],
        status=status, message="",
    )
    return row, res


def _roundoff_floor(prepared, f, h, cond) -> float:
    """Estimated round-off level of the error: each particle's sums carry about eps *
    max|f| * sum|b_j| / h, with sum|b_j| ~ 2 norm w(0) for any kernel, amplified by the
    RMS condition number.  NaN where it is not finite (a field near the largest double:
    then no error is "at round-off")."""
    fin = cond[np.isfinite(cond)]
    amp = float(np.sqrt(np.mean(fin * fin))) if fin.size else 1.0
    floor = (_EPS * float(np.max(np.abs(f))) * 2.0 * prepared.norm
             * float(prepared.kernel.w(0.0)) / h * max(1.0, amp))
    return floor if math.isfinite(floor) else math.nan


def _status(flag, finite, n_fixed, rmse_finite, floor) -> str:
    """The case status (``sphconv.statuses``, the worst that applies): a non-finite
    gradient no flag explains is ``nonfinite``; else overflow-flagged particles make it
    ``overflow``, other flagged NaN ``singular``, flagged particles given values
    ``fallback``; a finite case is ``roundoff`` within ROUNDOFF_FACTOR of its floor."""
    flagged = flag != 0
    if np.any(~finite & ~flagged):
        return "nonfinite"
    if np.any(~finite):
        return "overflow" if np.any(~finite & (flag == FLAG_OVERFLOW)) else "singular"
    if n_fixed and flagged.any():
        return "fallback"
    return "roundoff" if rmse_finite <= ROUNDOFF_FACTOR * floor else "ok"


def by_windows(cases) -> list[list]:
    """``cases`` (sharing particles) grouped by the neighbour windows they share, in
    order of first appearance."""
    groups: dict = {}
    for c in cases:
        groups.setdefault(c.windows_key, []).append(c)
    return list(groups.values())


def failed_case_row(case: Case, exc: BaseException, threads: int):
    """The row of a case that raised ``exc`` (``sphconv.schema.failed_row``)."""
    return failed_row(case.n_particles, case.h, threads, f"{type(exc).__name__}: {exc}")


# -------------------------------------------------------------------- groups


def group_cases(cases):
    """Cases grouped so each group shares its particles: the unit of work of a run."""
    groups: dict = {}
    for c in cases:
        groups.setdefault(c.particles_key, []).append(c)
    return list(groups.values())


def compute_group(cases, timings, threads, want_particles=(), on_start=None):
    """Compute one group of cases sharing particles; yield ``(case, row, payload)``.

    Particles are built once, neighbour windows once per (kernel, kappa, eta), each
    field once.  An exception fails only the cases it touches (status "failed").
    ``payload`` holds the per-particle arrays for the cases in ``want_particles``.
    ``on_start(case)``, if given, is called as each case starts (before its set-up).
    Everything here is plain data in and out, so an executor may run it elsewhere.
    """
    first = cases[0]
    if on_start is not None:
        on_start(first)
    try:
        x, vol = make_particles(first.layout, first.a, first.b, first.dx, seed=first.seed,
                                volumes=first.volumes, **first.layout_kwargs)
    except Exception as exc:  # a failed set-up fails its cases, the run goes on
        for c in cases:
            yield c, failed_case_row(c, exc, threads), None
        return
    fields: dict = {}
    for group in by_windows(cases):
        c0 = group[0]
        try:
            prep, prep_exc = prepare(x, vol, c0.h, c0.kernel, c0.kappa), None
        except Exception as exc:
            prep, prep_exc = None, exc
        for c in group:
            payload = None
            if on_start is not None and c is not first:
                on_start(c)
            try:
                if prep_exc is not None:
                    raise prep_exc
                fkey = (c.function_name, c.function_params)
                if fkey not in fields:
                    fields[fkey] = c.field()(x)
                f, exact = fields[fkey]
                row, res = evaluate_case(c, prep, f, exact, timings[c])
                if c in want_particles:
                    payload = (x, vol, f, exact, res)
            except (KeyboardInterrupt, MemoryError):
                raise
            except Exception as exc:
                row = failed_case_row(c, exc, threads)
            yield c, row, payload

