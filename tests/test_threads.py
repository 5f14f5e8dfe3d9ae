"""Threads where they pay (sphconv.threads), compile notes (sphconv.compilenote), the
progress display (sphconv.run.progress) and which stream the command line writes to."""
from __future__ import annotations

import io
import time

import numba
import numpy as np
import pytest
from click.testing import CliRunner

import sphconv
from sphconv import compilenote
from sphconv.cli.main import main
from sphconv.run.progress import Progress, format_duration
from sphconv.threads import CHUNK, PAIR_NS, PARALLEL_MIN_S, limit_threads, threads_for

SMOKE = "configs/smoke.toml"


# ------------------------------------------------------------------ threads_for


def _pairs_for(method, seconds):
    """Pairs whose estimated one-thread time is ``seconds``."""
    return int(seconds / (PAIR_NS[method] * 1e-9))


def test_small_work_runs_serially_and_large_work_uses_every_thread():
    big_n = 100 * CHUNK
    assert threads_for("rk2", big_n, _pairs_for("rk2", 0.5 * PARALLEL_MIN_S), 2) == 1
    assert threads_for("rk2", big_n, _pairs_for("rk2", 2 * PARALLEL_MIN_S), 2) == 2
    assert threads_for("rk2", big_n, _pairs_for("rk2", 2 * PARALLEL_MIN_S), 8) == 8


def test_threads_never_exceed_the_chunks_or_what_is_available():
    lots = 10 ** 12  # pairs: far above the crossover
    assert threads_for("sph", CHUNK, lots, 4) == 1           # one chunk: nothing to share
    assert threads_for("sph", 3 * CHUNK, lots, 8) == 3       # three chunks, eight threads
    assert threads_for("sph", 100 * CHUNK, lots, 1) == 1     # one thread available


def test_a_method_of_its_own_counts_with_the_default_cost():
    from sphconv.threads import DEFAULT_PAIR_NS

    pairs = int(2 * PARALLEL_MIN_S / (DEFAULT_PAIR_NS * 1e-9))
    assert threads_for("not-registered", 100 * CHUNK, pairs, 2) == 2


def test_limit_threads_restores_the_count():
    before = numba.get_num_threads()
    with limit_threads(1):
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == before
    with limit_threads(before + 5):  # more than there is: unchanged
        assert numba.get_num_threads() == before


def test_the_bound_call_records_and_uses_its_thread_count():
    x, vol = sphconv.make_particles("cells", 0.0, 1.0, 1.0 / 64)
    prep = sphconv.prepare(x, vol, 3.0 / 64)
    call, res = sphconv.api.bind("rk2", prep, np.sin(x))
    assert call.threads == threads_for("rk2", prep.n, prep.neighbours.n_pairs) == 1
    seen = []
    real = sphconv.api.evaluate._run

    def spy(*a):
        seen.append(numba.get_num_threads())
        return real(*a)

    sphconv.api.evaluate._run = spy
    try:
        call()
    finally:
        sphconv.api.evaluate._run = real
    assert seen == [1]  # ran serially although Numba has more threads
    assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS  # and restored


@pytest.mark.parametrize("method", ["sph", "kgc", "rk2", "rk4"])
def test_results_do_not_depend_on_the_thread_choice(method):
    x, vol = sphconv.make_particles("jittered", 0.0, 1.0, 1.0 / 3000, seed=1)
    prep = sphconv.prepare(x, vol, 3.0 / 3000)
    f = np.sin(5 * x)
    auto = sphconv.run_prepared(method, prep, f)
    with limit_threads(1):
        one = sphconv.run_prepared(method, prep, f)
    np.testing.assert_array_equal(auto.grad, one.grad)
    np.testing.assert_array_equal(auto.flag, one.flag)


def test_reusing_the_outputs_writes_the_same_numbers():
    x, vol = sphconv.make_particles("nodes", 0.0, 1.0, 0.01)
    prep = sphconv.prepare(x, vol, 0.03)
    a = sphconv.run_prepared("rk2", prep, x ** 2)
    b = sphconv.run_prepared("rk2", prep, np.cos(x), out=a)
    assert b is a
    np.testing.assert_array_equal(b.grad, sphconv.run_prepared("rk2", prep, np.cos(x)).grad)
    other = sphconv.prepare(x, vol, 0.04)
    with pytest.raises(ValueError, match="same Prepared"):
        sphconv.run_prepared("rk2", other, x, out=a)


# ------------------------------------------------------------------ compile notes


class _FakeDispatcher:
    """Stands for a jitted function: what first_call needs is its identity."""


def test_a_slow_first_call_is_announced_with_progress_and_total(monkeypatch):
    monkeypatch.setattr(compilenote, "DELAY_S", 0.05)
    monkeypatch.setattr(compilenote, "EVERY_S", 0.1)
    notes = []
    d = _FakeDispatcher()
    with compilenote.first_call(d, "rk9", notify=notes.append):
        time.sleep(0.4)
    assert notes[0].startswith("compiling rk9 (once")
    assert any("still compiling rk9" in n for n in notes[1:-1])
    assert notes[-1].startswith("compiled rk9 in ")
    before = len(notes)
    with compilenote.first_call(d, "rk9", notify=notes.append):  # warm now: silent
        time.sleep(0.1)
    assert notes[before:] == []


def test_a_quick_first_call_is_silent_and_counts_as_one_off_time(monkeypatch):
    monkeypatch.setattr(compilenote, "DELAY_S", 5.0)
    notes = []
    before = compilenote.first_call_seconds()
    with compilenote.first_call(_FakeDispatcher(), "quick", notify=notes.append):
        time.sleep(0.02)
    assert notes == []
    assert compilenote.first_call_seconds() - before >= 0.02


# ------------------------------------------------------------------ progress


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_progress_eta_leaves_the_one_off_seconds_out():
    clock, one_off = _Clock(), [0.0]
    out = io.StringIO()
    p = Progress(out, tty=False, clock=clock, one_off_s=lambda: one_off[0])
    p(0, 10, "first case")
    assert p.eta_s() is None
    clock.t, one_off[0] = 12.0, 10.0  # 10 s compiling, 2 s of work for 2 cases
    p(2, 10, "done: second")
    assert p.eta_s() == pytest.approx(8.0)  # 1 s a case, 8 cases left


def test_progress_in_a_log_writes_a_line_every_twentieth_and_at_the_end():
    out = io.StringIO()
    p = Progress(out, tty=False, clock=_Clock(), one_off_s=lambda: 0.0)
    for k in range(41):
        p(k, 40, f"case {k}")
    lines = out.getvalue().splitlines()
    assert [ln.split("]")[0] for ln in lines] == [f"[{k:>2}/40" for k in range(0, 41, 2)]


def test_progress_on_a_terminal_redraws_one_line_and_keeps_it_under_notes():
    out = io.StringIO()
    p = Progress(out, tty=True, clock=_Clock(), one_off_s=lambda: 0.0)
    p(0, 3, "rk2 eta=3")
    p.note("compiling rk2 ...")
    text = out.getvalue()
    assert text.count("\r\033[K") == 2 and "compiling rk2 ...\n[0/3]" in text
    p.finish()
    assert out.getvalue().endswith("\n")


def test_format_duration():
    assert [format_duration(s) for s in (0, 59.4, 61, 3725)] == ["0:00", "0:59", "1:01",
                                                                 "1:02:05"]


# ------------------------------------------------------------------ streams


def test_run_writes_the_summary_to_stdout_and_progress_to_stderr(tmp_path):
    res = CliRunner().invoke(main, ["run", SMOKE, "--out", str(tmp_path / "s"), "--budget", "0"])
    assert res.exit_code == 0, res.output
    assert "cases:" in res.stdout and "computed" in res.stdout
    assert "[" in res.stderr and "/" in res.stderr and "cases:" not in res.stderr
    assert "done:" in res.stderr  # the progress names the cases


def test_quiet_prints_nothing_but_errors(tmp_path):
    res = CliRunner().invoke(main, ["run", SMOKE, "--out", str(tmp_path / "q"), "--budget", "0",
                                    "-q"])
    assert res.exit_code == 0, res.output
    assert res.stdout == "" and res.stderr == ""
    bad = tmp_path / "bad.toml"
    bad.write_text("[study]\nname = 'x'\n[[scenes]]\nname = 'a'\nmethods = ['nope']\n")
    res = CliRunner().invoke(main, ["run", str(bad), "-q"])
    assert res.exit_code == 2 and res.stdout == "" and "error:" in res.stderr


def test_study_rows_record_the_threads_the_evaluation_used(tmp_path):
    import pandas as pd

    res = CliRunner().invoke(main, ["run", SMOKE, "--out", str(tmp_path / "t"), "--budget", "0",
                                    "-q"])
    assert res.exit_code == 0, res.output
    df = pd.read_parquet(tmp_path / "t" / "cases.parquet")
    want = [threads_for(m, n, p) for m, n, p in zip(df.method, df.n_particles, df.n_pairs)]
    assert list(df.threads) == want
    assert (df.loops == 1).all() and set(df.time_unstable) <= {0, 1}  # --budget 0: uncalibrated
