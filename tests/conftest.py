"""Test-session set-up shared by the whole suite.

Numba reads NUMBA_NUM_THREADS once, when it is first imported.  On a one-core machine
its default is 1, and the thread-count invariance tests could not split the work across
threads; ask for 2 there (oversubscription is harmless for a test).  An explicit setting
from the environment is always kept.

``make test-fast`` runs ``pytest -m "not slow"``: the tests below are marked slow here,
in one place, because they run whole studies, start worker processes or kill runs
(seconds each); everything else is a unit test of well under a second once Numba's
cache is warm.
"""
import os

import pytest

if "NUMBA_NUM_THREADS" not in os.environ and (os.cpu_count() or 1) < 2:
    os.environ["NUMBA_NUM_THREADS"] = "2"

#: Test modules that run whole studies or start processes.
SLOW_MODULES = {"test_stress", "test_paper_quick", "test_executors", "test_bench_smoke",
                "test_committed_results", "test_faults", "test_fuzz_config"}
#: Single tests elsewhere that kill or race whole runs.
SLOW_WORDS = ("killed", "racing", "subprocess")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: runs a whole study or starts processes "
                                       "(left out by `make test-fast`)")


def pytest_collection_modifyitems(config, items):
    for item in items:
        module = item.module.__name__.rsplit(".", 1)[-1] if item.module else ""
        if module in SLOW_MODULES or any(w in item.name for w in SLOW_WORDS):
            item.add_marker(pytest.mark.slow)
