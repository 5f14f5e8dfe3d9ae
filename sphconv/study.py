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
    cond_med = float(np.median(cond[np.isfinite(cond)])) if np.isfinite(cond).any() else 1.0
    _, norm = kern.scaled(case.kappa)
    floor = _EPS * float(np.max(np.abs(f))) * 2.0 * norm * float(kern.w(0.0)) / case.h * max(1.0, cond_med)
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


class _Terminated(KeyboardInterrupt):
    pass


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


def run_study(study: Study, store, *, force=False, dry_run=False, particles=None,
              allow_large=False, echo=print, progress=None) -> RunSummary:
    """Run every case of ``study`` not in ``store``'s cache, then write the tables.

    ``progress(n_done, n_total, label)`` is called after each case.  SIGINT and
    SIGTERM stop the run after writing the tables of what finished.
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
    todo = [c for c in unique
            if force or c.key(version) not in cached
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
    results = {k: v for k, v in cached.items()}

    def on_term(signum, frame):
        raise _Terminated()

    old = signal.signal(signal.SIGTERM, on_term) if _main_thread() else None
    done = 0
    try:
        by_particles: dict = {}
        for c in todo:
            by_particles.setdefault(c.particles_key, {}).setdefault(c.windows_key, []).append(c)
        for pkey, groups in by_particles.items():
            first = next(iter(groups.values()))[0]
            try:
                x, vol = make_particles(first.layout, first.a, first.b, first.dx, seed=first.seed,
                                        volumes=first.volumes, **first.layout_params)
            except Exception as exc:  # a failed set-up fails its cases, the run goes on
                for cases in groups.values():
                    for c in cases:
                        done += 1
                        _store_row(store, results, c, version, _failed_row(c, exc, threads), host)
                        summary.n_failed += 1
                        summary.n_run += 1
                continue
            for wkey, cases in groups.items():
                c0 = cases[0]
                try:
                    prep = prepare(x, vol, c0.h, c0.kernel, c0.kappa)
                    prep_exc = None
                except Exception as exc:
                    prep, prep_exc = None, exc
                fields: dict = {}
                for c in cases:
                    try:
                        if prep_exc is not None:
                            raise prep_exc
                        if c.function_params + c.function_name not in fields:
                            fields[c.function_params + c.function_name] = c.field()(x)
                        f, exact = fields[c.function_params + c.function_name]
                        row, res = evaluate_case(c, prep, f, exact, unique[c], threads)
                        if c in want_particles:
                            store.write_particles(c.key(version), x, vol, f, exact, res)
                    except (KeyboardInterrupt, MemoryError):
                        raise
                    except Exception as exc:
                        row = _failed_row(c, exc, threads)
                        summary.n_failed += 1
                    _store_row(store, results, c, version, row, host)
                    summary.n_run += 1
                    done += 1
                    if progress:
                        progress(done, len(todo), f"{c.method} eta={c.eta:g} dx={c.dx:.3g}")
    except KeyboardInterrupt:
        summary.interrupted = True
        echo(f"interrupted: {done} of {len(todo)} cases finished and kept; "
             "run the same command again to resume")
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)
        table = []
        for scene, case in rows:
            key = case.key(version)
            if key in results:
                table.append({"scene": scene, "case_id": key, **asdict(case), **results[key]})
        store.write_tables(table, study, {
            "started": started, "finished": _now(), "n_cases": len(unique),
            "n_run": summary.n_run, "n_cached": summary.n_cached,
            "interrupted": summary.interrupted, "code_version": version})
    summary.n_failed = sum(1 for c in unique
                           if results.get(c.key(version), {}).get("status") == "failed")
    return summary


def _store_row(store, results, case, version, row, host):
    key = case.key(version)
    row = dict(row, code_version=version, host=host)
    results[key] = row
    store.append_cache(key, row)


def _now() -> str:
    import datetime

    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use the sphconv command")
