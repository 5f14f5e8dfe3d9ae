"""``ProcessExecutor``: a pool of spawned worker processes on this machine (see the
package docstring for the contract)."""
from __future__ import annotations

import os
import signal
import socket
from collections import deque

from sphconv.errors import UserError
from sphconv.run.executors.base import (WorkerLost, _failed_rows, _note, _set_threads, _sigint_ignored,
                   available_cores, split_groups)

__all__ = ["ProcessExecutor"]


def _pool_worker(conn, threads, cpu):  # pragma: no cover - runs in a child process
    """A pool process: run the tasks it is sent, sending back each case as it finishes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
        except (AttributeError, OSError):
            pass
    from sphconv.run.study import compute_group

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
        """Run the groups on the pool; yield ``(case, row, payload)`` as cases finish."""
        tasks = deque((cases, 0) for cases in split_groups(groups))  # (cases, attempts so far)
        if not tasks:
            return
        n = min(self.jobs, len(tasks))
        self._announce(n)
        pool = _Pool(self, n, tasks, timings, want_particles)
        ok = False
        try:
            yield from pool.run()
            ok = True
        finally:
            pool.close(ok)

    def _announce(self, n):
        if self.exclusive_timing:
            _note(self.echo, f"exclusive timing: {n} single-threaded worker processes, one case "
                             "each at a time, each pinned to its own core; run times are still not "
                             "comparable with a run that has the machine to itself")
        elif n > 1:
            _note(self.echo, f"{n} worker processes run cases at the same time ({self.threads} "
                             "Numba thread(s) each); their run times are not comparable with a "
                             "local run's (use --exclusive-timing for one case per core)")


class _Pool:
    """One ``ProcessExecutor.map_groups`` under way: the queue of tasks ``(cases, attempts
    so far)`` and up to ``n`` worker slots.  ``run`` yields rows as ``map_groups`` does;
    ``close(ok)`` stops the processes (waiting for them only if ``ok``)."""

    def __init__(self, executor, n, tasks, timings, want_particles):
        import multiprocessing as mp

        self.ex, self.n, self.tasks = executor, n, tasks
        self.timings, self.want = timings, want_particles
        self.ctx = mp.get_context(executor.start_method)
        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        self.free_cpus = deque(cpus if executor.exclusive_timing else [])
        self.slots: list[_Slot] = []

    def run(self):
        for _ in range(self.n):
            self._spawn()
        while self.tasks or any(s.task is not None for s in self.slots):
            yield from self._dispatch()
            yield from self._collect()

    def close(self, ok):
        for s in self.slots:
            if ok:
                try:
                    s.conn.send(None)
                except OSError:
                    pass
            else:  # interrupted: do not wait for the running cases
                s.proc.terminate()
        for s in self.slots:
            s.proc.join(timeout=10)
            if s.proc.is_alive():  # pragma: no cover
                s.proc.kill()
                s.proc.join()
            s.conn.close()

    # ---------------------------------------------------------------- slots
    def _spawn(self):
        cpu = self.free_cpus.popleft() if self.free_cpus else None
        self.slots.append(_Slot(self.ctx, self.ex.threads, cpu))

    def _drop(self, slot) -> str:
        """Forget a dead slot (its core becomes free); return what happened to it."""
        slot.proc.join(timeout=5)
        self.slots.remove(slot)
        slot.conn.close()
        if slot.cpu is not None:
            self.free_cpus.append(slot.cpu)
        return slot.describe()

    def _fail(self, cases, text):
        return _failed_rows(cases, WorkerLost(text), self.ex.threads)

    # ---------------------------------------------------------------- sending
    def _dispatch(self):
        """Give a task to every idle slot (slots spawned meanwhile wait for the next round)."""
        for s in list(self.slots):
            if s.task is not None or not self.tasks:
                continue
            cases, tried = self.tasks.popleft()
            if not self._send(s, cases, tried):
                yield from self._died_idle(s, cases, tried)

    def _send(self, s, cases, tried) -> bool:
        try:
            if not s.proc.is_alive():
                raise BrokenPipeError
            s.conn.send((cases, {c: self.timings[c] for c in cases},
                         frozenset(c for c in cases if c in self.want)))
        except OSError:
            return False
        s.task = ({c: None for c in cases}, tried)
        return True

    def _died_idle(self, s, cases, tried):
        """It died idle: it loses nothing, a new process takes over."""
        why = self._drop(s)
        if not s.ran:  # it never ran a case: count it, or a broken set-up loops
            tried += 1
        if tried <= self.ex.retries:
            self.tasks.appendleft((cases, tried))
        else:
            yield from self._fail(cases, f"{why} before running this case ({tried} attempt(s))")
        if self.tasks:
            self._spawn()

    # -------------------------------------------------------------- receiving
    def _collect(self):
        """Wait for a busy slot to send something or die; take what it sent."""
        from multiprocessing.connection import wait

        busy = [s for s in self.slots if s.task is not None]
        ready = set(wait([s.conn for s in busy] + [s.proc.sentinel for s in busy]))
        for s in busy:
            if s.conn not in ready and s.proc.sentinel not in ready:
                continue
            lost = yield from self._receive(s)
            if s.task is not None and (lost or not s.proc.is_alive()):
                yield from self._died_busy(s)

    def _receive(self, s):
        """Yield the rows ``s`` has sent; return True if its pipe broke."""
        try:
            while s.task is not None and s.conn.poll():
                yield from self._message(s, s.conn.recv())
        except (EOFError, OSError):
            return True
        return False

    def _message(self, s, msg):
        if msg[0] == "case":
            _, case, row, payload = msg
            s.task[0].pop(case, None)
            yield case, row, payload
        elif msg[0] == "error":  # the task's remaining cases fail
            left = list(s.task[0])
            s.task = None
            yield from _failed_rows(left, RuntimeError(msg[1]), self.ex.threads)
        else:  # done
            s.task = None
            s.ran += 1

    def _died_busy(self, s):
        """The process died: only the cases of its task not yet received are lost."""
        left, tried = list(s.task[0]), s.task[1] + 1
        why = self._drop(s)
        retried = left and tried <= self.ex.retries
        if self.ex.echo is not None:
            self.ex.echo(f"warning: {why}; {len(left)} unfinished case(s) of its task "
                         + ("are retried" if tried <= self.ex.retries else "are recorded as failed"))
        if retried:
            self.tasks.appendleft((left, tried))
        elif left:
            yield from self._fail(left, f"{why} while running this case ({tried} attempt(s))")
        if self.tasks and len(self.slots) < self.n:
            self._spawn()
