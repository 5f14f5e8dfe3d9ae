"""Distributed execution (sphconv.run.executors): a dask LocalCluster of two worker processes
and the local process pool give the serial run's numbers bit for bit, a worker killed
mid-run loses nothing that had finished, and --executor dask without dask exits 2."""
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from study_runs import slow_smoke_config
from click.testing import CliRunner

import dask
from distributed import Client, LocalCluster

from sphconv.cli.main import main
from sphconv.config.load import load_study
from sphconv.run.executors import (DASK_HINT, DaskExecutor, ProcessExecutor, available_cores,
                               split_groups)
from sphconv.run.study import expand, group_cases
from sphconv.threads import threads_for

# Whole studies or worker processes: left out by `make test-fast` (tests/conftest.py).
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
SMOKE = str(ROOT / "configs" / "smoke.toml")
ERROR_COLUMNS = ["rmse", "rmse_interior", "max_error", "l1", "n_singular", "cond_max", "status"]


def _run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def _table(out):
    return pd.read_parquet(Path(out) / "cases.parquet").sort_values(["scene", "case_id"],
                                                                    ignore_index=True)


def _cache_lines(out):
    path = Path(out) / "cache" / "cases.jsonl"
    return path.read_text().splitlines() if path.exists() else []


def _assert_same_errors(a, b):
    assert list(a.case_id) == list(b.case_id) and list(a.scene) == list(b.scene)
    for col in ERROR_COLUMNS:
        x, y = a[col].to_numpy(), b[col].to_numpy()
        same = (x == y) | (pd.isna(x) & pd.isna(y))  # equal to the last bit, NaN where NaN
        assert same.all(), (col, a[~same][["method", "dx", col]], b[~same][col])


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    res = _run("run", SMOKE, "--out", out, "-q")  # also fills Numba's cache for the workers
    assert res.exit_code == 0, res.output
    return _table(out)


@pytest.fixture(scope="module")
def cluster():
    # allowed-failures = 1: one lost worker reruns its task elsewhere, a second loses it.
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        lc = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None, silence_logs=50)
        client = Client(lc)
    client.wait_for_workers(2, timeout=60)
    yield lc, client
    client.close()
    lc.close()


def _kill_mid_run(cmd, out, kill):
    """Start ``cmd``, call ``kill()`` once 4 cases are cached, and wait for the run."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(_cache_lines(out)) < 4 and proc.poll() is None:
        time.sleep(0.02)
    before = _cache_lines(out)
    kill(proc)
    output, _ = proc.communicate(timeout=180)
    return proc.returncode, output, before


def _assert_complete_once(cfg, out, before):
    _, unique = expand(load_study(cfg))
    assert 4 <= len(before) < len(unique), "the kill must land mid-study"
    lines = _cache_lines(out)
    assert lines[:len(before)] == before  # what had finished is kept as it was
    keys = [json.loads(line)["key"] for line in lines]
    assert len(keys) == len(set(keys)) == len(unique)  # every case exactly once
    df = pd.read_parquet(out / "cases.parquet")
    assert len(df) == len(unique) and df.case_id.is_unique
    assert not (df.status == "failed").any(), df[df.status == "failed"].message.tolist()


# ----------------------------------------------------------------- same numbers


def test_dask_cluster_gives_the_serial_numbers_bit_for_bit(serial, cluster, tmp_path):
    lc, _ = cluster
    res = _run("run", SMOKE, "--out", tmp_path, "--executor", "dask",
               "--scheduler", lc.scheduler_address)  # not -q: the notes are checked
    assert res.exit_code == 0, res.output
    assert "not comparable with local ones" in res.output  # the timing caveat
    df = _table(tmp_path)
    _assert_same_errors(serial, df)
    assert set(df.host) == {socket.gethostname()}          # each row records its host
    import numba  # the workers inherit this process's NUMBA_NUM_THREADS

    share = min(max(1, available_cores() // 2), numba.config.NUMBA_NUM_THREADS)
    # each row: the threads its evaluation used, of the `share` cores a worker has
    assert list(df.threads) == [threads_for(m, n, p, share) for m, n, p in
                                zip(df.method, df.n_particles, df.n_pairs)]
    assert list(df.columns) == list(serial.columns)         # the same tidy table
    assert json.loads((tmp_path / "manifest.json").read_text())["n_run"] == len(df)


def test_process_pool_gives_the_serial_numbers_bit_for_bit(serial, tmp_path):
    res = _run("run", SMOKE, "--out", tmp_path, "--executor", "processes", "--jobs", 2,
               "--threads-per-worker", 1)
    assert res.exit_code == 0, res.output
    assert "not comparable" in res.output
    df = _table(tmp_path)
    _assert_same_errors(serial, df)
    assert set(df.host) == {socket.gethostname()} and set(df.threads) == {1}
    res = _run("run", SMOKE, "--out", tmp_path, "--executor", "processes", "--jobs", 2)
    assert res.exit_code == 0 and "0 computed" in res.output  # cache shared with local runs


def test_exclusive_timing_one_case_per_worker(serial, tmp_path):
    # dask without --scheduler: its own LocalCluster, every worker offering timing=1.
    res = _run("run", SMOKE, "--out", tmp_path / "d", "-q", "--executor", "dask", "--jobs", 2,
               "--exclusive-timing", "--max-levels", 1)
    assert res.exit_code == 0, res.output
    d = _table(tmp_path / "d")
    _assert_same_errors(serial[serial.case_id.isin(d.case_id)].reset_index(drop=True), d)
    res = _run("run", SMOKE, "--out", tmp_path / "p", "--executor", "processes",
               "--jobs", 1, "--exclusive-timing", "--max-levels", 1)
    assert res.exit_code == 0, res.output
    assert "exclusive timing" in res.output
    assert set(_table(tmp_path / "p").threads) == {1}  # single-threaded, pinned workers


def test_exclusive_timing_needs_the_timing_resource(cluster, tmp_path):
    lc, _ = cluster  # its workers offer no resources
    res = _run("run", SMOKE, "--out", tmp_path, "--executor", "dask", "--scheduler",
               lc.scheduler_address, "--exclusive-timing")
    assert res.exit_code == 2, res.output
    assert "--resources timing=1" in res.output and "Traceback" not in res.output


# ------------------------------------------------------------------- lost workers


def test_killed_dask_worker_loses_only_its_running_cases(cluster, tmp_path):
    lc, client = cluster
    cfg, out = slow_smoke_config(tmp_path, 0.12), tmp_path / "k"
    pids = client.run(os.getpid)

    def kill(proc):
        os.kill(next(iter(pids.values())), signal.SIGKILL)

    cmd = [sys.executable, "-m", "sphconv.cli.main", "run", str(cfg), "--out", str(out), "-q",
           "--executor", "dask", "--scheduler", lc.scheduler_address]
    rc, output, before = _kill_mid_run(cmd, out, kill)
    assert rc == 0, output  # the scheduler reran the lost task on the other worker
    _assert_complete_once(cfg, out, before)


def test_killed_pool_worker_loses_only_its_running_case(tmp_path):
    import psutil

    cfg, out = slow_smoke_config(tmp_path, 0.12), tmp_path / "k"

    def kill(proc):  # one of this run's own pool processes, nothing else
        workers = [p for p in psutil.Process(proc.pid).children()
                   if "spawn_main" in " ".join(p.cmdline())]
        assert workers
        workers[0].kill()

    cmd = [sys.executable, "-m", "sphconv.cli.main", "run", str(cfg), "--out", str(out),
           "--executor", "processes", "--jobs", "2"]  # not -q: the warning is checked
    rc, output, before = _kill_mid_run(cmd, out, kill)
    assert rc == 0, output
    assert "killed by SIGKILL" in output and "retried" in output
    _assert_complete_once(cfg, out, before)


class _KillsItsWorker:
    """Unpickling this (as a case's timing) makes a pool process exit at once."""

    def __reduce__(self):
        return os._exit, (3,)


class _KillsItsDaskWorker:
    """A case's timing that makes the process reading it exit, unless it is this one (the
    scheduler of a LocalCluster runs here and unpickles task arguments too)."""

    def __init__(self):
        self.__dict__["pid"] = os.getpid()

    def __getattr__(self, name):
        if "pid" not in self.__dict__:
            raise AttributeError(name)
        if os.getpid() != self.__dict__["pid"]:
            os._exit(3)
        raise AttributeError(name)


def _two_cases():
    _, unique = expand(load_study(SMOKE))
    group = sorted(group_cases(list(unique)), key=len)[0]
    return unique, [group[0], group[1]]


def test_a_case_that_keeps_killing_its_worker_becomes_a_failed_row():
    unique, (bad, good) = _two_cases()
    timings = {bad: _KillsItsWorker(), good: unique[good]}
    pool = ProcessExecutor(jobs=1, threads_per_worker=1, retries=1)
    rows = {c: r for c, r, _ in pool.map_groups([[bad], [good]], timings, set())}
    assert rows[good]["status"] != "failed" and rows[good]["host"] == socket.gethostname()
    assert rows[bad]["status"] == "failed"
    assert "WorkerLost: worker process" in rows[bad]["message"]  # names the lost process
    assert "exited with code 3" in rows[bad]["message"] and "2 attempt(s)" in rows[bad]["message"]


def test_a_task_that_keeps_killing_dask_workers_becomes_failed_rows(cluster):
    import cloudpickle

    _, client = cluster
    _, (bad, _good) = _two_cases()
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import it
    try:
        ex = DaskExecutor(client, threads_per_worker=1)
        rows = list(ex.map_groups([[bad]], {bad: _KillsItsDaskWorker()}, set()))
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert [(c, r["status"]) for c, r, _ in rows] == [(bad, "failed")]
    assert rows[0][1]["message"].startswith("WorkerLost: dask worker tcp://"), rows[0][1]["message"]


# --------------------------------------------------------------- options, errors


def test_dask_missing_exits_2_with_the_install_hint(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "dask", None)  # `import dask` now raises ImportError
    monkeypatch.setitem(sys.modules, "distributed", None)
    res = _run("run", SMOKE, "--out", tmp_path, "--executor", "dask",
               "--scheduler", "tcp://127.0.0.1:8786")
    assert res.exit_code == 2
    assert DASK_HINT in res.output and "pip install 'sphconv[dask]'" in res.output
    assert "Traceback" not in res.output and not (tmp_path / "cases.parquet").exists()


@pytest.mark.parametrize("args, msg", [
    (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler needs --executor dask"),
    (["--jobs", "2"], "need(s) --executor processes or dask"),
    (["--executor", "processes", "--exclusive-timing", "--jobs", "999"], "more than the"),
    (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:1", "--jobs", "2"], "--jobs sets"),
    (["--executor", "dask", "--scheduler", "/nonexistent/scheduler.json"], "no dask scheduler file"),
])
def test_inconsistent_options_exit_2(args, msg, tmp_path):
    res = _run("run", SMOKE, "--out", tmp_path, *args)
    assert res.exit_code == 2, res.output
    assert msg in res.output


def test_unreachable_scheduler_exits_2(tmp_path):
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        res = _run("run", SMOKE, "--out", tmp_path, "--executor", "dask", "--scheduler",
                   "tcp://127.0.0.1:9", "--max-levels", 1)
    assert res.exit_code == 2, res.output
    assert "cannot connect to the dask scheduler at tcp://127.0.0.1:9" in res.output


def test_split_groups_keeps_windows_together():
    _, unique = expand(load_study(SMOKE))
    groups = group_cases(list(unique))
    parts = split_groups(groups)
    assert sorted(map(id, (c for p in parts for c in p))) == sorted(map(id, unique))
    assert all(len({c.windows_key for c in p}) == 1 for p in parts)
    assert len(parts) > len(groups)  # more tasks than particle sets: better balance
    sizes = [p[0].n_particles * len(p) for p in parts]
    assert sizes == sorted(sizes, reverse=True)
    assert np.all(np.asarray([len(p) for p in parts]) >= 1)
