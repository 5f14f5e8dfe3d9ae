"""Write failures at every write site (issue 12, class 3).

Each test enumerates the write events of a clean command (tests/faults.py) and fails
each in turn, with each errno of ``faults.CODES`` in turn, once (a transient fault) or
from there on (a full disk stays full).  For every one it asserts what the README's
reliability section promises: exit code 3, a message naming the file and the cause,
no traceback, the lock released, no temporary file left, every file either as it was
or whole, the cache made of whole valid lines, and a rerun that ends with the tables
of an uninterrupted run, computing only what had not finished.
"""
import errno
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from faults import (CODES, WriteFaults, assert_no_traceback, invoke, leftovers, stable_table,
                    target_of, tiny_config)

from sphconv.results import fileio

from tools import readme
from sphconv.results.lock import RunLock
from sphconv.results.store import Store

N_CASES = 4  # faults.TINY: 2 methods x 2 dx


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny study's config, an uninterrupted run of it and that run's stable table."""
    folder = tmp_path_factory.mktemp("tiny")
    cfg = tiny_config(folder)
    ref = folder / "ref"
    res = invoke("run", cfg, "--out", ref, "-q")
    assert res.exit_code == 0, res.output
    return cfg, ref, stable_table(ref)


def _cache(root: Path):
    """(valid entries by key, corrupt lines, raw bytes) of a folder's cache."""
    path = Path(root) / "cache" / "cases.jsonl"
    rows, bad = Store(root).load_cache()  # not locked: reads, repairs nothing
    return rows, bad, path.read_bytes() if path.exists() else b""


def _assert_clean_failure(res, root: Path, event: str, path: str, code: int):
    """What every failed write must leave (see the module docstring)."""
    assert_no_traceback(res)
    assert res.exit_code == 3, (event, path, res.output)
    target = target_of(path)
    if target.name.startswith(".write-test") or (event == "os.mkdir" and
                                                 target in (root, root / "cache")):
        target = root  # the folder check of `run`: "cannot write to the output folder"
    assert "cannot write" in res.output and str(target) in res.output, (path, res.output)
    assert os.strerror(code) in res.output, res.output
    assert not (root / ".lock").exists()
    if root.exists():
        with RunLock(root / ".lock"):  # and nothing holds it
            pass
    assert leftovers(root) == [], (path, leftovers(root))


def _assert_resumes(cfg, root: Path, table, n_kept: int):
    """A clean rerun computes only what was not kept, and ends with ``table``."""
    res = invoke("run", cfg, "--out", root)
    assert res.exit_code == 0, res.output
    assert f"{N_CASES - n_kept} computed, {n_kept} from cache" in res.output, res.output
    pd.testing.assert_frame_equal(stable_table(root), table)
    keys = [json.loads(line)["key"] for line in (root / "cache" / "cases.jsonl").read_text()
            .splitlines()]
    assert sorted(keys) == sorted(table["case_id"])  # each case once: nothing duplicated


def _events(args, root):
    with WriteFaults(root).count() as faults:
        res = invoke(*args)
    assert res.exit_code in (0, 1), res.output
    return list(faults.events)


def test_every_write_of_a_run_fails_cleanly_and_the_run_resumes(tiny, tmp_path):
    cfg, _, table = tiny
    events = _events(["run", cfg, "--out", tmp_path / "count", "-q"], tmp_path / "count")
    seen = {target_of(p).name for _, p in events}
    assert {".lock", "cases.jsonl", "cases.parquet", "cases.csv", "manifest.json"} <= seen
    for sticky in (False, True):
        for k in range(len(events)):
            code = CODES[k % len(CODES)]
            out = tmp_path / f"{'sticky' if sticky else 'once'}-{k}"
            with WriteFaults(out).fail(k, code, sticky) as faults:
                res = invoke("run", cfg, "--out", out, "-q")
            assert len(faults.events) > k, "the run's write events changed between runs"
            event, path = faults.events[k]
            _assert_clean_failure(res, out, event, path, code)
            rows, bad, raw = _cache(out)
            assert bad == 0 and (raw == b"" or raw.endswith(b"\n")), raw[-80:]
            n_appended = sum(1 for e, p in faults.events[:k] if p.endswith("cases.jsonl"))
            assert len(rows) == n_appended  # every case appended before the fault is kept
            _assert_resumes(cfg, out, table, len(rows))


def _snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


@pytest.mark.parametrize("command", ["plot", "check", "matrix"])
def test_every_write_of_a_reading_command_fails_cleanly(tiny, tmp_path, command, monkeypatch):
    _, ref, _ = tiny
    monkeypatch.chdir(tmp_path)

    def args(root):
        return {"plot": ["plot", root, "--format", "png"],
                "check": ["check", root, "--report", root / "report.md"],
                "matrix": ["matrix", root]}[command]

    clean = tmp_path / "clean"
    shutil.copytree(ref, clean)
    events = _events(args(clean), clean)
    assert events, f"{command} writes nothing?"
    after = _snapshot(clean)
    # A reading command stops at its first failed write, so a fault that stays (a full
    # disk) fails the same way as one that does not: once is enough.
    for k in range(len(events)):
        code = CODES[k % len(CODES)]
        work = tmp_path / f"fault-{k}"
        shutil.copytree(ref, work)
        before = _snapshot(work)
        with WriteFaults(work).fail(k, code) as faults:
            res = invoke(*args(work))
        if command == "check" and "claims.csv" in faults.events[k][1]:
            # a by-product: a warning naming the cause, and the check goes on
            assert_no_traceback(res)
            assert res.exit_code == 0 and "warning: cannot write" in res.output, res.output
            assert os.strerror(code) in res.output and not (work / "claims.csv").exists()
            continue
        _assert_clean_failure(res, work, *faults.events[k], code)
        assert len(faults.events) == k + 1, "it wrote on after a failed write"
        for name, data in _snapshot(work).items():  # each file as it was, or whole
            assert data in (before.get(name), after.get(name)), (k, name)
        if k in (0, len(events) - 1):  # and it works again once the disk does
            res = invoke(*args(work))
            assert res.exit_code in (0, 1) and set(_snapshot(work)) == set(after), res.output


def test_every_write_of_the_readme_update_fails_cleanly(tmp_path, capsys):
    repo = tmp_path / "repo"
    (repo / "results" / "stress").mkdir(parents=True)
    (repo / "results" / "stress" / "stability.md").write_text("| new |\n")
    (repo / "docs").mkdir()
    (repo / "README.md").write_text("intro\n")  # the splicer runs at a repository's root
    page = repo / "docs" / "stability.md"  # the page that holds the stability block
    text = "intro\n<!-- BEGIN stability -->\nold\n<!-- END stability -->\n"
    page.write_text(text)
    with WriteFaults(repo).count() as faults:
        readme.main([str(repo)])
    events = list(faults.events)
    assert [target_of(p).name for _, p in events] == ["stability.md", "stability.md"]
    page.write_text(text)
    capsys.readouterr()
    for k, code in enumerate((errno.ENOSPC, errno.EROFS)):
        with WriteFaults(repo).fail(k, code), pytest.raises(SystemExit) as exit_:
            readme.main([str(repo)])
        assert exit_.value.code == 3
        err = capsys.readouterr().err
        assert f"cannot write {page}" in err and os.strerror(code) in err
        assert page.read_text() == text and leftovers(repo) == []


# ------------------------------------------------------------------ the cache's lines


def _fail_cache_write(monkeypatch, nth: int, also_truncate: bool):
    """Make the ``nth`` (1-based) write to the cache write half its bytes, then fail
    with ENOSPC (and, ``also_truncate``, make cutting it back fail too)."""
    real_write, real_truncate = os.write, os.ftruncate
    seen = {"n": 0}

    def is_cache(fd):
        try:
            return os.readlink(f"/proc/self/fd/{fd}").endswith("cases.jsonl")
        except OSError:
            return False

    def write(fd, data):
        if is_cache(fd):
            seen["n"] += 1
            if seen["n"] == nth:
                real_write(fd, bytes(data[: len(data) // 2]))
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(fd, data)

    def truncate(fd, length):
        if also_truncate and is_cache(fd):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_truncate(fd, length)

    monkeypatch.setattr(os, "write", write)
    monkeypatch.setattr(os, "ftruncate", truncate)


def test_a_cache_line_cut_mid_write_is_cut_back(tiny, tmp_path, monkeypatch):
    cfg, _, table = tiny
    out = tmp_path / "cut"
    with monkeypatch.context() as m:
        _fail_cache_write(m, 3, also_truncate=False)
        res = invoke("run", cfg, "--out", out, "-q")
    assert res.exit_code == 3 and "cases.jsonl" in res.output and "No space" in res.output
    rows, bad, raw = _cache(out)
    assert len(rows) == 2 and bad == 0 and raw.endswith(b"\n")
    _assert_resumes(cfg, out, table, 2)


def test_a_torn_last_line_is_repaired_and_reported_once(tiny, tmp_path, monkeypatch):
    cfg, _, table = tiny
    out = tmp_path / "torn"
    with monkeypatch.context() as m:  # the cut cannot even be undone: a torn line stays
        _fail_cache_write(m, 3, also_truncate=True)
        assert invoke("run", cfg, "--out", out, "-q").exit_code == 3
    rows, bad, raw = _cache(out)
    assert len(rows) == 2 and bad == 1 and not raw.endswith(b"\n")
    res = invoke("run", cfg, "--out", out)
    assert res.exit_code == 0 and "1 corrupt cache entry" in res.output, res.output
    assert "2 computed" in res.output  # the torn case and the one never started
    rows, bad, raw = _cache(out)
    assert len(rows) == N_CASES and bad == 0 and raw.count(b"\n") == N_CASES  # glued onto nothing
    res = invoke("run", cfg, "--out", out)
    assert "corrupt cache" not in res.output and "0 computed" in res.output, res.output
    pd.testing.assert_frame_equal(stable_table(out), table)


def test_corrupt_lines_are_reported_once_then_removed(tiny, tmp_path):
    cfg, ref, table = tiny
    out = tmp_path / "corrupt"
    shutil.copytree(ref, out)
    cache = out / "cache" / "cases.jsonl"
    lines = cache.read_bytes().split(b"\n")[:-1]
    lines[0] = lines[0].replace(b'"rmse": ', b'"rmse": 1', 1)  # a flipped digit
    lines[1] = b"\xff\xfe not json"                               # garbage
    cache.write_bytes(b"\n".join(lines + [lines[2], b""]))        # and a duplicate line
    res = invoke("run", cfg, "--out", out)
    assert "2 corrupt cache entries" in res.output and "2 computed" in res.output, res.output
    assert cache.read_bytes().count(b"\n") == N_CASES and _cache(out)[1] == 0
    res = invoke("run", cfg, "--out", out)
    assert "corrupt cache" not in res.output and "0 computed" in res.output
    pd.testing.assert_frame_equal(stable_table(out), table)


def test_append_line_repairs_a_torn_tail_and_undoes_a_failed_write(tmp_path, monkeypatch):
    path = tmp_path / "lines"
    path.write_bytes(b"one\ntw")
    fileio.append_line(path, b"three\n")
    assert path.read_bytes() == b"one\nthree\n"
    real = os.write
    monkeypatch.setattr(os, "write", lambda fd, data: (real(fd, bytes(data[:2])),
                                                       (_ for _ in ()).throw(
                                                           OSError(errno.EIO, "I/O error")))[0])
    with pytest.raises(fileio.WriteError, match="cannot write .*lines: I/O error"):
        fileio.append_line(path, b"four\n")
    assert path.read_bytes() == b"one\nthree\n"


def test_a_report_in_a_missing_folder_names_the_folder(tiny, tmp_path):
    _, ref, _ = tiny
    report = tmp_path / "nowhere" / "report.md"
    res = invoke("check", ref, "--report", report)
    assert_no_traceback(res)
    assert res.exit_code == 2  # a path wrong as given, not a failing disk
    assert f"cannot write {report}" in res.output and f"{report.parent} does not exist" in res.output


# ------------------------------------------------------------------ a real file-size limit


def _limited_run(cfg, out, limit: int):
    """``sphconv run`` in a subprocess whose files may not grow beyond ``limit`` bytes
    (RLIMIT_FSIZE; SIGXFSZ ignored, so the write fails with EFBIG instead of killing it)."""
    code = ("import resource, signal; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
            f"resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit})); "
            "from sphconv.cli.main import main; main()")
    return subprocess.run([sys.executable, "-c", code, "run", str(cfg), "--out", str(out), "-q"],
                          capture_output=True, text=True, timeout=300)


def test_a_file_size_limit_fails_cleanly_and_the_run_resumes(tiny, tmp_path):
    cfg, ref, table = tiny
    line = len((ref / "cache" / "cases.jsonl").read_bytes().split(b"\n")[0]) + 1
    small = max(len((ref / name).read_bytes()) for name in
                ("cache/cases.jsonl", "cases.csv", "manifest.json")) + 512
    assert small < (ref / "cases.parquet").stat().st_size // 2, "parquet no longer the largest"
    # 1.5 lines: the second case's line is cut by the limit; "small": only the parquet
    # table is too large.
    for limit, victim, kept in ((line * 3 // 2, "cases.jsonl", 1),
                                (small, "cases.parquet", N_CASES)):
        out = tmp_path / victim
        res = _limited_run(cfg, out, limit)
        assert res.returncode == 3, res.stdout + res.stderr
        assert "Traceback" not in res.stderr and f"cannot write {out}" in res.stderr
        assert victim in res.stderr and "File too large" in res.stderr, res.stderr
        assert not (out / ".lock").exists() and leftovers(out) == []
        rows, bad, raw = _cache(out)
        assert (len(rows), bad) == (kept, 0) and raw.endswith(b"\n")
        _assert_resumes(cfg, out, table, kept)
