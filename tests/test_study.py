"""The study engine end to end on configs/smoke.toml, through the click CLI."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sphconv.results.schema import SCHEMA_VERSION, axis0
from click.testing import CliRunner
from study_runs import slow_smoke_config

import sphconv
from sphconv.cli.main import main
from sphconv.errors import UserError
from sphconv.config.load import load_study
from sphconv.run.study import expand

SMOKE = "configs/smoke.toml"


def _run(*args):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    res = _run("run", SMOKE, "--out", str(out), "--quiet")
    assert res.exit_code == 0, res.output
    return out


def test_tables_exist_and_agree(smoke):
    pq = pd.read_parquet(smoke / "cases.parquet")
    csv = pd.read_csv(smoke / "cases.csv", keep_default_na=True)
    _, unique = expand(load_study(SMOKE))
    assert len(pq) == len(unique)  # smoke's scenes share no case
    assert list(pq.columns) == list(csv.columns)
    for col in ("rmse", "rmse_interior", "time_s", "dx", "eta"):
        np.testing.assert_allclose(pq[col].to_numpy(), csv[col].to_numpy(), rtol=1e-15, equal_nan=True)
    assert (pq["method"] == csv["method"]).all()
    required = ("scene function method kernel kappa eta layout layout_params seed dx n_particles rmse "
                "rmse_interior max_error n_nonfinite n_singular cond_max time_s time_min_s repeats "
                "compile_s threads status").split()
    assert not set(required) - set(pq.columns)
    assert set(pq["status"]) <= {"ok", "roundoff", "singular"}


def test_manifest_is_complete(smoke):
    m = json.loads((smoke / "manifest.json").read_text())
    for key in ("config_text", "config_hash", "git_commit", "git_dirty", "python", "numpy", "numba",
                "llvmlite", "pandas", "pyarrow", "cpu", "threads", "started", "finished"):
        assert key in m, key
    assert m["config_text"] == Path(SMOKE).read_text()
    assert [s["name"] for s in m["scenes"]] == ["quadratic", "cubic"]


def test_rmse_matches_the_python_api(smoke):
    df = pd.read_parquet(smoke / "cases.parquet")
    for _, row in df.sample(6, random_state=1).iterrows():
        x, vol = sphconv.make_particles(row.layout, *axis0(row.box), row.dx)
        p = json.loads(row.function_params)["p"]
        res = sphconv.gradient(row.method, x, vol, (x - 1) ** p, row.eta * row.dx, kernel=row.kernel)
        rmse = np.sqrt(np.mean((res.grad - p * (x - 1) ** (p - 1)) ** 2))
        # Same code, same inputs, same order of summation: equal to the last bit.
        assert rmse == row.rmse or (np.isnan(rmse) and np.isnan(row.rmse))


def test_second_run_recomputes_nothing_and_force_does(smoke):
    res = _run("run", SMOKE, "--out", str(smoke))
    assert res.exit_code == 0
    assert "0 computed" in res.output
    res = _run("run", SMOKE, "--out", str(smoke), "--force")
    n = len(pd.read_parquet(smoke / "cases.parquet"))
    assert f"{n} computed" in res.output


def test_dry_run_lists_without_computing(tmp_path):
    res = _run("run", SMOKE, "--out", str(tmp_path / "d"), "--dry-run")
    assert res.exit_code == 0
    assert "would run" in res.output and "rk2" in res.output
    assert not (tmp_path / "d" / "cases.parquet").exists()


def test_particles_option_writes_per_particle_values(tmp_path):
    out = tmp_path / "p"
    res = _run("run", SMOKE, "--out", str(out), "-q", "--particles", "method=rk2,eta=2,dx=0.05")
    assert res.exit_code == 0, res.output
    files = list((out / "particles").glob("*.parquet"))
    assert len(files) == 2  # rk2, eta = 2, dx = 0.05 in both scenes (quadratic and cubic)
    part = pd.read_parquet(files[0])
    assert {"x", "f", "exact", "gradient", "error", "cond", "flag"} <= set(part.columns)
    np.testing.assert_array_equal(part["error"], part["gradient"] - part["exact"])


@pytest.mark.parametrize("args,msg", [
    (["run", "configs/nope.toml"], "no such file"),
    (["run", SMOKE, "--particles", "methd=rk2"], "did you mean 'method'"),
])
def test_usage_errors_exit_2(args, msg, tmp_path):
    res = CliRunner().invoke(main, args + ["--out", str(tmp_path / "u")])
    assert res.exit_code == 2, res.output
    assert msg in res.output


def test_config_error_exit_2_names_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(Path(SMOKE).read_text().replace('methods = ["rk1", "rk2"]', 'methods = ["rk1", "rk3x"]'))
    res = CliRunner().invoke(main, ["run", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "scenes[1].methods[1]" in res.output and "Traceback" not in res.output


def test_a_failed_case_is_recorded_and_the_run_goes_on(tmp_path, monkeypatch):
    from sphconv.run import study as study_mod

    real = study_mod.evaluate_case

    def flaky(case, *a, **k):
        if case.method == "cgck" and case.dx == 0.05:
            raise RuntimeError("injected failure")
        return real(case, *a, **k)

    monkeypatch.setattr(study_mod, "evaluate_case", flaky)
    res = _run("run", SMOKE, "--out", str(tmp_path / "f"), "-q")
    assert res.exit_code == 1
    df = pd.read_parquet(tmp_path / "f" / "cases.parquet")
    bad = df[df.status == "failed"]
    assert len(bad) == 2 and (bad.method == "cgck").all()  # eta 1 and 2 at dx = 0.05
    assert bad.message.str.contains("injected failure").all()
    assert (df.status != "failed").sum() == len(df) - 2


@pytest.mark.slow  # kills a whole run mid-way (seconds)
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_killed_run_resumes_with_every_case_once(tmp_path, sig):
    cfg = slow_smoke_config(tmp_path, 0.06)  # each case ~0.06 s: the kill lands mid-study
    out = tmp_path / "k"
    cache = out / "cache" / "cases.jsonl"
    exe = [sys.executable, "-m", "sphconv.cli.main", "run", str(cfg), "--out", str(out), "-q"]
    proc = subprocess.Popen(exe, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.time() + 120
    while time.time() < deadline:
        if cache.exists() and len(cache.read_text().splitlines()) >= 4:
            break
        time.sleep(0.05)
    os.kill(proc.pid, sig)
    proc.wait(timeout=60)
    n_done = len(cache.read_text().splitlines())
    _, unique = expand(load_study(cfg))
    assert 4 <= n_done < len(unique), "the kill must land mid-study"
    if sig == signal.SIGTERM:
        assert proc.returncode == 130
        assert len(pd.read_parquet(out / "cases.parquet")) == n_done  # tables of what finished
    res = subprocess.run(exe, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    df = pd.read_parquet(out / "cases.parquet")
    assert len(df) == len(unique) and df.case_id.is_unique
    keys = [json.loads(line)["key"] for line in cache.read_text().splitlines()]
    assert len(keys) == len(set(keys)) == len(unique)  # nothing computed twice


def test_second_run_on_a_locked_folder_is_refused(tmp_path):
    out = tmp_path / "l"
    out.mkdir()
    (out / ".lock").write_text(f"{os.getpid()} {os.uname().nodename} now")
    res = CliRunner().invoke(main, ["run", SMOKE, "--out", str(out)])
    assert res.exit_code == 2
    assert "another sphconv run" in res.output


def test_corrupt_cache_line_is_reported_and_recomputed(tmp_path):
    out = tmp_path / "c"
    assert _run("run", SMOKE, "--out", str(out), "-q").exit_code == 0
    cache = out / "cache" / "cases.jsonl"
    lines = cache.read_text().splitlines()
    lines[0] = lines[0].replace('"rmse": ', '"rmse": 1', 1)  # a flipped digit
    lines[1] = lines[1][: len(lines[1]) // 2]                # a torn write
    cache.write_text("\n".join(lines) + "\n")
    res = _run("run", SMOKE, "--out", str(out))
    assert "2 corrupt cache entries" in res.output
    assert "2 computed" in res.output


# ------------------------------------------------------------------ schema and versions


def test_columns_are_the_schema_in_order(smoke):
    from dataclasses import fields

    from sphconv.results.schema import CASE_COLUMNS, COLUMNS
    from sphconv.run.study import Case

    assert tuple(f.name for f in fields(Case)) == CASE_COLUMNS
    df = pd.read_parquet(smoke / "cases.parquet")
    assert list(df.columns) == [c.name for c in COLUMNS]
    for c in COLUMNS:  # the declared dtypes are the table's
        kind = {"float": "f", "int": "i", "str": "O"}[c.dtype]
        if kind == "O":  # object or pandas' string dtype, holding text
            assert pd.api.types.is_string_dtype(df[c.name]), (c.name, df[c.name].dtype)
        else:
            assert df[c.name].dtype.kind == kind, (c.name, df[c.name].dtype)


def test_failed_row_and_result_row_come_from_one_declaration():
    from sphconv.results.schema import RESULT_COLUMNS, failed_row, result_row

    row = failed_row(41, 0.1, 2, "RuntimeError: x")
    assert tuple(row) == RESULT_COLUMNS
    assert row["status"] == "failed" and row["n_particles"] == 41 and row["threads"] == 2
    assert np.isnan(row["rmse"]) and row["n_singular"] == 0 and row["fallback"] == ""
    assert tuple(result_row(**row)) == RESULT_COLUMNS
    with pytest.raises(ValueError, match="missing"):
        result_row(**{k: v for k, v in row.items() if k != "rmse"})
    with pytest.raises(ValueError, match="unknown"):
        result_row(**row, rmse_typo=1.0)


def test_code_version_hashes_every_computing_source_file_in_every_subfolder(tmp_path):
    from sphconv.run.study import COMPUTING_SOURCES, code_version, source_hash

    assert code_version() == source_hash(Path(sphconv.__file__).resolve().parent,
                                         COMPUTING_SOURCES)
    (tmp_path / "pkg").mkdir()
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "pkg" / "b.py").write_text("y = 2\n")
    before = source_hash(tmp_path)
    (tmp_path / "pkg" / "b.py").write_text("y = 3\n")      # a change in a subpackage
    changed = source_hash(tmp_path)
    (tmp_path / "pkg" / "b.py").rename(tmp_path / "b.py")  # a module moved
    moved = source_hash(tmp_path)
    (tmp_path / "notes.txt").write_text("not source")      # not a .py file
    assert len({before, changed, moved}) == 3 and source_hash(tmp_path) == moved


def test_a_run_into_a_schema_1_folder_rewrites_it(tmp_path):
    out = tmp_path / "v1"
    out.mkdir()
    for name in ("manifest.json", "cases.parquet"):
        (out / name).write_bytes((Path("tests/data/results_v1") / name).read_bytes())
    assert json.loads((out / "manifest.json").read_text())["format_version"] == 1
    res = _run("run", SMOKE, "--out", str(out))
    assert res.exit_code == 0, res.output
    assert "schema version 1" in res.output and "computes every case again" in res.output
    assert json.loads((out / "manifest.json").read_text())["schema_version"] == SCHEMA_VERSION
    df = pd.read_parquet(out / "cases.parquet")
    assert "layout_params" in df.columns and "jitter" not in df.columns
    assert set(df["scene"]) == {"quadratic", "cubic"}  # the smoke study's, nothing else


def test_tables_of_a_newer_schema_are_refused(tmp_path):
    from sphconv.errors import UserError
    from sphconv.results.store import read_cases

    out = tmp_path / "new"
    out.mkdir()
    (out / "manifest.json").write_text(json.dumps({"schema_version": 99}))
    res = CliRunner().invoke(main, ["run", SMOKE, "--out", str(out)])
    assert res.exit_code == 2 and "incompatible sphconv format (99" in res.output
    pd.DataFrame({"scene": ["s"], "layout": ["nodes"]}).to_parquet(out / "cases.parquet")
    with pytest.raises(UserError, match="schema version 99"):
        read_cases(out)


def test_particles_filter_takes_layout_parameters():
    from sphconv.run.options import matches, parse_particles_filter

    rows, _ = expand(load_study("configs/stress.toml"))
    conds = parse_particles_filter("layout=jittered,jitter=0.25,method=rk2")
    hit = {case for _, case in rows if matches(case, conds)}
    assert hit and all(c.layout_kwargs["jitter"] == 0.25 and c.method == "rk2" for c in hit)
    with pytest.raises(UserError, match="did you mean 'jitter'"):
        parse_particles_filter("jiter=0.25")


def test_series_keys_are_every_case_column_but_resolution_seed_and_function_parts():
    # SERIES_KEYS is written out (its order orders the points tables); a case column
    # added to the schema must join it, or series would silently merge across it.
    from sphconv.results.schema import CASE_COLUMNS, SERIES_KEYS

    left_out = {"dx", "seed", "function_name", "function_params"}
    assert set(SERIES_KEYS) == {"scene", *CASE_COLUMNS} - left_out
    assert len(SERIES_KEYS) == len(set(SERIES_KEYS))
