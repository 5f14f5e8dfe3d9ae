"""Run a study's cases elsewhere: a local pool of worker processes, or a dask cluster.

Contract
--------
An executor is what ``run_study(..., executor=...)`` takes: an object whose
``map_groups(groups, timings, want_particles)`` yields ``(case, row, payload)``
in completion order, exactly as ``sphconv.study.compute_group`` does in the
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

import contextlib
import os
import signal
import socket
import threading
from collections import deque

from .errors import UserError

__all__ = ["ProcessExecutor", "DaskExecutor", "make_executor", "split_groups", "available_cores",
           "WorkerLost", "EXECUTORS", "DASK_HINT"]

EXECUTORS = ("inprocess", "processes", "dask")
DASK_HINT = ("--executor dask needs the optional dask extra: pip install 'sphconv[dask]' "
             "(or pip install 'dask[distributed]')")


class WorkerLost(RuntimeError):
    """A worker process or dask worker died while it ran the case of this row."""


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, e.g. under SLURM), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def split_groups(groups):
    """Split each group (cases sharing particles) into cases sharing neighbour windows too,
    largest first.  Each part recomputes only the particles and fields (cheap); the
    neighbour windows, the expensive part of the set-up, stay shared."""
    parts = []
    for group in groups:
        by_window: dict = {}
        for c in group:
            by_window.setdefault(c.windows_key, []).append(c)
        parts.extend(by_window.values())
    parts.sort(key=lambda cs: -cs[0].n_particles * len(cs))
    return parts


def _set_threads(threads) -> int:
    """Set (for the calling thread) and return the Numba thread count, within Numba's pool."""
    import numba

    n = max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(n)
    return n


def _failed_rows(cases, exc, threads, host=None):
    from .study import _failed_row

    for c in cases:
        row = _failed_row(c, exc, threads)
        if host:
            row["host"] = host
        yield c, row, None


@contextlib.contextmanager
def _sigint_ignored():
    """Start child processes with SIGINT ignored (inherited through exec): a Ctrl+C in the
    terminal reaches the whole process group, and only this process decides to stop."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _note(echo, text):
    if echo is not None:
        echo(f"note: {text}")


# ------------------------------------------------------------ process pool


def _pool_worker(conn, threads, cpu):  # pragma: no cover - runs in a child process
    """A pool process: run the tasks it is sent, sending back each case as it finishes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
        except (AttributeError, OSError):
            pass
    from .study import compute_group

    threads = _set_threads(threads)
    host = socket.gethostname()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        cases, timings, want = msg
        try:
            for case, row, payload in compute_group(cases, timings, threads, want):
                row["host"] = host
                conn.send(("case", case, row, payload))
        except BaseException as exc:  # MemoryError and the like: the task's other cases fail
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        else:
            conn.send(("done",))


class _Slot:
    def __init__(self, ctx, threads, cpu):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_pool_worker, args=(child, threads, cpu),
                                name="sphconv-worker", daemon=True)
        with _sigint_ignored():
            self.proc.start()
        child.close()
        self.cpu = cpu
        self.ran = 0            # tasks finished
        self.task = None        # ({case: None} not yet received, attempts before this one)

    def describe(self):
        code = self.proc.exitcode
        if code is None:
            how = "was lost"
        elif code < 0:
            try:
                how = f"was killed by {signal.Signals(-code).name}"
            except ValueError:
                how = f"was killed by signal {-code}"
        else:
            how = f"exited with code {code}"
        return f"worker process {self.proc.pid} on {socket.gethostname()} {how}"


class ProcessExecutor:
    """``jobs`` spawned worker processes on this machine (see the module docstring)."""

    kind = "processes"

    def __init__(self, jobs=None, threads_per_worker=None, exclusive_timing=False, retries=1,
                 echo=None, start_method="spawn"):
        cores = available_cores()
        self.jobs = int(jobs) if jobs else cores
        if self.jobs < 1:
            raise UserError(f"--jobs must be at least 1; got {jobs}")
        self.exclusive_timing = bool(exclusive_timing)
        if self.exclusive_timing:
            if self.jobs > cores:
                raise UserError(f"--exclusive-timing runs one single-threaded worker per core; "
                                f"--jobs {self.jobs} is more than the {cores} cores available")
            if threads_per_worker not in (None, 1):
                raise UserError("--exclusive-timing runs single-threaded workers; "
                                "drop --threads-per-worker or set it to 1")
            self.threads = 1
        else:
            self.threads = int(threads_per_worker) if threads_per_worker else max(1, cores // self.jobs)
        self.retries = int(retries)
        self.echo = echo
        self.start_method = start_method

    def describe(self) -> dict:
        return {"executor": self.kind, "jobs": self.jobs, "threads_per_worker": self.threads,
                "exclusive_timing": self.exclusive_timing}

    def map_groups(self, groups, timings, want_particles):
        import multiprocessing as mp
        from multiprocessing.connection import wait

        tasks = deque((cases, 0) for cases in split_groups(groups))  # (cases, attempts so far)
        if not tasks:
            return
        n = min(self.jobs, len(tasks))
        if self.exclusive_timing:
            _note(self.echo, f"exclusive timing: {n} single-threaded worker processes, one case "
                             "each at a time, each pinned to its own core; run times are still not "
                             "comparable with a run that has the machine to itself")
        elif n > 1:
            _note(self.echo, f"{n} worker processes run cases at the same time ({self.threads} "
                             "Numba thread(s) each); their run times are not comparable with a "
                             "local run's (use --exclusive-timing for one case per core)")
        ctx = mp.get_context(self.start_method)
        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        free_cpus = deque(cpus if self.exclusive_timing else [])
        slots: list[_Slot] = []
        ok = False

        def spawn():
            cpu = free_cpus.popleft() if free_cpus else None
            slots.append(_Slot(ctx, self.threads, cpu))

        def drop(slot):
            slot.proc.join(timeout=5)
            slots.remove(slot)
            slot.conn.close()
            if slot.cpu is not None:
                free_cpus.append(slot.cpu)
            return slot.describe()

        try:
            for _ in range(n):
                spawn()
            while tasks or any(s.task is not None for s in slots):
                for s in list(slots):
                    if s.task is not None or not tasks:
                        continue
                    cases, tried = tasks.popleft()
                    try:
                        if not s.proc.is_alive():
                            raise BrokenPipeError
                        s.conn.send((cases, {c: timings[c] for c in cases},
                                     frozenset(c for c in cases if c in want_particles)))
                        s.task = ({c: None for c in cases}, tried)
                    except OSError:  # it died idle: it loses nothing, a new process takes over
                        why = drop(s)
                        if not s.ran:  # it never ran a case: count it, or a broken set-up loops
                            tried += 1
                        if tried <= self.retries:
                            tasks.appendleft((cases, tried))
                        else:
                            yield from _failed_rows(cases, WorkerLost(
                                f"{why} before running this case ({tried} attempt(s))"), self.threads)
                        if tasks:
                            spawn()
                busy = [s for s in slots if s.task is not None]
                ready = set(wait([s.conn for s in busy] + [s.proc.sentinel for s in busy]))
                for s in busy:
                    if s.conn not in ready and s.proc.sentinel not in ready:
                        continue
                    lost = False
                    try:
                        while s.task is not None and s.conn.poll():
                            msg = s.conn.recv()
                            if msg[0] == "case":
                                _, case, row, payload = msg
                                s.task[0].pop(case, None)
                                yield case, row, payload
                            elif msg[0] == "error":  # the task's remaining cases fail
                                left = list(s.task[0])
                                s.task = None
                                yield from _failed_rows(left, RuntimeError(msg[1]), self.threads)
                            else:  # done
                                s.task = None
                                s.ran += 1
                    except (EOFError, OSError):
                        lost = True
                    if s.task is None or not (lost or not s.proc.is_alive()):
                        continue
                    # The process died: only the cases of its task not yet received are lost.
                    left, tried = list(s.task[0]), s.task[1] + 1
                    why = drop(s)
                    if self.echo is not None:
                        self.echo(f"warning: {why}; {len(left)} unfinished case(s) of its task "
                                  + ("are retried" if tried <= self.retries else "are recorded as failed"))
                    if left and tried <= self.retries:
                        tasks.appendleft((left, tried))
                    elif left:
                        yield from _failed_rows(left, WorkerLost(
                            f"{why} while running this case ({tried} attempt(s))"), self.threads)
                    if tasks and len(slots) < n:
                        spawn()
            ok = True
        finally:
            for s in slots:
                if ok:
                    try:
                        s.conn.send(None)
                    except OSError:
                        pass
                else:  # interrupted: do not wait for the running cases
                    s.proc.terminate()
            for s in slots:
                s.proc.join(timeout=10)
                if s.proc.is_alive():  # pragma: no cover
                    s.proc.kill()
                    s.proc.join()
                s.conn.close()


# -------------------------------------------------------------------- dask

_CODE_VERSION = None
_LAUNCH_LOCK = threading.Lock()


def _worker_facts():
    """What the client needs to know about a dask worker (runs there, via Client.run)."""
    global _CODE_VERSION
    import numba

    from .study import code_version

    if _CODE_VERSION is None:
        _CODE_VERSION = code_version()
    return {"host": socket.gethostname(), "cores": available_cores(),
            "numba_threads": int(numba.config.NUMBA_NUM_THREADS), "code_version": _CODE_VERSION}


def _dask_task(cases, timings, threads, threads_by_worker, want):
    """One dask task: compute cases sharing particles and windows, return their results."""
    from .study import compute_group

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
        from .study import code_version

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
        import uuid

        parts = split_groups(groups)
        if not parts:
            return
        client, cluster, own = self._connect()
        from distributed import as_completed

        futures = {}
        try:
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
            for fut in as_completed(list(futures), loop=client.loop):
                cases = futures.pop(fut)
                try:
                    results = fut.result()
                except Exception as exc:
                    yield from _failed_rows(cases, _lost(exc), self.threads or 0, _lost_host(exc))
                else:
                    yield from results
                fut.release()
        finally:
            if futures:
                try:
                    client.cancel(list(futures))
                except Exception:  # pragma: no cover - the scheduler is gone already
                    pass
            futures.clear()
            if own:
                client.close()
            if cluster is not None:
                cluster.close()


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


# --------------------------------------------------------------------- CLI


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
