"""``DaskExecutor``: tasks on a dask.distributed cluster (see the package docstring for
the contract)."""
from __future__ import annotations

import contextlib
import os
import socket
import threading

from sphconv.errors import UserError
from sphconv.run.executors.base import (DASK_HINT, WorkerLost, _failed_rows, _note, _set_threads,
                                        _sigint_ignored, available_cores, split_groups)

__all__ = ["DaskExecutor"]

_LAUNCH_LOCK = threading.Lock()


def _worker_facts():
    """What the client needs to know about a dask worker (runs there, via Client.run)."""
    import numba

    from sphconv.run.study import code_version  # computed once per worker process

    return {"host": socket.gethostname(), "cores": available_cores(),
            "numba_threads": int(numba.config.NUMBA_NUM_THREADS), "code_version": code_version()}


def _dask_task(cases, timings, threads, threads_by_worker, want):
    """One dask task: compute cases sharing particles and windows, return their results."""
    from sphconv.run.study import compute_group

    if threads is None:
        try:
            from distributed import get_worker

            w = get_worker()
            threads = threads_by_worker.get(w.address) or max(1, available_cores() // w.state.nthreads)
        except (ImportError, ValueError):  # pragma: no cover - not on a dask worker
            threads = 1
    import numba

    # Numba's workqueue layer must not launch parallel kernels from two threads at once
    # (a worker with --nthreads > 1); before the first launch the layer is not known yet.
    try:
        layer = numba.threading_layer()
    except ValueError:
        layer = numba.config.THREADING_LAYER
    with _LAUNCH_LOCK if layer in ("workqueue", "default") else contextlib.nullcontext():
        n = _set_threads(threads)
        host = socket.gethostname()
        out = []
        for case, row, payload in compute_group(cases, timings, n, want):
            row["host"] = host
            out.append((case, row, payload))
    return out


def _import_dask():
    try:
        import dask  # noqa: F401
        import distributed  # noqa: F401
    except ImportError:
        raise UserError(DASK_HINT) from None


class DaskExecutor:
    """Tasks on a dask.distributed cluster (see the module docstring).

    ``scheduler``: an address such as ``tcp://host:8786``, a ``distributed.Client``,
    a cluster object with ``scheduler_address`` (LocalCluster, SLURMCluster), or
    None to start a LocalCluster of ``jobs`` single-threaded worker processes here.
    """

    kind = "dask"

    def __init__(self, scheduler=None, jobs=None, threads_per_worker=None, exclusive_timing=False,
                 retries=1, echo=None, wait_s=60.0, connect_timeout=None):
        _import_dask()
        self.scheduler = scheduler
        self.jobs = int(jobs) if jobs else None
        if self.jobs is not None and self.jobs < 1:
            raise UserError(f"--jobs must be at least 1; got {jobs}")
        self.threads = int(threads_per_worker) if threads_per_worker else None
        self.exclusive_timing = bool(exclusive_timing)
        self.retries = int(retries)
        self.echo = echo
        self.wait_s = float(wait_s)
        self.connect_timeout = connect_timeout  # None: dask's distributed.comm.timeouts.connect

    def describe(self) -> dict:
        where = self.scheduler if isinstance(self.scheduler, str) or self.scheduler is None \
            else getattr(self.scheduler, "scheduler_address", repr(self.scheduler))
        return {"executor": self.kind, "scheduler": where or "LocalCluster",
                "threads_per_worker": self.threads, "exclusive_timing": self.exclusive_timing}

    # ---------------------------------------------------------------- connect
    def _connect(self):
        import logging

        from distributed import Client, LocalCluster

        s = self.scheduler
        if isinstance(s, Client):
            return s, None, False
        if s is None:
            n = self.jobs or available_cores()
            with _sigint_ignored():
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=logging.ERROR,
                                       resources={"timing": 1} if self.exclusive_timing else None)
            return Client(cluster, set_as_default=False), cluster, True
        if isinstance(s, str) and s.endswith(".json"):  # dask scheduler --scheduler-file
            if not os.path.exists(s):
                raise UserError(f"no dask scheduler file {s}; start the scheduler with "
                                f"`dask scheduler --scheduler-file {s}`")
            try:
                return Client(scheduler_file=s, set_as_default=False), None, True
            except Exception as e:
                raise UserError(f"cannot connect to the dask scheduler of {s}: {e}") from None
        address = s if isinstance(s, str) else getattr(s, "scheduler_address", None)
        if not address:
            raise UserError(f"cannot use {s!r} as a dask scheduler: give its address "
                            "(tcp://HOST:8786), a distributed.Client or a cluster object")
        try:
            kw = {} if self.connect_timeout is None else {"timeout": self.connect_timeout}
            client = Client(address, set_as_default=False, **kw)
        except Exception as e:
            raise UserError(f"cannot connect to the dask scheduler at {address}: {e}; start one "
                            "with `dask scheduler` and workers with `dask worker ADDRESS`") from None
        return client, None, True

    def _plan(self, client):
        """Check the workers and return ``threads_by_worker``."""
        try:
            client.wait_for_workers(1, timeout=self.wait_s)
        except Exception:
            raise UserError(f"no dask worker connected to {client.scheduler.address} within "
                            f"{self.wait_s:g} s; start some with `dask worker "
                            f"{client.scheduler.address} --nthreads 1`") from None
        try:
            facts = client.run(_worker_facts)
        except ImportError as e:
            raise UserError(f"the dask workers cannot import sphconv ({e}); install the same "
                            "sphconv on every worker machine: pip install 'sphconv[dask]'") from None
        from sphconv.run.study import code_version

        mine = code_version()
        other = sorted(a for a, f in facts.items() if f["code_version"] != mine)
        if other:
            raise UserError(
                f"dask worker(s) {', '.join(other)} run other sphconv code (code version "
                f"{facts[other[0]]['code_version']}, this client has {mine}); their results would "
                "be cached under the wrong version: install the same sphconv on every worker")
        info = client.scheduler_info()["workers"]
        if self.exclusive_timing:
            able = [a for a, w in info.items() if (w.get("resources") or {}).get("timing", 0) >= 1]
            if not able:
                raise UserError("--exclusive-timing: no dask worker offers the resource 'timing'; "
                                "start the workers with `dask worker ADDRESS --resources timing=1`")
        # Cases that run at once on each host: a worker's threads, or 1 per worker when
        # exclusive (one task at a time); the host's cores are shared between them.
        per_host: dict = {}
        for a, f in facts.items():
            slots = 1 if self.exclusive_timing else int(info.get(a, {}).get("nthreads", 1))
            per_host[f["host"]] = per_host.get(f["host"], 0) + slots
        threads = {a: max(1, f["cores"] // per_host[f["host"]]) for a, f in facts.items()}
        n_hosts = len(per_host)
        text = (f"{len(facts)} dask worker(s) on {n_hosts} host(s); run times from a shared "
                "cluster are not comparable with local ones (nor between hosts: see each row's "
                "host and threads)")
        if not self.exclusive_timing:
            text += "; cases ran side by side (--exclusive-timing runs one per worker at a time)"
        _note(self.echo, text)
        return threads

    # ------------------------------------------------------------------- run
    def map_groups(self, groups, timings, want_particles):
        """Submit one task per part of ``split_groups``; yield rows as tasks finish."""
        parts = split_groups(groups)
        if not parts:
            return
        client, cluster, own = self._connect()
        futures = {}
        try:
            self._submit(client, parts, timings, want_particles, futures)
            yield from self._gather(client, futures)
        finally:
            _cancel(client, futures)
            if own:
                client.close()
            if cluster is not None:
                cluster.close()

    def _submit(self, client, parts, timings, want_particles, futures):
        """Check the workers, then submit every part, recording ``futures[future] = cases``
        as it goes (so that a failure halfway leaves nothing uncancelled)."""
        import uuid

        threads_by_worker = self._plan(client)
        token = uuid.uuid4().hex[:8]
        extra = {"resources": {"timing": 1}} if self.exclusive_timing else {}
        for i, cases in enumerate(parts):
            fut = client.submit(_dask_task, cases, {c: timings[c] for c in cases}, self.threads,
                                threads_by_worker,
                                frozenset(c for c in cases if c in want_particles),
                                key=f"sphconv-{token}-{i}", pure=False, retries=self.retries,
                                **extra)
            futures[fut] = cases

    def _gather(self, client, futures):
        """Yield the rows of each task as it completes (failed rows for a lost one),
        removing it from ``futures``."""
        from distributed import as_completed

        for fut in as_completed(list(futures), loop=client.loop):
            cases = futures.pop(fut)
            try:
                results = fut.result()
            except Exception as exc:
                yield from _failed_rows(cases, _lost(exc), self.threads or 0, _lost_host(exc))
            else:
                yield from results
            fut.release()


def _cancel(client, futures):
    """Cancel the tasks not yet gathered (an interrupted run) and forget them."""
    if futures:
        try:
            client.cancel(list(futures))
        except Exception:  # pragma: no cover - the scheduler is gone already
            pass
    futures.clear()


def _lost(exc):
    from distributed.scheduler import KilledWorker

    if isinstance(exc, KilledWorker):
        return WorkerLost(f"dask worker {exc.last_worker.address} was lost while running this "
                          f"case, after {exc.allowed_failures + 1} workers in turn died running it")
    return exc


def _lost_host(exc):
    from distributed.scheduler import KilledWorker

    if isinstance(exc, KilledWorker):
        return getattr(exc.last_worker, "host", None)
    return None
