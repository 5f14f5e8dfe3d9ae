"""The timing protocol (sphconv.timing) on a fake clock: loop counts, warm-up, samples,
the budget, the unstable flag.  No real time is measured or asserted here.

Costs are multiples of U = 2^-10 s, so that every clock reading is exact in binary and
a loop lasting exactly the minimum counts as reaching it."""
from __future__ import annotations

import pytest

from sphconv.timing import UNSTABLE_SPREAD, Timing, calibrate, is_unstable, measure


U = 2.0 ** -10


class FakeClock:
    """A clock that advances only when the timed call runs: call k costs ``costs(k)``."""

    def __init__(self, costs):
        self.now = 0.0
        self.calls = 0
        self.costs = costs

    def __call__(self):
        return self.now

    def call(self):
        self.now += self.costs(self.calls)
        self.calls += 1


@pytest.mark.parametrize("cost, min_sample, loops", [
    (U, 8 * U, 10),               # 1, 2, 5 calls are too short; 10 reach 8 U
    (3 * U, 8 * U, 5),            # 2 x 3 U < 8 U <= 5 x 3 U
    (32 * U, 8 * U, 1),           # one call is already long enough
    (2.0 ** -20, 8 * U, 10000),   # 8 U = 8192 calls: 5000 < 8192 <= 10^4
    (2.0 ** -22, 8 * U, 50000),   # 8 U = 32768 calls: 20000 < 32768 <= 50000
])
def test_calibration_picks_the_first_of_1_2_5_10_that_reaches_the_minimum(cost, min_sample, loops):
    clock = FakeClock(lambda k: cost)
    assert calibrate(clock.call, min_sample, clock) == loops
    # it tried every count of the sequence up to the chosen one, each once
    tried = [c for c in (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000, 20000,
                         50000) if c <= loops]
    assert clock.calls == sum(tried)


def test_a_zero_minimum_sample_means_one_call_and_no_calibration():
    clock = FakeClock(lambda k: 1.0)
    assert calibrate(clock.call, 0.0, clock) == 1 and clock.calls == 0


def test_measure_excludes_the_first_call_and_counts_warmup_and_samples():
    # call 0 "compiles" (2 s); every later call costs U
    clock = FakeClock(lambda k: 2.0 if k == 0 else U)
    t = Timing(budget_s=50 * U, min_repeats=3, max_repeats=100, min_sample_s=8 * U, warmup=2)
    m = measure(clock.call, t, clock)
    assert m.first_s == 2.0
    assert m.loops == 10
    # samples of 10 U until 50 U are spent: 5 samples
    assert m.samples == 5
    # 1 first + (1 + 2 + 5 + 10) calibration + 2 x 10 warm-up + 5 x 10 samples
    assert clock.calls == 1 + 18 + 20 + 50
    assert m.median == m.min == m.max == U and m.iqr == 0.0
    assert not m.unstable


def test_min_and_max_repeats_bound_the_samples():
    clock = FakeClock(lambda k: 32 * U)
    m = measure(clock.call, Timing(budget_s=0.0, min_repeats=4, max_repeats=9,
                                   min_sample_s=8 * U, warmup=0), clock)
    assert m.samples == 4 and m.loops == 1  # budget 0: just the minimum
    clock = FakeClock(lambda k: U)
    m = measure(clock.call, Timing(budget_s=100.0, min_repeats=1, max_repeats=7,
                                   min_sample_s=0.0, warmup=0), clock)
    assert m.samples == 7  # the budget would allow more: the maximum stops it


def test_the_quickest_timing_has_no_warmup():
    clock = FakeClock(lambda k: U)
    m = measure(clock.call, Timing(budget_s=0.0, min_repeats=3, max_repeats=3,
                                   min_sample_s=0.0, warmup=5), clock)
    assert m.loops == 1 and m.samples == 3 and clock.calls == 1 + 3


def test_per_evaluation_times_are_the_loop_time_divided_by_the_loop_count():
    # calls alternate U and 3 U, so every loop of 10 calls takes 20 U
    clock = FakeClock(lambda k: U if k % 2 else 3 * U)
    m = measure(clock.call, Timing(budget_s=0.0, min_repeats=5, max_repeats=5,
                                   min_sample_s=15 * U, warmup=0), clock)
    assert m.loops == 10  # 5 calls make 9 or 11 U < 15 U; 10 calls make 20 U
    assert m.median == 2 * U and m.iqr == 0.0


def test_a_noisy_measurement_is_flagged_unstable():
    # samples of one call, half of them three times as slow as the others
    pattern = [U, U, 3 * U, 3 * U, U, 3 * U]
    clock = FakeClock(lambda k: pattern[k % len(pattern)])
    m = measure(clock.call, Timing(budget_s=0.0, min_repeats=12, max_repeats=12,
                                   min_sample_s=0.0, warmup=0), clock)
    assert m.iqr > UNSTABLE_SPREAD * m.median and m.unstable


@pytest.mark.parametrize("iqr, median, unstable", [
    (0.0, 1.0, False), (0.2, 1.0, False), (0.2001, 1.0, True), (float("nan"), 1.0, False),
    (0.1, 0.0, False), (0.1, float("nan"), False),
])
def test_the_unstable_threshold_is_twenty_percent_of_the_median(iqr, median, unstable):
    assert is_unstable(iqr, median) is unstable
