"""Compilation the user can see: a note before a routine compiles, progress while it does.

Numba compiles a routine at its first call in a process, or loads it from its on-disk
cache (a few hundredths of a second).  A cold compile takes seconds, which a user would
otherwise take for a hang.  ``first_call(dispatcher, label)`` wraps the first call of a
jitted function in a process: if the call is still running after ``DELAY_S`` (so a load
from the cache stays silent) it announces, through the installed notifier, which
routine is compiling, that this happens once, and where the compiled code is cached;
then every ``EVERY_S`` how long it has taken; and at the end the total.  The ticker is
a daemon thread: Numba's LLVM passes run in C with the GIL released, so it keeps time.

The notifier is None by default (the library prints nothing); the command line installs
one that writes to stderr unless ``--quiet`` (``set_notifier``).
"""
from __future__ import annotations

import contextlib
import threading
import time

__all__ = ["set_notifier", "first_call", "is_warm", "first_call_seconds", "DELAY_S", "EVERY_S"]

#: Silence for a call that returns sooner (a load from Numba's cache takes ~0.02 s).
DELAY_S = 0.5
#: Interval of the "still compiling" lines.
EVERY_S = 5.0

_notify = None
_warm: set = set()
_spent = [0.0]  # seconds of every first call so far (compiling or loading the cache)


def first_call_seconds() -> float:
    """Seconds this process spent in first calls (``first_call``): one-off costs that a
    progress estimate leaves out of its rate."""
    return _spent[0]


def set_notifier(fn) -> None:
    """Install ``fn(message)`` as the receiver of compile notes (None: silence)."""
    global _notify
    _notify = fn


def is_warm(dispatcher) -> bool:
    """Whether ``dispatcher`` has been called (through ``first_call``) in this process."""
    return id(dispatcher) in _warm


def _cache_dir(dispatcher) -> str:
    try:
        return str(dispatcher._cache._impl.locator.get_cache_path())
    except AttributeError:  # not a cached dispatcher, or Numba moved it
        from numba.core import config

        return config.CACHE_DIR or "Numba's cache directory"


@contextlib.contextmanager
def first_call(dispatcher, label: str, notify=None):
    """Around the first call of ``dispatcher`` in this process: the notes of the module
    docstring through ``notify`` (default: the installed notifier); nothing afterwards."""
    notify = notify or _notify
    if id(dispatcher) in _warm:
        yield
        return
    if notify is None:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            _warm.add(id(dispatcher))
            _spent[0] += time.perf_counter() - t0
        return
    done = threading.Event()
    started = time.perf_counter()
    told = []

    def ticker():
        if done.wait(DELAY_S):
            return
        told.append(True)
        notify(f"compiling {label} (once: the machine code is cached in "
               f"{_cache_dir(dispatcher)} for later runs) ...")
        while not done.wait(EVERY_S):
            notify(f"  still compiling {label}: {time.perf_counter() - started:.0f} s")

    thread = threading.Thread(target=ticker, name=f"compile-note-{label}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()
        _warm.add(id(dispatcher))
        _spent[0] += time.perf_counter() - started
        if told:
            notify(f"compiled {label} in {time.perf_counter() - started:.1f} s")
