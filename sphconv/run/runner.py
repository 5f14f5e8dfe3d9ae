"""Running a study into a results folder: load the cache, plan, execute, write the tables.

Contract
--------
``run_study(study, store)`` computes every case of ``study`` that the store's cache
does not hold for this code version (``sphconv.run.study.code_version``), in groups that
share their particles (``sphconv.run.study.compute_group``), and appends each finished
case to the cache at once, so an interrupted or killed run loses nothing that had
finished and the same command resumes it.  The tables (one row per scene and case,
columns of ``sphconv.results.schema``) and the manifest are written at the end, also after
an interruption or an error.

The four steps, one function each: :func:`_load_cache`, :func:`_plan` (what to
compute; a failed case is tried again), :func:`_execute` (with SIGINT and SIGTERM
stopping after the current case, a second signal at once) and :func:`_write_tables`.
"""
from __future__ import annotations

import contextlib
import os
import signal
import socket
from dataclasses import dataclass, field

import numpy as np

from sphconv.errors import UserError
from sphconv.results.machine import available_memory
from sphconv.config.sizes import bytes_per_particle
from sphconv.run.norms import CLASSES, particle_errors
from sphconv.run.study import Case, code_version, compute_group, expand, group_cases
from sphconv.run.options import select_particles

__all__ = ["run_study", "RunSummary", "check_memory", "map_particles"]


def particle_columns(x, vol, f, exact, res, classes=None):
    """The arguments of ``Store.write_particles`` for one case's payload: the per-particle
    error (signed in 1D, the norm of the vector error in 2D and 3D:
    :func:`sphconv.run.norms.particle_errors`) and the class name of each particle."""
    with np.errstate(invalid="ignore", over="ignore"):
        error = particle_errors(res.grad - exact)
    names = None if classes is None else np.asarray(CLASSES)[np.minimum(np.asarray(classes), 2)]
    return x, vol, f, exact, res, error, names

@dataclass
class RunSummary:
    """What a run did: cases in the study, taken from the cache, computed, failed."""

    n_cases: int = 0
    n_cached: int = 0
    n_run: int = 0
    n_failed: int = 0
    n_corrupt: int = 0
    interrupted: bool = False
    out_dir: str = ""


@dataclass
class _Run:
    """The state the steps of one run share."""

    study: object
    store: object
    echo: object
    version: str = field(default_factory=code_version)
    rows: list = field(default_factory=list)      # (scene name, case), table order
    unique: dict = field(default_factory=dict)    # case -> Timing
    results: dict = field(default_factory=dict)   # case key -> row, cached or computed
    summary: RunSummary = field(default_factory=RunSummary)


def check_memory(unique, allow_large=False):
    """Refuse, with the estimate, a study whose largest case would not fit in memory."""
    if not unique:
        return
    big = max(unique, key=lambda c: c.memory())
    need, n_max = big.memory(), big.n_particles
    avail = available_memory()
    if avail is None:  # pragma: no cover - neither /proc/meminfo nor sysconf
        return
    if need > 0.5 * avail and not allow_large:
        raise UserError(
            f"the largest case has {n_max:,} particles and needs about {need / 2**30:.1f} GiB "
            f"({bytes_per_particle(big.dim)} bytes per particle in {big.dim}D, sphconv.config.sizes."
            f"memory_estimate), more than half of the {avail / 2**30:.1f} GiB available; use "
            "a coarser dx or pass --allow-large")


# ------------------------------------------------------------------ the steps


def run_study(study, store, *, force=False, dry_run=False, particles=None,
              allow_large=False, echo=print, progress=None, executor=None) -> RunSummary:
    """Run every case of ``study`` not in ``store``'s cache, then write the tables.

    ``particles``: conditions from :func:`sphconv.run.options.parse_particles_filter`; the matching cases
    also write their per-particle values.  ``progress(n_done, n_total, label)`` is
    called after each case.  SIGINT and SIGTERM stop the run after writing the tables
    of what finished.  ``executor`` (None: in this process) runs the groups elsewhere:
    an object whose ``map_groups(groups, timings, want_particles)`` yields ``(case,
    row, payload)`` as ``compute_group`` does, in any order; a row may carry its own
    ``host``.
    """
    run = _Run(study, store, echo)
    run.rows, run.unique = expand(study)
    run.summary = RunSummary(n_cases=len(run.unique), out_dir=str(store.root))
    _load_cache(run)
    want = select_particles(particles, run.unique) | map_particles(study, run.rows)
    todo = _plan(run, force, want)
    if dry_run:
        _print_plan(run, todo)
        return run.summary
    check_memory(todo, allow_large)
    if getattr(store, "older_version", None):
        echo(f"note: {store.root} holds tables of schema version {store.older_version}; this run "
             "writes them in the current version and computes every case again")
    if getattr(store, "rebuilt", None):
        echo(f"note: {store.rebuilt}")
    started, load_start = _now(), _load()
    cores = os.cpu_count() or 1  # the load average counts the whole machine's work
    if load_start is not None and load_start > 0.5 * cores:
        echo(f"warning: the load average is {load_start:.2f} on {cores} cores; run "
             "times measured now share the machine and are not comparable with a quiet run")
    times = {"started": started, "load_average_start": load_start}
    try:
        _execute(run, todo, want, executor, progress)
    except BaseException:  # the tables of what finished, if they can be written; the
        with contextlib.suppress(UserError):  # first error is the one the user needs
            _write_tables(run, executor, times)
        raise
    _write_tables(run, executor, times)
    run.summary.n_failed = sum(1 for c in run.unique if run.results.get(
        c.key(run.version), {}).get("status") == "failed")
    return run.summary


def map_particles(study, rows) -> set:
    """The cases whose per-particle files the scenes' maps draw (``error_map``,
    ``cond_map``: :func:`sphconv.plots.figures.map_cases`)."""
    import pandas as pd

    from sphconv.plots.figures import MAP_KINDS, map_cases

    out: set = set()
    for scene in study.scenes:
        if not any(f.get("kind") in MAP_KINDS for f in scene.figures):
            continue
        cases = [c for name, c in rows if name == scene.name]
        if not cases:
            continue
        table = pd.DataFrame([{**c.columns(), "n_particles": c.n_particles} for c in cases])
        mask = map_cases(scene.figures, table)
        out.update(c for c, m in zip(cases, mask.to_numpy()) if m)
    return out


def _load_cache(run: _Run) -> None:
    """Step 1: the cached rows of this folder (a corrupt line is reported, not used)."""
    cached, n_corrupt = run.store.load_cache()
    run.summary.n_corrupt = n_corrupt
    if n_corrupt:
        run.echo(f"warning: {n_corrupt} corrupt cache entr{'y' if n_corrupt == 1 else 'ies'} "
                 f"in {run.store.cache_path} ignored; those cases are recomputed")
    run.results = dict(cached)


def _plan(run: _Run, force: bool, want) -> list:
    """Step 2: the cases to compute: not cached for this code version, cached as failed
    (an exception, a lost worker: tried again), or asked for per-particle values that
    are missing; everything with ``force``."""
    todo = []
    for c in run.unique:
        key = c.key(run.version)
        if (force or key not in run.results or run.results[key].get("status") == "failed"
                or (c in want and not run.store.particles_path(key).exists())):
            todo.append(c)
    run.summary.n_cached = len(run.unique) - len(todo)
    return todo


def _print_plan(run: _Run, todo) -> None:
    """``--dry-run``: every (scene, case) row and whether it would run."""
    todo_set = set(todo)
    run.echo(f"{len(run.unique)} cases ({len(run.rows)} scene rows), {len(todo)} would run, "
             f"{run.summary.n_cached} cached")
    for scene, case in run.rows:
        tag = "run   " if case in todo_set else "cached"
        run.echo(f"{tag} {scene:>12} {case.method:>10} {case.function:>16} eta={case.eta:<5g} "
                 f"dx={case.dx:<10.4g} {case.kernel} {case.layout} seed={case.seed}")


def _execute(run: _Run, todo, want, executor, progress) -> None:
    """Step 3: compute ``todo``, appending each finished case to the cache at once;
    stops cleanly (``summary.interrupted``) on SIGINT or SIGTERM."""
    import numba

    threads, host = numba.get_num_threads(), socket.gethostname()
    groups = group_cases(todo)
    done = 0

    def started(case):  # in this process the display names the case being computed
        if progress:
            progress(done, len(todo), case_label(case))

    if executor is None:
        results = (r for g in groups
                   for r in compute_group(g, run.unique, threads, want, on_start=started))
    else:
        results = executor.map_groups(groups, run.unique, want)
        if progress and todo:
            progress(0, len(todo), "cases sent to the workers")
    with _stop_on_signal(run.echo) as stop:
        try:
            for case, row, payload in results:
                key = case.key(run.version)
                if payload is not None:
                    run.store.write_particles(key, *particle_columns(*payload))
                row = dict(row, code_version=run.version, host=row.pop("host", host))
                run.store.append_cache(key, row)  # first: a case counts once it is cached
                run.results[key] = row
                run.summary.n_run += 1
                done += 1
                if progress:
                    progress(done, len(todo), f"done: {case_label(case)}")
                if stop["requested"]:
                    raise KeyboardInterrupt
        except KeyboardInterrupt:
            run.summary.interrupted = True
            run.echo(f"interrupted: {done} of {len(todo)} cases finished and kept; "
                     "run the same command again to resume")
        finally:  # stop the executor's workers now, also when a write failed
            if hasattr(results, "close"):
                results.close()


def case_label(case: Case) -> str:
    """What the progress display says of a case: method, function, eta, dx and N."""
    return (f"{case.method} {case.function} eta={case.eta:g} dx={case.dx:.3g} "
            f"N={case.n_particles}")


@contextlib.contextmanager
def _stop_on_signal(echo):
    """SIGINT and SIGTERM set ``stop["requested"]`` (the loop stops after the current
    case); a second signal raises KeyboardInterrupt at once.  The old handlers are back
    on exit.  Only the main thread can take signals: elsewhere this does nothing."""
    import threading

    stop = {"requested": False}

    def on_signal(signum, frame):
        if stop["requested"]:
            raise KeyboardInterrupt
        stop["requested"] = True
        echo(f"signal {signum}: stopping after the current case (send it again to stop now)")

    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            handlers[sig] = signal.signal(sig, on_signal)
    try:
        yield stop
    finally:
        for sig, old in handlers.items():
            signal.signal(sig, old)


def _write_tables(run: _Run, executor, times: dict) -> None:
    """Step 4: one row per (scene, case) that has a result, in the study's order, and
    the manifest with what this run did."""
    table = []
    for scene, case in run.rows:
        key = case.key(run.version)
        if key in run.results:
            table.append({"scene": scene, "case_id": key, **case.columns(), **run.results[key]})
    s = run.summary
    run.store.write_tables(table, run.study, {
        "started": times["started"], "finished": _now(), "n_cases": s.n_cases,
        "n_run": s.n_run, "n_cached": s.n_cached, "interrupted": s.interrupted,
        "code_version": run.version, "load_average_start": times["load_average_start"],
        "load_average_end": _load(),
        "executor": executor.describe() if executor is not None else {"executor": "inprocess"}})


def _load():
    try:
        return round(os.getloadavg()[0], 2)
    except (OSError, AttributeError):  # pragma: no cover
        return None


def _now() -> str:
    import datetime

    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")
