"""Scenes to cases, shared set-up, running and timing.

Contract
--------
``expand(study)`` turns every scene into exactly the cases it asks for (the
per-method eta lists are honoured, seeds only matter for seeded layouts) and
merges identical cases across scenes.  ``run_study`` computes, for every case
not already in the cache, particles once per (layout, dx, seed, ...), neighbour
windows once per (particles, kernel, kappa, eta), each field once per particle
set, and then times every method on them.  Each finished case is appended to the
cache at once, so an interrupted or killed run loses nothing that had finished.

One row per (scene, case) goes into the tables; a case shared by two scenes is
computed once and appears under both scene names with the same ``case_id``.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import socket
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .api import bind, prepare
from .config import Scene, Study, Timing
from .errors import UserError
from .fields import FieldSpec, make_field
from .kernels import get_kernel
from .particles import make_particles, n_intervals, UNIFORM_LAYOUTS
from .policy import apply_policy

__all__ = ["Case", "expand", "evaluate_case", "run_study", "code_version", "RunSummary",
           "BYTES_PER_PARTICLE"]

#: Arrays held per particle while a case runs (x, volume, lo, hi, f, exact, grad,
#: cond, flag, error and temporaries), used for the up-front memory estimate.
BYTES_PER_PARTICLE = 112
_EPS = np.finfo(np.float64).eps
_CODE_MODULES = ("kernels", "particles", "neighbours", "methods", "api", "fields", "policy", "study")


def code_version() -> str:
    """Hash of the sources that compute a case's numbers (not plots or CLI)."""
    h = hashlib.sha256()
    here = Path(__file__).parent
    for name in _CODE_MODULES:
        h.update((here / f"{name}.py").read_bytes())
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class Case:
    """One computation: a field, a method, and everything that fixes the particles."""

    function: str
    function_name: str
    function_params: str
    method: str
    kernel: str
    kappa: float
    eta: float
    layout: str
    jitter: float
    ratio: float
    base: str
    gap: float
    seed: int
    a: float
    b: float
    dx: float
    volumes: str
    cond_limit: float
    singular: str

    @property
    def particles_key(self):
        return (self.layout, self.jitter, self.ratio, self.base, self.gap, self.seed, self.a,
                self.b, self.dx, self.volumes)

    @property
    def layout_params(self) -> dict:
        if self.layout == "jittered":
            return {"jitter": self.jitter, "base": self.base}
        if self.layout == "graded":
            return {"ratio": self.ratio}
        if self.layout == "pinched":
            return {"gap": self.gap}
        return {}

    @property
    def windows_key(self):
        return self.particles_key + (self.kernel, self.kappa, self.eta)

    @property
    def h(self) -> float:
        return self.eta * self.dx

    @property
    def n_particles(self) -> int:
        n = n_intervals(self.a, self.b, self.dx)
        return n if (self.layout == "cells" or
                     (self.layout == "jittered" and self.base == "cells")) else n + 1

    def field(self) -> FieldSpec:
        return make_field(self.function_name, **json.loads(self.function_params))

    def key(self, version: str) -> str:
        blob = json.dumps(asdict(self), sort_keys=True) + version
        return hashlib.sha256(blob.encode()).hexdigest()[:20]


def _scene_cases(scene: Scene):
    for fspec in scene.functions:
        for method in scene.methods:
            for eta in scene.eta[method]:
                for dx in scene.dx:
                    for kname in scene.kernels:
                        kern = get_kernel(kname)
                        kappa = kern.kappa if scene.kappa is None else scene.kappa
                        for jitter in scene.jitter:
                            for seed in scene.seeds:
                                vol = scene.volumes or ("uniform" if scene.layout in UNIFORM_LAYOUTS
                                                        else "voronoi")
                                yield Case(fspec.label, fspec.name, fspec.params_json, method,
                                           kname, float(kappa), float(eta), scene.layout,
                                           float(jitter), float(scene.ratio), scene.base,
                                           float(scene.gap), int(seed), scene.domain[0],
                                           scene.domain[1], float(dx), vol,
                                           float(scene.cond_limit), scene.singular)


def expand(study: Study):
    """Return ``(rows, unique)``: (scene name, case) pairs and the merged case -> Timing."""
    rows, unique = [], {}
    for scene in study.scenes:
        for case in _scene_cases(scene):
            rows.append((scene.name, case))
            unique.setdefault(case, scene.timing)
    return rows, unique


# --------------------------------------------------------------- evaluation


def _time(call, timing: Timing):
    times, spent = [], 0.0
    while len(times) < timing.min_repeats or (spent < timing.budget_s and len(times) < timing.max_repeats):
        t0 = time.perf_counter()
        call()
        dt = time.perf_counter() - t0
        times.append(dt)
        spent += dt
    return np.asarray(times)


def _rms(e):
    return float(np.sqrt(np.mean(e * e))) if e.size else math.nan


def evaluate_case(case: Case, prepared, f, exact, timing: Timing, threads: int):
    """Run and time one case on prepared particles; return ``(row, result)``."""
    import numba

    x = prepared[0]
    kern = prepared[2]
    call, res = bind(case.method, prepared, f, case.h, case.cond_limit)
    fixed = {"n": 0, "used": ""}

    def evaluate():  # what is timed: the jitted gradient and the singular policy
        call()
        fixed["n"], fixed["used"] = apply_policy(case.singular, case.method, prepared, f,
                                                 case.h, case.cond_limit, res)

    t0 = time.perf_counter()
    evaluate()  # the first call compiles (or loads from Numba's cache); its result is kept
    first = time.perf_counter() - t0
    grad = res.grad.copy()
    times = _time(evaluate, timing)
    if not np.array_equal(grad, res.grad, equal_nan=True):
        raise RuntimeError("repeated evaluations gave different results")
    err = grad - exact
    finite = np.isfinite(grad)
    radius = case.kappa * case.h
    interior = (x - case.a >= radius) & (case.b - x >= radius)
    cond = res.cond[~np.isnan(res.cond)]
    cond_max = float(np.max(cond)) if cond.size else math.nan
    # Round-off: each particle's sums carry about eps * max|f| * sum|b_j| / h, with
    # sum|b_j| ~ 2 norm w(0) for any kernel, amplified by its condition number.
    fin = cond[np.isfinite(cond)]
    amp = float(np.sqrt(np.mean(fin * fin))) if fin.size else 1.0
    _, norm = kern.scaled(case.kappa)
    floor = _EPS * float(np.max(np.abs(f))) * 2.0 * norm * float(kern.w(0.0)) / case.h * max(1.0, amp)
    n_sing = res.n_singular
    n_nonfinite = int(np.count_nonzero(~finite))
    rmse_finite = _rms(err[finite])
    if n_nonfinite and n_sing:
        status = "singular"
    elif n_sing and fixed["n"]:
        status = "fallback"
    elif n_nonfinite:
        status = "nonfinite"
    elif rmse_finite <= 10.0 * floor:
        status = "roundoff"
    else:
        status = "ok"
    q1, q3 = np.percentile(times, [25, 75])
    row = dict(
        n_particles=int(x.size), h=case.h,
        rmse=_rms(err), rmse_finite=rmse_finite, rmse_interior=_rms(err[interior]),
        max_error=float(np.max(np.abs(err))), l1=float(np.mean(np.abs(err))),
        n_interior=int(np.count_nonzero(interior)),
        n_nonfinite=n_nonfinite, n_singular=n_sing,
        n_few=int(np.count_nonzero(res.flag == 1)),
        n_illcond=int(np.count_nonzero(res.flag >= 2)),
        cond_max=cond_max, nbr_min=int(res.n_neighbours.min()), nbr_max=int(res.n_neighbours.max()),
        n_pairs=int(res.n_neighbours.sum()), roundoff_floor=floor,
        time_s=float(np.median(times)), time_min_s=float(times.min()), time_max_s=float(times.max()),
        time_iqr_s=float(q3 - q1), repeats=int(times.size),
        compile_s=max(0.0, first - float(np.median(times))), threads=int(threads),
        n_fixed=int(fixed["n"]), fallback=fixed["used"],
        status=status, message="",
    )
    del numba
    return row, res


def _failed_row(case: Case, exc: BaseException, threads: int):
    nan = math.nan
    return dict(n_particles=case.n_particles, h=case.h, rmse=nan, rmse_finite=nan,
                rmse_interior=nan, max_error=nan, l1=nan, n_interior=0, n_nonfinite=0,
                n_singular=0, n_few=0, n_illcond=0, cond_max=nan, nbr_min=0, nbr_max=0,
                n_pairs=0, roundoff_floor=nan, time_s=nan, time_min_s=nan, time_max_s=nan,
                time_iqr_s=nan, repeats=0, compile_s=nan, threads=int(threads),
                n_fixed=0, fallback="", status="failed", message=f"{type(exc).__name__}: {exc}")


# -------------------------------------------------------------------- running


@dataclass
class RunSummary:
    n_cases: int = 0
    n_cached: int = 0
    n_run: int = 0
    n_failed: int = 0
    n_corrupt: int = 0
    interrupted: bool = False
    out_dir: str = ""


def _matches(case: Case, conditions) -> bool:
    ident = asdict(case)
    for key, value in conditions:
        have = ident.get(key)
        if isinstance(have, float):
            try:
                if not math.isclose(have, float(value), rel_tol=1e-12):
                    return False
            except ValueError:
                return False
        elif str(have) != value:
            return False
    return True


def parse_particles_filter(text: str | None):
    """``--particles`` value: 'all' or comma-separated key=value conditions."""
    if text is None:
        return None
    if text.strip() == "all":
        return []
    names = set(Case.__dataclass_fields__)
    conds = []
    for part in text.split(","):
        if "=" not in part:
            raise UserError(f"--particles: expected key=value pairs or 'all'; got {part!r}")
        k, v = (s.strip() for s in part.split("=", 1))
        if k not in names:
            from .util import did_you_mean
            raise UserError(f"--particles: unknown key {k!r}{did_you_mean(k, names)}; "
                            f"allowed: {', '.join(sorted(names))}")
        conds.append((k, v))
    return conds


def check_memory(unique, allow_large=False):
    """Refuse, with the estimate, a study whose largest case would not fit in memory."""
    if not unique:
        return
    n_max = max(c.n_particles for c in unique)
    need = n_max * BYTES_PER_PARTICLE
    try:
        avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover
        return
    if need > 0.5 * avail and not allow_large:
        raise UserError(
            f"the largest case has {n_max:,} particles and needs about {need / 2**30:.1f} GiB "
            f"({BYTES_PER_PARTICLE} bytes per particle), more than half of the "
            f"{avail / 2**30:.1f} GiB available; use a coarser dx or pass --allow-large")


def group_cases(cases):
    """Cases grouped so each group shares its particles: the unit of work of a run."""
    groups: dict = {}
    for c in cases:
        groups.setdefault(c.particles_key, []).append(c)
    return list(groups.values())


def compute_group(cases, timings, threads, want_particles=()):
    """Compute one group of cases sharing particles; yield ``(case, row, payload)``.

    Particles are built once, neighbour windows once per (kernel, kappa, eta), each
    field once.  An exception fails only the cases it touches (status "failed").
    ``payload`` holds the per-particle arrays for the cases in ``want_particles``.
    Everything here is plain data in and out, so an executor may run it elsewhere.
    """
    first = cases[0]
    try:
        x, vol = make_particles(first.layout, first.a, first.b, first.dx, seed=first.seed,
                                volumes=first.volumes, **first.layout_params)
    except Exception as exc:  # a failed set-up fails its cases, the run goes on
        for c in cases:
            yield c, _failed_row(c, exc, threads), None
        return
    by_window: dict = {}
    for c in cases:
        by_window.setdefault(c.windows_key, []).append(c)
    fields: dict = {}
    for group in by_window.values():
        c0 = group[0]
        try:
            prep, prep_exc = prepare(x, vol, c0.h, c0.kernel, c0.kappa), None
        except Exception as exc:
            prep, prep_exc = None, exc
        for c in group:
            payload = None
            try:
                if prep_exc is not None:
                    raise prep_exc
                fkey = (c.function_name, c.function_params)
                if fkey not in fields:
                    fields[fkey] = c.field()(x)
                f, exact = fields[fkey]
                row, res = evaluate_case(c, prep, f, exact, timings[c], threads)
                if c in want_particles:
                    payload = (x, vol, f, exact, res)
            except (KeyboardInterrupt, MemoryError):
                raise
            except Exception as exc:
                row = _failed_row(c, exc, threads)
            yield c, row, payload


def _execute(executor, groups, timings, threads, want_particles):
    if executor is None:
        for g in groups:
            yield from compute_group(g, timings, threads, want_particles)
    else:
        yield from executor.map_groups(groups, timings, want_particles)


def run_study(study: Study, store, *, force=False, dry_run=False, particles=None,
              allow_large=False, echo=print, progress=None, executor=None) -> RunSummary:
    """Run every case of ``study`` not in ``store``'s cache, then write the tables.

    ``progress(n_done, n_total, label)`` is called after each case.  SIGINT and
    SIGTERM stop the run after writing the tables of what finished.  ``executor``
    (None: in this process) runs the groups elsewhere: an object whose
    ``map_groups(groups, timings, want_particles)`` yields ``(case, row, payload)``
    as ``compute_group`` does, in any order; a row may carry its own ``host``.
    """
    import numba

    version = code_version()
    rows, unique = expand(study)
    summary = RunSummary(n_cases=len(unique), out_dir=str(store.root))
    cached, n_corrupt = store.load_cache()
    summary.n_corrupt = n_corrupt
    if n_corrupt:
        echo(f"warning: {n_corrupt} corrupt cache entr{'y' if n_corrupt == 1 else 'ies'} "
             f"in {store.cache_path} ignored; those cases are recomputed")
    conds = particles
    want_particles = {c for c in unique if conds is not None and _matches(c, conds)}
    # A failed case (an exception, a lost worker) is tried again on the next run.
    todo = [c for c in unique
            if force or c.key(version) not in cached
            or cached[c.key(version)].get("status") == "failed"
            or (c in want_particles and not store.particles_path(c.key(version)).exists())]
    summary.n_cached = len(unique) - len(todo)
    if dry_run:
        todo_set = set(todo)
        echo(f"{len(unique)} cases ({len(rows)} scene rows), {len(todo)} would run, "
             f"{summary.n_cached} cached")
        for scene, case in rows:
            tag = "run   " if case in todo_set else "cached"
            echo(f"{tag} {scene:>12} {case.method:>10} {case.function:>16} eta={case.eta:<5g} "
                 f"dx={case.dx:<10.4g} {case.kernel} {case.layout} seed={case.seed}")
        return summary
    check_memory(todo, allow_large)
    threads = numba.get_num_threads()
    host = socket.gethostname()
    started = _now()
    load_start = _load()
    if load_start is not None and load_start > 0.5 * (os.cpu_count() or 1):
        echo(f"warning: the load average is {load_start:.2f} on {os.cpu_count()} cores; run "
             "times measured now share the machine and are not comparable with a quiet run")
    results = {k: v for k, v in cached.items()}

    stop = {"requested": False}

    def on_signal(signum, frame):
        # Finish the current case and stop cleanly; a second signal stops at once.
        if stop["requested"]:
            raise KeyboardInterrupt
        stop["requested"] = True
        echo(f"signal {signum}: stopping after the current case (send it again to stop now)")

    handlers = {}
    if _main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            handlers[sig] = signal.signal(sig, on_signal)
    done = 0
    try:
        for case, row, payload in _execute(executor, group_cases(todo), unique, threads,
                                           want_particles):
            if payload is not None:
                store.write_particles(case.key(version), *payload)
            _store_row(store, results, case, version, row, row.pop("host", host))
            summary.n_run += 1
            done += 1
            if progress:
                progress(done, len(todo), f"{case.method} eta={case.eta:g} dx={case.dx:.3g}")
            if stop["requested"]:
                raise KeyboardInterrupt
    except KeyboardInterrupt:
        summary.interrupted = True
        echo(f"interrupted: {done} of {len(todo)} cases finished and kept; "
             "run the same command again to resume")
    finally:
        for sig, old in handlers.items():
            signal.signal(sig, old)
        table = []
        for scene, case in rows:
            key = case.key(version)
            if key in results:
                table.append({"scene": scene, "case_id": key, **asdict(case), **results[key]})
        store.write_tables(table, study, {
            "started": started, "finished": _now(), "n_cases": len(unique),
            "n_run": summary.n_run, "n_cached": summary.n_cached,
            "interrupted": summary.interrupted, "code_version": version,
            "load_average_start": load_start, "load_average_end": _load(),
            "executor": executor.describe() if executor is not None else {"executor": "inprocess"}})
    summary.n_failed = sum(1 for c in unique
                           if results.get(c.key(version), {}).get("status") == "failed")
    return summary


def _store_row(store, results, case, version, row, host):
    key = case.key(version)
    row = dict(row, code_version=version, host=host)
    results[key] = row
    store.append_cache(key, row)


def _load():
    try:
        return round(os.getloadavg()[0], 2)
    except (OSError, AttributeError):  # pragma: no cover
        return None


def _now() -> str:
    import datetime

    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use the sphconv command")
