"""How sphconv times one evaluation: calibrated samples after a warm-up.

Protocol (``measure``)
----------------------
1. **First call.**  The call that compiles the routine (or loads it from Numba's cache)
   is timed on its own and never counts as a sample (``first_s``).
2. **Calibration** (the approach of ``timeit.Timer.autorange``, pyperf and asv): the
   loop count ``loops`` runs through 1, 2, 5, 10, 20, 50, ... until one loop of ``loops``
   calls lasts at least ``min_sample_s`` (10 ms by default).  A sample that short would
   measure the clock and the wake-up of threads rather than the evaluation; ten
   milliseconds is what pyperf and asv also use as a floor, and it keeps the clock's
   resolution (< 1 us) below 1e-4 of a sample.  The calls of the calibration are the
   first part of the warm-up.
3. **Warm-up**: ``warmup`` more loops of ``loops`` calls, discarded (caches, branch
   predictors, the CPU's clock settle).
4. **Samples**: loops of ``loops`` calls until ``budget_s`` is spent, at least
   ``min_repeats`` and at most ``max_repeats`` of them.  The time per evaluation of a
   sample is its loop time divided by ``loops``.

What is recorded (``Measurement``): the median, min, max and interquartile range of the
per-evaluation times, the number of samples and the loop count.  A measurement is
**unstable** when its IQR exceeds ``UNSTABLE_SPREAD`` (20%) of its median.  Why 20%:
sphconv's comparisons of run time (the cheapest method per error target, the thread
targets of the benchmark) are about factors of 1.2 and more; a row whose middle half of
samples spreads over more than that cannot tell such a difference, so it is shown as
unstable instead of being ranked as if it could.  On a quiet machine calibrated samples
spread by a few percent; what crosses 20% is other work sharing the cores.

With ``min_sample_s = 0`` every sample is one call and there is no calibration (the
quickest timing, for smoke runs and tests: ``sphconv run --budget 0``).

The clock is a parameter, so the protocol is tested with a fake one
(tests/test_timing.py); timings themselves are never asserted.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

__all__ = ["Timing", "Measurement", "measure", "calibrate", "UNSTABLE_SPREAD", "is_unstable"]

#: A measurement whose IQR exceeds this fraction of its median is unstable (see above).
UNSTABLE_SPREAD = 0.2

_MAX_LOOPS = 10 ** 9  # a call faster than ~10 fs is not an evaluation: stop calibrating


@dataclass(frozen=True)
class Timing:
    """How the evaluation of a case is timed (the study file's ``timing`` table)."""

    budget_s: float = 0.2       # time the samples may take (at least min_repeats of them)
    min_repeats: int = 3        # fewest samples
    max_repeats: int = 50       # most samples
    min_sample_s: float = 0.01  # shortest sample: the loop count is calibrated to reach it
    warmup: int = 1             # loops run and discarded after the calibration


@dataclass(frozen=True)
class Measurement:
    """Per-evaluation times of one case, in seconds (see the module docstring)."""

    median: float
    min: float
    max: float
    iqr: float
    samples: int
    loops: int
    first_s: float      # the first (compiling or cache-loading) call alone

    @property
    def unstable(self) -> bool:
        return is_unstable(self.iqr, self.median)


def is_unstable(iqr: float, median: float) -> bool:
    """Whether a spread ``iqr`` around ``median`` is too large to rank by (> 20%)."""
    return bool(math.isfinite(iqr) and math.isfinite(median) and median > 0
                and iqr > UNSTABLE_SPREAD * median)


def _loop(call, loops: int, clock) -> float:
    t0 = clock()
    for _ in range(loops):
        call()
    return clock() - t0


def _counts():
    """1, 2, 5, 10, 20, 50, ... (the sequence of ``timeit.Timer.autorange``)."""
    base = 1
    while True:
        for m in (1, 2, 5):
            yield base * m
        base *= 10


def calibrate(call, min_sample_s: float, clock=time.perf_counter) -> int:
    """The smallest count of 1, 2, 5, 10, 20, ... whose loop of ``call`` lasts at least
    ``min_sample_s`` by ``clock`` (1 if ``min_sample_s <= 0``, without calling)."""
    if min_sample_s <= 0:
        return 1
    for loops in _counts():
        if _loop(call, loops, clock) >= min_sample_s or loops >= _MAX_LOOPS:
            return loops
    raise AssertionError("unreachable")  # pragma: no cover


def measure(call, timing: Timing, clock=time.perf_counter) -> Measurement:
    """Time ``call`` (no arguments) by the protocol of the module docstring."""
    t0 = clock()
    call()
    first = clock() - t0
    loops = calibrate(call, timing.min_sample_s, clock)
    for _ in range(timing.warmup if timing.min_sample_s > 0 else 0):
        _loop(call, loops, clock)
    times: list[float] = []
    spent = 0.0
    while len(times) < timing.min_repeats or (spent < timing.budget_s
                                              and len(times) < timing.max_repeats):
        dt = _loop(call, loops, clock)
        spent += dt
        times.append(dt / loops)
    t = np.asarray(times)
    q1, q3 = np.percentile(t, [25, 75])
    return Measurement(median=float(np.median(t)), min=float(t.min()), max=float(t.max()),
                       iqr=float(q3 - q1), samples=int(t.size), loops=int(loops),
                       first_s=float(first))
