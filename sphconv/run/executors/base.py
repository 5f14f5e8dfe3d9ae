"""What the executors share: the rows of cases a worker lost, Numba thread counts, the
split of a run's groups into tasks, and how child processes are started."""
from __future__ import annotations

import contextlib
import signal
import threading

from sphconv.config.run_table import EXECUTORS
from sphconv.results.machine import available_cores

__all__ = ["EXECUTORS", "DASK_HINT", "WorkerLost", "available_cores", "split_groups"]

# EXECUTORS (the executor names) is sphconv.config.run_table's, re-exported here.
DASK_HINT = ("--executor dask needs the optional dask extra: pip install 'sphconv[dask]' "
             "(or pip install 'dask[distributed]')")


class WorkerLost(RuntimeError):
    """A worker process or dask worker died while it ran the case of this row."""


def split_groups(groups):
    """Split each group (cases sharing particles) into cases sharing neighbour windows too,
    largest first.  Each part recomputes only the particles and fields (cheap); the
    neighbour windows, the expensive part of the set-up, stay shared."""
    from sphconv.run.study import by_windows

    parts = [part for group in groups for part in by_windows(group)]
    parts.sort(key=lambda cs: -cs[0].n_particles * len(cs))
    return parts


def _set_threads(threads) -> int:
    """Set (for the calling thread) and return the Numba thread count, within Numba's pool."""
    import numba

    n = max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(n)
    return n


def _failed_rows(cases, exc, threads, host=None):
    from sphconv.run.study import failed_case_row

    for c in cases:
        row = failed_case_row(c, exc, threads)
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
