"""Measurement protocol of the benchmark suite: cases, timing, provenance.

Everything here returns plain dicts (one per table row); ``run.py`` orchestrates,
``report.py`` draws.  Definitions used in every row:

* a *case* is ``(method, kernel, layout, eta, n)``: ``n`` particles of the layout on
  [0, 1] with ``dx = 1 / n`` (cells: exactly n particles), ``h = eta dx``, field
  ``f = sin(2 pi x) + x^3``;
* the timed call is the jitted gradient routine alone (``sphconv.api.evaluate_into`` on
  a ``Prepared`` built once by ``sphconv.prepare``), outputs preallocated;
* ``n_pairs = sum(hi - lo)``: ordered (i, j) pairs evaluated, the particle itself
  included;
* a timing is the median of ``repeats`` wall-clock samples (``time.perf_counter``)
  after the first call (its time kept as ``warmup_s``) and a warm-up; each sample is a
  loop of ``loops`` calls, calibrated to last at least ``MIN_SAMPLE_S`` (10 ms, the
  protocol of ``sphconv.timing``), and times are per call; min, max and the quartiles
  are kept too, with the CPU time of the process over the same samples (all threads),
  so that contention from other processes shows up as wall > CPU / threads.
"""
from __future__ import annotations

import contextlib
import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sphconv.results import machine
from sphconv.api import GradientResult, Prepared, evaluate_into

ROOT = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ provenance


def git_commit() -> str:
    """Short hash of HEAD, "+dirty" when sphconv/ has uncommitted changes; "unknown"
    without git."""
    commit, dirty = machine.git_info("sphconv")
    if commit is None:
        return "unknown"
    return commit[:7] + ("+dirty" if dirty else "")


def machine_info() -> dict:
    """Columns shared by every row: machine, instruction sets, versions, threading.

    The values come from ``sphconv.results.machine``, the readers every manifest uses; the
    column names are the benchmark table's own (``cpu_model``, ``n_cpus``, ...).
    """
    import llvmlite
    import numba

    return {
        "cpu_model": machine.cpu_model(),
        "n_cpus": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "llvmlite": llvmlite.__version__,
        "numba_max_threads": numba.config.NUMBA_NUM_THREADS,
        "threading_layer": _threading_layer(),
        "git_commit": git_commit(),
        "cpu_flags": machine.cpu_flags(),
        **machine.numpy_simd(),
        "libc": machine.libc(),
        "numba_svml": machine.numba_svml(),
    }


def _threading_layer() -> str:
    """Numba's threading layer; runs a tiny parallel case first if none has run yet."""
    layer = machine.threading_layer()
    if layer is None:
        from sphconv.methods import METHODS

        call(METHODS["sph"], make_case("cells", 1.0, 64))
        layer = machine.threading_layer()
    return layer


def load_average() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


# ------------------------------------------------- other processes on the machine


def _jiffies():
    """(busy jiffies of all CPUs, total jiffies of all CPUs, this process's jiffies)."""
    try:
        vals = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
        idle = vals[3] + (vals[4] if len(vals) > 4 else 0)
        total = sum(vals[:8])
        st = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        own = int(st[11]) + int(st[12])  # utime + stime of this process, all threads
        return total - idle, total, own
    except (OSError, ValueError, IndexError):
        return None


class ForeignLoad:
    """CPU time used by *other* processes while the block runs, in cores.

    ``with ForeignLoad() as fl: ...`` then ``fl.cores``: (busy jiffies of the machine
    minus this process's) / elapsed jiffies per CPU.  NaN where /proc is unavailable.
    """

    def __enter__(self):
        self._a = _jiffies()
        return self

    def __exit__(self, *exc):
        b = _jiffies()
        self.cores = float("nan")
        if self._a and b:
            ncpu = os.cpu_count() or 1
            dt = (b[1] - self._a[1]) / ncpu
            if dt > 0:
                self.cores = max(0.0, ((b[0] - self._a[0]) - (b[2] - self._a[2])) / dt)
        return False


def foreign_load(seconds=0.5) -> float:
    with ForeignLoad() as fl:
        time.sleep(seconds)
    return fl.cores


def wait_for_quiet(threshold=0.2, max_wait_s=120.0, log=None) -> float:
    """Sleep until other processes use less than ``threshold`` cores (or give up after
    ``max_wait_s``); returns the last foreign load seen."""
    t0 = time.perf_counter()
    load = foreign_load(0.3)
    said = False
    while not load < threshold and time.perf_counter() - t0 < max_wait_s:
        if log and not said:
            log(f"  (waiting: other processes use {load:.2f} cores)")
            said = True
        load = foreign_load(1.0)
    return load


# ---------------------------------------------------------------------- cases


def field(x):
    return np.sin(2.0 * np.pi * x) + x ** 3


@dataclass(frozen=True)
class BenchCase:
    """A prepared case and its preallocated outputs: what the timed call reads."""

    prepared: Prepared
    f: np.ndarray
    out: GradientResult
    layout: str
    eta: float
    kernel: str

    @property
    def n(self) -> int:
        return self.prepared.n

    @property
    def n_pairs(self) -> int:
        return self.prepared.neighbours.n_pairs


def make_case(layout: str, eta: float, n: int, kernel: str = "cubic_spline") -> BenchCase:
    """Particles, windows and buffers of a case, prepared by ``sphconv.prepare``."""
    import sphconv

    dx = 1.0 / n
    x, vol = sphconv.make_particles(layout, 0.0, 1.0, dx)
    prep = sphconv.prepare(x, vol, eta * dx, kernel)
    return BenchCase(prep, field(prep.x), prep.new_result(), layout, float(eta), kernel)


def call(method, c: BenchCase, cond_limit=1e12):
    """One evaluation of ``method`` (a sphconv Method) on the prepared case ``c``."""
    evaluate_into(c.prepared, method, c.f, cond_limit, c.out)


# --------------------------------------------------------------------- timing


#: Shortest timed sample: the loop count of each callable is calibrated to reach it.
MIN_SAMPLE_S = 0.01


def repeats_for(first_s: float, min_repeats: int, budget_s: float, max_repeats: int = 200):
    """Enough repeats to fill ``budget_s`` seconds, at least ``min_repeats``."""
    if first_s <= 0:
        return max_repeats
    return int(min(max_repeats, max(min_repeats, budget_s / first_s)))


def summarise(wall, cpu) -> dict:
    wall = np.asarray(wall, dtype=float)
    q1, med, q3 = np.percentile(wall, [25, 50, 75])
    return {
        "time_median_s": float(med), "time_min_s": float(wall.min()),
        "time_max_s": float(wall.max()), "time_q1_s": float(q1), "time_q3_s": float(q3),
        "repeats": int(wall.size), "cpu_median_s": float(np.median(cpu)),
    }


def time_calls(fns, min_repeats=5, budget_s=1.0, min_sample_s=MIN_SAMPLE_S):
    """Time each zero-argument callable in ``fns`` (a dict); samples are interleaved.

    Each callable is called once (its time kept as ``warmup_s``: compiling or loading
    the cache), then its loop count is calibrated as in ``sphconv.timing`` (1, 2, 5,
    10, ... calls until a loop lasts ``min_sample_s``; these calls are the warm-up),
    then all of them run in turn ``repeats`` times, each sample a loop of its
    ``loops`` calls, so that a burst of load from elsewhere hits every one of them
    alike; this is what makes the ratios of the ``targets`` table fair.  Times are per
    call (the loop's time divided by ``loops``).
    """
    from sphconv.timing import calibrate

    warm = {}
    for name, fn in fns.items():
        t = time.perf_counter()
        fn()
        warm[name] = time.perf_counter() - t
    loops, sample = {}, {}
    for name, fn in fns.items():
        with thread_count(fn):
            loops[name] = calibrate(fn, min_sample_s)
            t = time.perf_counter()  # one more loop each, untimed in the results
            for _ in range(loops[name]):
                fn()
            sample[name] = time.perf_counter() - t
    reps = repeats_for(sum(sample.values()), min_repeats, budget_s)
    wall = {name: [] for name in fns}
    cpu = {name: [] for name in fns}
    with ForeignLoad() as fl:
        for _ in range(reps):
            for name, fn in fns.items():
                k = loops[name]
                with thread_count(fn):
                    c0 = time.process_time()
                    t0 = time.perf_counter()
                    for _ in range(k):
                        fn()
                    wall[name].append((time.perf_counter() - t0) / k)
                    cpu[name].append((time.process_time() - c0) / k)
    out = {}
    for name in fns:
        row = summarise(wall[name], cpu[name])
        row["warmup_s"] = warm[name]
        row["loops"] = loops[name]
        row["foreign_cpu_cores"] = fl.cores
        out[name] = row
    return out


def measure(fns, min_repeats=5, budget_s=1.0, quiet=None, log=None, min_sample_s=MIN_SAMPLE_S):
    """``time_calls`` on a quiet machine if possible.

    With ``quiet = (threshold, max_wait_s, attempts)``: wait until other processes use
    less than ``threshold`` cores, time, and if they used more than that during the
    timing, try again (up to ``attempts`` times), keeping the attempt during which the
    foreign load was lowest.  Its load is recorded in ``foreign_cpu_cores``, and the
    number of attempts in ``attempts``.
    """
    if not quiet:
        res = time_calls(fns, min_repeats, budget_s, min_sample_s)
        for r in res.values():
            r["attempts"] = 1
        return res
    threshold, max_wait_s, attempts = quiet
    best = None
    for k in range(1, attempts + 1):  # noqa: B007 (k is read after the loop)
        wait_for_quiet(threshold, max_wait_s, log)
        res = time_calls(fns, min_repeats, budget_s, min_sample_s)
        load = next(iter(res.values()))["foreign_cpu_cores"]
        if best is None or load < best[0]:
            best = (load, res)
        if load < threshold:
            break
    for r in best[1].values():
        r["attempts"] = k
    return best[1]


class with_threads:
    """``fn`` run at exactly ``threads`` Numba threads.  ``time_calls`` sets the count
    once around each timed loop (so the loop measures ``fn``, not the switch); a call
    outside such a loop switches the count itself and restores it."""

    def __init__(self, threads: int, fn):
        self.threads, self.fn = int(threads), fn

    def __call__(self):
        import numba

        old = numba.get_num_threads()
        if old == self.threads:
            return self.fn()
        numba.set_num_threads(self.threads)
        try:
            return self.fn()
        finally:
            numba.set_num_threads(old)


@contextlib.contextmanager
def thread_count(fn):
    """Numba's thread count set to ``fn.threads`` (if it has one) inside the block."""
    import numba

    want = getattr(fn, "threads", None)
    old = numba.get_num_threads()
    if want is None or want == old:
        yield
        return
    numba.set_num_threads(want)
    try:
        yield
    finally:
        numba.set_num_threads(old)


def rate_columns(row: dict, n_pairs: int, threads: int) -> dict:
    t = row["time_median_s"]
    row["pairs_per_s"] = n_pairs / t if t > 0 else float("nan")
    row["pairs_per_s_per_core"] = row["pairs_per_s"] / threads
    row["ns_per_pair"] = 1e9 * t / n_pairs * threads if n_pairs else float("nan")
    return row


# ------------------------------------------------------------- subprocesses


def run_worker(args, env_extra=None, timeout=1800) -> dict:
    """Run ``python -m benchmarks.worker ARGS`` in a fresh interpreter; parse its JSON."""
    env = dict(os.environ)
    env.update(env_extra or {})
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run([sys.executable, "-m", "benchmarks.worker", *map(str, args)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark worker {args} failed:\n{proc.stderr[-4000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])
