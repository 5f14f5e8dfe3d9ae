"""``sphconv compare`` and ``sphconv merge`` on real results folders.

Two tiny studies of one name ("tiny": 1D, the quadratic, eta = 2, three dx of 21 to 81
particles) are run once per module: A with the methods sph and rk2, B with rk2 and
kgc (the same study split over two "machines", rk2 in both), and A2, a rerun of A.
Every other folder is a copy of one of them with its table edited in a controlled way
(:func:`_edit`: the manifest's row count and identity kept consistent, so the folder
reads as a run's).  The study's two claims need both halves: "W2 is exact" (rk2) and
"KGC's RMSE is below SPH's" (kgc and sph), so ``check`` fails on A alone and passes
only on a merge that holds B's rows.
"""
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from faults import assert_no_traceback

from sphconv.cli.main import main
from sphconv.results.compare import DEFAULT_RTOL, differs
from sphconv.results.store import tables_sha

STUDY = """\
[study]
name = "tiny"
[defaults]
domain = [0.0, 2.0]
layout = "nodes"
kernel = "cubic_spline"
timing = { budget_s = 0.01, min_repeats = 2, max_repeats = 3 }
[[scenes]]
name = "quad"
title = "Gradient of (x - 1)^2"
functions = [{ name = "power", p = 2 }]
methods = METHODS
eta = [2.0]
dx = [0.1, 0.05, 0.025]
[[scenes.expect]]
id = "w2-exact"
kind = "exact"
claim = "W2 is exact on the quadratic"
select = { method = "rk2" }
[[scenes.expect]]
id = "kgc-beats-sph"
kind = "compare"
claim = "KGC's RMSE is below SPH's"
a = { method = "kgc" }
b = { method = "sph" }
quantity = "rmse"
relation = "less"
"""


def _cli(*args):
    res = CliRunner().invoke(main, [str(a) for a in args])
    assert_no_traceback(res)
    return res


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{"A": sph + rk2, "A2": A again, "B": rk2 + kgc (with kgc's per-particle files),
    "dir": a scratch folder, and "<name>_config" the study files}."""
    root = tmp_path_factory.mktemp("compare-merge")
    out = {"dir": root}
    for name, methods in (("A", '["sph", "rk2"]'), ("A2", '["sph", "rk2"]'),
                          ("B", '["rk2", "kgc"]')):
        cfg = root / f"{name}.toml"
        cfg.write_text(STUDY.replace("METHODS", methods))
        extra = ["--particles", "method=kgc"] if name == "B" else []
        res = _cli("run", cfg, "--out", root / name, "-q", "--budget", "0", *extra)
        assert res.exit_code == 0, res.output
        out[name], out[f"{name}_config"] = root / name, cfg
    return out


def _edit(src: Path, dst: Path, change, manifest_change=None) -> Path:
    """A copy of the results folder ``src`` at ``dst`` whose cases table is
    ``change(df)`` (edited in place or returned), with the manifest's n_rows and
    tables_sha of the new table (and ``manifest_change(manifest)`` applied)."""
    shutil.copytree(src, dst)
    df = pd.read_parquet(dst / "cases.parquet")
    edited = change(df) if change is not None else None
    df = edited if edited is not None else df
    df.to_parquet(dst / "cases.parquet", index=False)
    df.to_csv(dst / "cases.csv", index=False)
    m = json.loads((dst / "manifest.json").read_text())
    m.update(n_rows=len(df), tables_sha=tables_sha(df))
    if manifest_change is not None:
        manifest_change(m)
    (dst / "manifest.json").write_text(json.dumps(m))
    return dst


def _row(df, method, dx):
    """The index of the row of ``method`` at ``dx`` (exactly one)."""
    idx = df.index[(df["method"] == method) & np.isclose(df["dx"], dx)]
    assert len(idx) == 1
    return idx[0]


def _json(*args):
    res = _cli(*args, "--json")
    return res.exit_code, json.loads(res.stdout)


# ---------------------------------------------------------------------- the rule


def test_differs_rule():
    """NaN equals NaN only, inf only itself; the tolerance is max(atol, rtol |x|, floor)."""
    nan, inf = math.nan, math.inf
    got = differs([nan, nan, 1.0, inf, inf, 1.0, 1.0, 1e-15, 1e-15],
                  [nan, 1.0, nan, inf, -inf, 1 + 1e-12, 1 + 1e-6, 3e-15, 3e-15],
                  floor=[0, 0, 0, 0, 0, 0, 0, 0, 1e-13])
    assert got.tolist() == [False, True, True, False, True, False, True, True, False]
    assert not differs(0.0, 1e-16, atol=1e-15) and differs(0.0, 1e-14, atol=1e-15)
    assert DEFAULT_RTOL == 1e-9  # the README and the help state it


# ---------------------------------------------------------------------- compare

slow = pytest.mark.slow  # every test below reads the folders of the module's study runs


@slow
def test_rerun_is_unchanged(runs):
    """A rerun of the same study matches every case and changes nothing: exit 0."""
    code, doc = _json("compare", runs["A"], runs["A2"])
    assert code == 0, doc
    assert doc["summary"]["n_matched"] == 6 and not doc["summary"]["any_change"]
    assert doc["changed"] == [] and doc["only_a"] == [] and doc["only_b"] == []
    res = _cli("compare", runs["A"], runs["A2"])
    assert res.exit_code == 0 and "6 cases matched" in res.stdout
    assert "no change beyond tolerance" in res.stdout


@slow
def test_perturbed_rows_are_named_worst_first(runs):
    """A status change, then an rmse moved by 1e-6; an rmse moved by 1e-12 is noise."""
    rows = {}

    def change(df):
        rows["sph"], rows["tiny"] = _row(df, "sph", 0.1), _row(df, "sph", 0.05)
        rows["status"] = _row(df, "sph", 0.025)
        df.loc[rows["sph"], "rmse"] *= 1 + 1e-6
        df.loc[rows["tiny"], "rmse"] *= 1 + 1e-12   # within rtol 1e-9
        df.loc[rows["status"], ["status", "n_singular"]] = ["singular", 3]

    p = _edit(runs["A2"], runs["dir"] / "perturbed", change)
    code, doc = _json("compare", runs["A"], p)
    assert code == 1
    changed = [(c["case"]["method"], c["case"]["dx"], [x["column"] for x in c["changes"]])
               for c in doc["changed"]]
    assert changed == [("sph", 0.025, ["status", "n_singular"]), ("sph", 0.1, ["rmse"])]
    rmse = doc["changed"][1]["changes"][0]
    assert rmse["kind"] == "error" and rmse["rel"] == pytest.approx(1e-6, rel=1e-3)
    text = _cli("compare", runs["A"], p)
    assert text.exit_code == 1
    assert "status ok -> singular" in text.stdout and "rmse" in text.stdout
    assert text.stdout.index("singular") < text.stdout.index("rmse 1")
    loose = _cli("compare", runs["A"], p, "--rtol", "1e-5", "--json")
    assert [c["case"]["dx"] for c in json.loads(loose.stdout)["changed"]] == [0.025]


@slow
def test_nan_against_number_and_roundoff_floor(runs):
    """NaN against a number is a change; rk2's round-off-level rmse doubled is not,
    unless --no-roundoff-floor."""
    def change(df):
        df.loc[_row(df, "sph", 0.1), "l1"] = math.nan
        df.loc[df["method"] == "rk2", "rmse"] *= 2.0  # ~1e-15, its floor ~1e-13

    p = _edit(runs["A2"], runs["dir"] / "nan", change)
    code, doc = _json("compare", runs["A"], p)
    assert code == 1
    assert [(c["case"]["method"], c["changes"][0]["column"]) for c in doc["changed"]] == \
        [("sph", "l1")]
    assert doc["changed"][0]["changes"][0]["b"] is None  # NaN as JSON null
    code, doc = _json("compare", runs["A"], p, "--no-roundoff-floor")
    assert sorted(c["case"]["method"] for c in doc["changed"]) == ["rk2"] * 3 + ["sph"]


@slow
def test_roundoff_and_ok_are_one_outcome_when_the_errors_agree(runs):
    """rk2 at round-off relabelled "ok" is no change (the label is a threshold on the
    error, which noise can cross); "singular" is, and so is "ok" with a moved error."""
    def relabel(status, factor):
        def change(df):
            i = _row(df, "rk2", 0.1)
            assert df.loc[i, "status"] == "roundoff"
            df.loc[i, "status"] = status
            df.loc[i, "rmse"] *= factor
        return change

    same = _edit(runs["A2"], runs["dir"] / "relabelled", relabel("ok", 1.0))
    assert _cli("compare", runs["A"], same).exit_code == 0
    for name, status, factor in (("singular", "singular", 1.0), ("moved", "ok", 1e3)):
        p = _edit(runs["A2"], runs["dir"] / name, relabel(status, factor))
        code, doc = _json("compare", runs["A"], p)
        assert code == 1 and doc["changed"][0]["changes"][0]["column"] == "status", name


@slow
def test_matched_by_case_not_by_case_id(runs):
    """Another code version (new case_id and code_version) still matches every case."""
    def change(df):
        df["case_id"] = [f"other{i:015d}" for i in range(len(df))]
        df["code_version"] = "0123456789abcdef"

    p = _edit(runs["A2"], runs["dir"] / "other-code", change)
    code, doc = _json("compare", runs["A"], p)
    assert code == 0 and doc["summary"]["n_matched"] == 6
    assert doc["changed"] == [] and doc["only_a"] == [] and doc["only_b"] == []


@slow
def test_older_schema_is_upgraded_and_its_unrecorded_columns_skipped(runs):
    """A folder of schema 3 (no 2D columns: read_cases fills rmse_face with NaN; the
    1D domain in columns a and b) against the same results in the current schema: no
    change, and the report names what it skipped."""
    from sphconv.results.schema import _V3_NEW, axis0

    def schema3(df):
        ends = [axis0(t) for t in df["box"]]
        df = df.drop(columns=list(_V3_NEW))
        df.insert(df.columns.get_loc("seed") + 1, "a", [a for a, _ in ends])
        df.insert(df.columns.get_loc("a") + 1, "b", [b for _, b in ends])
        return df

    old = _edit(runs["A"], runs["dir"] / "schema3", schema3,
                lambda m: m.update(schema_version=3))
    code, doc = _json("compare", old, runs["A"])
    assert code == 0 and doc["summary"]["n_matched"] == 6, doc
    assert doc["not_compared"] == ["rmse_face", "rmse_edge_corner"]
    res = _cli("compare", old, runs["A"])
    assert "not compared (an older schema did not record them): rmse_face" in res.stdout


@slow
def test_cases_of_one_folder_only(runs):
    """A (sph, rk2) against B (rk2, kgc): rk2 matched, sph only in A, kgc only in B;
    a change only with --strict."""
    code, doc = _json("compare", runs["A"], runs["B"])
    assert code == 0
    assert doc["summary"]["n_matched"] == 3
    assert {c["method"] for c in doc["only_a"]} == {"sph"} and len(doc["only_a"]) == 3
    assert {c["method"] for c in doc["only_b"]} == {"kgc"} and len(doc["only_b"]) == 3
    res = _cli("compare", runs["A"], runs["B"], "--strict")
    assert res.exit_code == 1 and "only in A (3)" in res.stdout


@slow
def test_time_ratio(runs):
    """Ten times slower in B is a change with --time-ratio only; ten times faster is
    reported, not a change."""
    def slower(df):
        i = _row(df, "sph", 0.1)
        df.loc[i, ["time_s", "time_min_s", "time_max_s"]] *= 10.0

    def faster(df):
        i = _row(df, "sph", 0.1)
        df.loc[i, ["time_s", "time_min_s", "time_max_s"]] /= 10.0

    s = _edit(runs["A"], runs["dir"] / "slower", slower)
    f = _edit(runs["A"], runs["dir"] / "faster", faster)
    assert _cli("compare", runs["A"], s).exit_code == 0  # timing is off by default
    code, doc = _json("compare", runs["A"], s, "--time-ratio", "5")
    assert code == 1 and [c["case"]["dx"] for c in doc["slower"]] == [0.1]
    assert doc["slower"][0]["changes"][0]["rel"] == pytest.approx(10.0)
    code, doc = _json("compare", runs["A"], f, "--time-ratio", "5")
    assert code == 0 and len(doc["faster"]) == 1 and doc["slower"] == []
    bad = _cli("compare", runs["A"], s, "--time-ratio", "0.5")  # a ratio is above 1
    assert bad.exit_code == 2 and "--time-ratio" in bad.output


@slow
def test_text_report_is_capped(runs):
    """Every max_error x1.5: sph's three change (rk2's are below their round-off
    floor), and with --no-roundoff-floor all six; --limit 2 prints two, counts the rest."""
    p = _edit(runs["A"], runs["dir"] / "all-moved",
              lambda df: df.assign(max_error=df["max_error"] * 1.5))
    res = _cli("compare", runs["A"], p, "--limit", "2")
    assert res.exit_code == 1
    assert "changed beyond tolerance, worst first (3)" in res.stdout
    assert "... and 1 more" in res.stdout and "rk2" not in res.stdout
    res = _cli("compare", runs["A"], p, "--limit", "2", "--no-roundoff-floor")
    assert "changed beyond tolerance, worst first (6)" in res.stdout
    assert "... and 4 more" in res.stdout
    assert len([ln for ln in res.stdout.splitlines() if "max_error 0" in ln or
                "max_error " in ln]) == 2


@slow
def test_compare_bad_input(runs, tmp_path):
    """Exit 2 with a message naming the problem: missing folder, not a results folder,
    a damaged manifest, a schema this code cannot read, nothing in common."""
    cases = {"missing": tmp_path / "nope", "empty": tmp_path}
    damaged = shutil.copytree(runs["A"], tmp_path / "damaged")
    (damaged / "manifest.json").write_text("{torn")
    future = _edit(runs["A"], tmp_path / "future", None,
                   lambda m: m.update(schema_version=99))
    other = _edit(runs["A"], tmp_path / "other",
                  lambda df: df.assign(scene="cubic"),
                  lambda m: m["scenes"][0].update(name="cubic"))
    cases.update(damaged=damaged, future=future, other=other)
    words = {"missing": "does not exist", "empty": "not a results folder",
             "damaged": "not valid JSON", "future": "99", "other": "no case of"}
    for name, folder in cases.items():
        res = _cli("compare", runs["A"], folder)
        assert res.exit_code == 2, (name, res.output)
        assert words[name] in res.output, (name, res.output)


# ---------------------------------------------------------------------- merge


@slow
def test_merge_two_machines_keeps_provenance(runs):
    """A (host vm) and B (faked host "hostB"): the union of their rows, rk2 from A,
    each row's source and host, every source manifest; plot, check, run work on it."""
    def on_b(df):
        df["host"] = "hostB"

    b = _edit(runs["B"], runs["dir"] / "B-hostB", on_b, lambda m: m.update(host="hostB"))
    out = runs["dir"] / "merged"
    res = _cli("merge", out, runs["A"], b)
    assert res.exit_code == 0, res.output
    assert "9 cases (6 from" in res.stdout and "3 duplicate(s) dropped" in res.stdout
    df = pd.read_parquet(out / "cases.parquet")
    src = dict(zip(df["method"], df["source"]))
    assert src == {"sph": str(runs["A"]), "rk2": str(runs["A"]), "kgc": str(b)}
    assert set(df.loc[df["method"] == "kgc", "host"]) == {"hostB"}
    assert "hostB" not in set(df.loc[df["method"] != "kgc", "host"])
    m = json.loads((out / "manifest.json").read_text())
    assert [s["path"] for s in m["merged"]["sources"]] == [str(runs["A"]), str(b)]
    assert m["merged"]["sources"][1]["manifest"]["host"] == "hostB"
    assert m["merged"]["duplicates"] == 3 and "hostB" in m["hosts"]
    kgc_ids = set(df.loc[df["method"] == "kgc", "case_id"])
    assert {p.stem for p in (out / "particles").iterdir()} == kgc_ids  # B's, copied
    # the claims need both halves: A alone fails one, the merge passes both
    assert _cli("check", runs["A"]).exit_code == 1
    check = _cli("check", out)
    assert check.exit_code == 0, check.output
    assert "2 claims: 2 pass" in check.stdout
    assert _cli("matrix", out).exit_code == 0 and (out / "stability.md").is_file()
    plot = _cli("plot", out, "--format", "png")
    assert plot.exit_code == 0 and (out / "figures" / "quad_rmse_dx.png").is_file()
    # a merge changes no value: A's cases compare equal, B's kgc rows are only in OUT
    code, doc = _json("compare", runs["A"], out)
    assert code == 0 and doc["summary"]["n_only_b"] == 3
    # its cache: a run of B's study into it computes nothing
    run = _cli("run", runs["B_config"], "--out", out)
    assert run.exit_code == 0 and "0 computed, 6 from cache" in run.stdout


@slow
def test_merge_refuses_disagreeing_duplicates(runs):
    """The same case with an rmse 1% apart: refused (nothing written), or with
    --on-conflict first the first source's row kept and the conflict recorded."""
    key = {}

    def change(df):
        key["i"] = _row(df, "sph", 0.05)
        df.loc[key["i"], "rmse"] *= 1.01

    p = _edit(runs["A2"], runs["dir"] / "disagree", change)
    out = runs["dir"] / "m-conflict"
    res = _cli("merge", out, runs["A"], p)
    assert res.exit_code == 2 and "1 case(s) disagree" in res.output
    assert "sph power(p=2) eta=2 dx=0.05" in res.output and "(rmse)" in res.output
    assert not out.exists()
    res = _cli("merge", out, runs["A"], p, "--on-conflict", "first")
    assert res.exit_code == 0 and "disagreed" in res.output
    got = pd.read_parquet(out / "cases.parquet")
    a = pd.read_parquet(runs["A"] / "cases.parquet")
    i = _row(got, "sph", 0.05)
    assert got.loc[i, "rmse"] == a.loc[_row(a, "sph", 0.05), "rmse"]
    conflicts = json.loads((out / "manifest.json").read_text())["merged"]["conflicts"]
    assert [c["columns"] for c in conflicts] == [["rmse"]]


def test_a_finished_row_replaces_a_failed_one_and_force_keeps_other_cached_work(runs):
    """The same case failed on one machine and finished on another: the merge keeps the
    finished row whichever source comes first, and calls it no conflict; a --force merge
    into a used folder keeps that folder's cache lines of other cases."""
    def fail_one(df):
        i = _row(df, "sph", 0.05)
        df.loc[i, "status"] = "failed"
        df.loc[i, "rmse"] = float("nan")

    failed = _edit(runs["A2"], runs["dir"] / "failed-one", fail_one)
    a = pd.read_parquet(runs["A"] / "cases.parquet")
    want = a.loc[_row(a, "sph", 0.05), "rmse"]
    for order in ((failed, runs["A"]), (runs["A"], failed)):
        out = runs["dir"] / f"m-failed-{order[0].name}"
        res = _cli("merge", out, *order)
        assert res.exit_code == 0, res.output
        got = pd.read_parquet(out / "cases.parquet")
        row = got.loc[_row(got, "sph", 0.05)]
        assert row["status"] != "failed" and row["rmse"] == want
        assert json.loads((out / "manifest.json").read_text())["merged"]["conflicts"] == []
    used = runs["dir"] / "m-failed-failed-one"
    extra = '{"key": "not-a-merged-case", "row": {}, "sha": ""}\n'
    with open(used / "cache" / "cases.jsonl", "a") as fh:
        fh.write(extra)
    res = _cli("merge", used, runs["A"], runs["B"], "--force")
    assert res.exit_code == 0, res.output
    assert extra in (used / "cache" / "cases.jsonl").read_text()


def test_a_failed_merge_never_replaces_finished_cached_work(runs):
    """--force into a folder whose cache finished a case that every source failed: the
    cache's last line for that case (the one a run reads) stays the finished one."""
    def fail_one(df):
        i = _row(df, "sph", 0.05)
        df.loc[i, "status"] = "failed"
        df.loc[i, "rmse"] = float("nan")

    failed = [_edit(runs[src], runs["dir"] / f"failed-{src}", fail_one) for src in ("A", "A2")]
    out = runs["dir"] / "m-keep-finished"
    assert _cli("merge", out, runs["A"], runs["A2"]).exit_code == 0
    case = pd.read_parquet(runs["A"] / "cases.parquet")
    key = case.loc[_row(case, "sph", 0.05), "case_id"]
    res = _cli("merge", out, *failed, "--force")
    assert res.exit_code == 0, res.output
    lines = [json.loads(x) for x in (out / "cache" / "cases.jsonl").read_text().splitlines()]
    last = [rec for rec in lines if rec["key"] == key][-1]
    assert last["row"]["status"] != "failed"


@slow
def test_merge_guards(runs, tmp_path):
    """A non-empty OUT needs --force (and keeps its other files), OUT is never a
    source, a source given twice or of another study is refused."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    res = _cli("merge", out, runs["A"], runs["B"])
    assert res.exit_code == 2 and "not empty" in res.output
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert _cli("merge", out, runs["A"], runs["B"], "--force").exit_code == 0
    assert (out / "notes.txt").read_text() == "mine" and (out / "cases.parquet").is_file()
    res = _cli("merge", runs["A"], runs["A"], runs["B"], "--force")
    assert res.exit_code == 2 and "one of the sources" in res.output
    res = _cli("merge", tmp_path / "o2", runs["A"], runs["A"])
    assert res.exit_code == 2 and "given twice" in res.output
    other = _edit(runs["B"], tmp_path / "other-study", None,
                  lambda m: m.update(study="other"))
    res = _cli("merge", tmp_path / "o3", runs["A"], other)
    assert res.exit_code == 2 and "different studies" in res.output
    res = _cli("merge", tmp_path / "o3", runs["A"], other, "--allow-different-studies")
    assert res.exit_code == 0
    assert json.loads((tmp_path / "o3" / "manifest.json").read_text())["study"] == "tiny+other"
    res = _cli("merge", tmp_path / "o4", runs["A"], tmp_path / "nope")
    assert res.exit_code == 2 and "does not exist" in res.output
    res = _cli("merge", "", runs["A"], runs["B"], "--force")  # "" would be the cwd
    assert res.exit_code == 2 and "empty" in res.output
    assert _cli("compare", runs["A"], " ").exit_code == 2
