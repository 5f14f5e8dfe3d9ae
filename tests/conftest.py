"""Test-session set-up shared by the whole suite.

Numba reads NUMBA_NUM_THREADS once, when it is first imported.  On a one-core machine
its default is 1, and the thread-count invariance tests could not split the work across
threads; ask for 2 there (oversubscription is harmless for a test).  An explicit setting
from the environment is always kept.

``make test-fast`` runs ``pytest -m "not slow"``.  A test that runs a whole study, starts
worker processes or kills a run (seconds each) carries the ``slow`` marker itself
(``pytestmark`` in a module, or ``@pytest.mark.slow``); everything else is a unit test
of well under a second once Numba's cache is warm.
"""
import os

if "NUMBA_NUM_THREADS" not in os.environ and (os.cpu_count() or 1) < 2:
    os.environ["NUMBA_NUM_THREADS"] = "2"


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: runs a whole study or starts processes "
                                       "(left out by `make test-fast`)")
