"""The worker of test_lock's race, in a module of its own so that a spawned worker
imports only this and sphconv.results.lock (not the test modules' pandas and click)."""
import os
import threading

from sphconv.results.lock import LockHeld, RunLock


def racer(path, barrier, results, trials):
    """For each trial: wait until the stale lock is in place, try to take the lock, report
    ``(pid, won, message)``, wait until everyone has tried, release, wait again."""
    try:
        for _ in range(trials):
            barrier.wait()
            lock = RunLock(path)
            try:
                lock.acquire()
                results.put((os.getpid(), True, ""))
            except LockHeld as e:
                results.put((os.getpid(), False, str(e)))
            barrier.wait()
            lock.release()
            barrier.wait()
    except threading.BrokenBarrierError:  # the test failed and gave up
        pass
