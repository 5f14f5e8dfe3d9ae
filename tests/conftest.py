"""Test-session set-up shared by the numerical-core tests.

Numba reads NUMBA_NUM_THREADS once, when it is first imported.  On a one-core machine
its default is 1, and test_api.test_thread_count_invariance could not split the work
across threads; ask for 2 there (oversubscription is harmless for a test).  An explicit
setting from the environment is always kept.
"""
import os

if "NUMBA_NUM_THREADS" not in os.environ and (os.cpu_count() or 1) < 2:
    os.environ["NUMBA_NUM_THREADS"] = "2"
