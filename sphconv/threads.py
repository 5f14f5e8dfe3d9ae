"""How many threads an evaluation uses: serial below the parallel crossover.

Every routine is compiled once with ``parallel=True``; its ``prange`` loop hands out
chunks of particles.  Starting a parallel region means waking the other threads and
waiting for the last of them at the end: a few tens of microseconds on a quiet machine,
milliseconds when other work holds the cores (then a woken thread waits for a time
slice).  Below a certain amount of work that costs more than the second core saves, so
the evaluation is run with Numba's thread count set to 1 for its duration
(``limit_threads``).  Results never depend on it (method contract, rule 8): only the
time does.

The decision (``threads_for``) estimates the one-thread time of the evaluation as its
ordered pairs times the method's cost per pair (``PAIR_NS``) and runs in parallel only
when that estimate reaches ``PARALLEL_MIN_S``, and the particles fill at least two
chunks; the threads used are then ``min(numba.get_num_threads(), chunks)``.

Where the numbers come from: ``PAIR_NS`` are one-thread nanoseconds per pair at
eta = 3 from results/bench (suite ``threads``, AMD EPYC); they only rank the work of
the methods, so a CPU twice as fast moves the crossover by a factor of two in N, not
the decision's direction.  ``PARALLEL_MIN_S``: see its comment; the benchmark suite
``crossover`` (one thread, all threads and this choice, every method, N from 2^5 to
2^20) measures where it stands on a given machine.
"""
from __future__ import annotations

import contextlib
import math

__all__ = ["PAIR_NS", "PARALLEL_MIN_S", "CHUNK", "estimated_serial_s", "threads_for",
           "limit_threads"]

#: One-thread cost per ordered pair in nanoseconds (results/bench, eta = 3); methods not
#: listed (a user's) count as ``DEFAULT_PAIR_NS``.
PAIR_NS = {"sph": 2.5, "sph_diff": 2.6, "kgc": 3.0, "cgck": 4.6, "rk0": 6.0, "rk1": 5.6,
           "rk2": 7.9, "rk1_solve": 12.0, "rk2_solve": 21.8, "rk3": 32.0, "rk4": 43.8,
           "rk5": 60.0, "rk6": 80.0}
DEFAULT_PAIR_NS = 10.0
#: Estimated one-thread time from which an evaluation runs in parallel.  Not the quiet
#: machine's crossover (tens of microseconds) but what holds on a shared one: on the
#: 2-core VM sphconv is developed on, with one core busy elsewhere, every parallel region
#: shorter than about 8 ms took 8 ms (the woken thread waits for its time slice; the
#: make paper run of 2026-12-15 before this value: rk2 at N = 2561, eta = 3, 7.6 ms on
#: 2 threads against 0.1 ms on one).  Twice that stall keeps a parallel evaluation
#: within 1.2x of one thread even then; below it a quiet machine loses at most the
#: second core's speed-up, never more than one thread's time.
PARALLEL_MIN_S = 0.02
#: Particles per parallel iteration of the routines (the line engine's smaller chunk).
CHUNK = 256


def estimated_serial_s(method_name: str, n_pairs: int) -> float:
    """Estimated one-thread time of an evaluation with ``n_pairs`` ordered pairs."""
    return n_pairs * PAIR_NS.get(method_name, DEFAULT_PAIR_NS) * 1e-9


def threads_for(method_name: str, n: int, n_pairs: int, available: int | None = None) -> int:
    """Threads an evaluation of ``n`` particles and ``n_pairs`` pairs uses (see above);
    ``available`` defaults to ``numba.get_num_threads()``."""
    if available is None:
        import numba

        available = numba.get_num_threads()
    chunks = math.ceil(n / CHUNK)
    if available <= 1 or chunks < 2 or estimated_serial_s(method_name, n_pairs) < PARALLEL_MIN_S:
        return 1
    return int(min(available, chunks))


@contextlib.contextmanager
def limit_threads(n: int):
    """Numba's thread count at most ``n`` inside the block, restored after it."""
    import numba

    old = numba.get_num_threads()
    if n >= old:
        yield
        return
    numba.set_num_threads(max(1, int(n)))
    try:
        yield
    finally:
        numba.set_num_threads(old)
