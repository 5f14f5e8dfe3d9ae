"""The run lock (issue 12, class 4): race-free, stale locks taken, the holder named.

The race: worker processes, started once, meet at a barrier for each trial and all try
to take a lock that a dead run left behind (missing, empty, garbled, an old-format
record of a dead pid, a record of a dead pid); exactly one must win each trial, and
every loser's message must name the winner's pid.  The old scheme (create-exclusive,
judge staleness, delete, create again) let two processes win in 12 of 200 trials.
"""
import json
import multiprocessing as mp
import os
import signal
import socket
import subprocess
import sys

import pytest
from faults import assert_no_traceback, invoke, tiny_config
from lock_racer import racer

from sphconv.errors import UserError
from sphconv.results.lock import LockHeld, RunLock

WORKERS = 6    # more processes than the 2 cores: the scheduler interleaves them
TRIALS = 200   # as many as the report (two winners in 12 of 200); milliseconds each
KINDS = ("missing", "empty", "garbled", "old format", "dead pid")  # of stale lock, in turn


def _dead_pid() -> int:
    """The pid of a process that has exited (and been reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _stale(kind: str, dead: int) -> bytes | None:
    host = socket.gethostname()
    return {"missing": None, "empty": b"", "garbled": b"\x00\xff not a lock \xfe",
            "old format": f"{dead} {host} 2024-01-01T00:00:00".encode(),
            "dead pid": json.dumps({"pid": dead, "host": host, "started": "then"}).encode()}[kind]


def test_racing_processes_take_a_stale_lock_exactly_once(tmp_path):
    ctx = mp.get_context("spawn")
    path = tmp_path / ".lock"
    barrier, results = ctx.Barrier(WORKERS + 1, timeout=60), ctx.Queue()
    procs = [ctx.Process(target=racer, args=(path, barrier, results, TRIALS), daemon=True)
             for _ in range(WORKERS)]
    for p in procs:
        p.start()
    dead = _dead_pid()
    try:
        for trial in range(TRIALS):
            kind = KINDS[trial % len(KINDS)]
            content = _stale(kind, dead)
            if content is not None:
                path.write_bytes(content)
            barrier.wait()
            barrier.wait()
            got = [results.get(timeout=60) for _ in range(WORKERS)]
            winners = [pid for pid, won, _ in got if won]
            assert len(winners) == 1, (trial, kind, got)
            for _pid, won, message in got:
                if not won:
                    assert f"pid {winners[0]} on {socket.gethostname()}" in message, message
            barrier.wait()
            assert not path.exists(), "the winner's release removes the lock file"
    finally:
        barrier.abort()
        for p in procs:
            p.join(timeout=30)
            if p.is_alive():
                p.kill()


def test_a_run_killed_holding_the_lock_leaves_it_free(tmp_path):
    path = tmp_path / ".lock"
    code = ("import sys, time; from sphconv.results.lock import RunLock; RunLock(sys.argv[1]).acquire(); "
            "print('held', flush=True); time.sleep(120)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(path)], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(LockHeld) as held:
            RunLock(path).acquire()
        record = json.loads(path.read_text())
        assert record["pid"] == proc.pid and f"pid {proc.pid}" in str(held.value)
        assert f"started {record['started']}" in str(held.value)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert path.exists()  # left behind, naming a dead run: taken at once
    with RunLock(path) as lock:
        assert lock.held and json.loads(path.read_text())["pid"] == os.getpid()
    assert not path.exists()


def test_two_locks_in_one_process_exclude_each_other(tmp_path):
    first = RunLock(tmp_path / ".lock")
    first.acquire()
    with pytest.raises(LockHeld, match=f"pid {os.getpid()}"):
        RunLock(tmp_path / ".lock").acquire()
    first.release()
    with RunLock(tmp_path / ".lock"):
        pass


def test_an_old_format_lock_of_a_live_run_is_respected(tmp_path):
    path = tmp_path / ".lock"
    path.write_text(f"{os.getpid()} {socket.gethostname()} 2024-01-01T00:00:00")
    with pytest.raises(LockHeld, match="older sphconv; delete it if that run is dead"):
        RunLock(path).acquire()
    assert path.read_text().startswith(str(os.getpid()))  # left as it was


def test_a_folder_where_the_lock_file_belongs_is_refused(tmp_path):
    cfg = tiny_config(tmp_path)
    out = tmp_path / "out"
    (out / ".lock").mkdir(parents=True)
    res = invoke("run", cfg, "--out", out)
    assert_no_traceback(res)
    assert res.exit_code == 2 and str(out / ".lock") in res.output
    with pytest.raises(UserError, match="folder where sphconv keeps its run lock"):
        RunLock(out / ".lock").acquire()


def test_a_run_refused_by_a_held_lock_names_the_holder_and_leaves_it(tmp_path):
    cfg = tiny_config(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    with RunLock(out / ".lock"):
        res = invoke("run", cfg, "--out", out)
        assert res.exit_code == 2 and "another sphconv run" in res.output
        assert f"pid {os.getpid()} on {socket.gethostname()}" in res.output
        assert json.loads((out / ".lock").read_text())["pid"] == os.getpid()
    assert invoke("run", cfg, "--out", out, "-q").exit_code == 0
