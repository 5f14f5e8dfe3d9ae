"""Run a study's cases elsewhere: a local pool of worker processes, or a dask cluster.

Modules: ``base`` (what both share: rows of lost cases, thread counts, the split of
groups into tasks), ``processes`` (``ProcessExecutor``), ``cluster`` (``DaskExecutor``);
this package's ``make_executor`` turns the ``run`` options into one of them.

Contract
--------
An executor is what ``run_study(..., executor=...)`` takes: an object whose
``map_groups(groups, timings, want_particles)`` yields ``(case, row, payload)``
in completion order, exactly as ``sphconv.run.study.compute_group`` does in the
calling process.  Cases travel as plain data; each worker builds its particles
and runs the jitted kernels itself by calling ``compute_group``, with its own
Numba thread count, and puts its host name in ``row["host"]``.  The rows come
back into the same cache, tables and manifest as a local run's.

* ``ProcessExecutor(jobs, ...)``: ``jobs`` worker processes on this machine
  (spawned, never forked: the OpenMP threading layer is not fork-safe).  Each
  finished case is sent back at once, so a worker that dies loses only the case
  it was running; that case is retried on a fresh process (``retries`` times),
  then recorded as a failed row naming the lost process.
* ``DaskExecutor(scheduler, ...)``: tasks on a dask.distributed cluster (an
  address, a ``Client`` or a cluster object such as dask-jobqueue's
  ``SLURMCluster``; None starts a ``LocalCluster`` of ``jobs`` processes).
  The unit of work is the cases sharing particles and neighbour windows; a
  worker lost mid-task loses that task, which the scheduler reruns on another
  worker (up to its ``distributed.scheduler.allowed-failures``); a task that
  keeps losing workers becomes failed rows naming the last lost worker.

Numba threads per case default to the host's cores divided by the cases that
run at once on it (at least 1), so workers never oversubscribe cores.
``exclusive_timing`` runs one case per worker at a time (dask: every task needs
the worker resource ``timing=1``; pool: single-threaded workers, one per core,
each pinned to its core).  Run times from workers that share machines, and from
other machines, are not comparable with a local run's: the executors say so.
"""
from __future__ import annotations

from sphconv.errors import UserError
from sphconv.run.executors.base import DASK_HINT, EXECUTORS, WorkerLost, available_cores, split_groups
from sphconv.run.executors.cluster import DaskExecutor
from sphconv.run.executors.processes import ProcessExecutor

__all__ = ["ProcessExecutor", "DaskExecutor", "make_executor", "split_groups", "available_cores",
           "WorkerLost", "EXECUTORS", "DASK_HINT"]


def make_executor(kind="inprocess", *, scheduler=None, jobs=None, threads_per_worker=None,
                  exclusive_timing=False, retries=1, echo=None):
    """The executor the ``run`` options ask for (None: in this process), or UserError."""
    if kind not in EXECUTORS:
        raise UserError(f"unknown executor {kind!r}; allowed: {', '.join(EXECUTORS)}")
    if scheduler is not None and kind != "dask":
        raise UserError("--scheduler needs --executor dask")
    if kind == "inprocess":
        given = [name for name, v in (("--jobs", jobs), ("--threads-per-worker", threads_per_worker),
                                      ("--exclusive-timing", exclusive_timing or None)) if v]
        if given:
            raise UserError(f"{', '.join(given)} need(s) --executor processes or dask "
                            "(in this process, use --threads)")
        return None
    if kind == "dask" and scheduler is not None and jobs:
        raise UserError("--jobs sets the size of the LocalCluster that --executor dask starts "
                        "without --scheduler; with --scheduler the cluster's workers decide")
    if kind == "processes":
        return ProcessExecutor(jobs, threads_per_worker, exclusive_timing, retries, echo)
    return DaskExecutor(scheduler, jobs, threads_per_worker, exclusive_timing, retries, echo)
