"""``python -m sphconv``, ``--json`` on list / info / check, and claims.csv.

The check runs on a small synthetic results folder (a cases table with known RMSEs and
a manifest with two claims, one of which fails); nothing runs the engine.
"""
import csv
import errno
import json
import math
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from faults import WriteFaults, assert_no_traceback, leftovers

from sphconv.cli.common import json_value
from sphconv.cli.main import CLAIM_COLUMNS, main

DX = 0.1 * 0.5 ** np.arange(4)


def _rows(method, values):
    return [{"scene": "s", "function": "power(p=2)", "function_name": "power", "method": method,
             "kernel": "cubic_spline", "kappa": 2.0, "eta": 1.0, "layout": "nodes",
             "jitter": 0.0, "ratio": math.nan, "volumes": "dx", "a": 0.0, "b": 2.0,
             "cond_limit": 1e12, "singular": "nan", "seed": 0, "dx": float(d),
             "n_particles": int(round(2 / d)) + 1, "h": float(d), "rmse": v,
             "rmse_finite": v, "rmse_interior": v, "max_error": 2 * v, "l1": v / 2,
             "roundoff_floor": 1e-15 / d, "status": "ok", "n_singular": 0, "message": "",
             "time_s": 1e-6 / d} for d, v in zip(DX, values)]


def _folder(path, claims):
    """A results folder: kgc with RMSE = dx^2 (slope 2) and rk2 at twice its round-off
    floor (exact), and a manifest holding ``claims`` for scene "s"."""
    rows = _rows("kgc", DX ** 2) + _rows("rk2", 2e-15 / DX)
    pd.DataFrame(rows).to_parquet(path / "cases.parquet", index=False)
    manifest = {"study": "synthetic", "scenes": [{"name": "s", "expect": claims}]}
    (path / "manifest.json").write_text(json.dumps(manifest))
    return path


PASSING = {"kind": "exact", "claim": "W2 is exact", "select": {"method": "rk2"}, "id": "w2"}
FAILING = {"kind": "exact", "claim": "kgc is exact", "select": {"method": "kgc"},
           "id": "kgc-exact", "status": "partial", "note": "it is not, | and \"quoted\""}


def _invoke(*args):
    """Run the CLI; stdout and stderr apart (click >= 8.2 keeps them apart)."""
    return CliRunner().invoke(main, [str(a) for a in args])


def _json_stdout(result):
    """The stdout of ``result`` parsed as one strict JSON document (NaN refused)."""
    def refuse(name):
        raise AssertionError(f"non-finite number {name} in the JSON")
    return json.loads(result.stdout, parse_constant=refuse)


# ------------------------------------------------------------------ python -m sphconv


def test_python_dash_m_runs_the_cli():
    env = {**os.environ, "PYTHONPATH": os.getcwd()}  # this checkout's sphconv
    help_ = subprocess.run([sys.executable, "-m", "sphconv", "--help"], capture_output=True,
                           text=True, timeout=60, env=env)
    assert help_.returncode == 0, help_.stderr
    assert help_.stdout.startswith("Usage: sphconv ")  # prog_name, not "python -m sphconv"
    assert "check" in help_.stdout and "run" in help_.stdout
    listed = subprocess.run([sys.executable, "-m", "sphconv", "list", "--json"],
                            capture_output=True, text=True, timeout=60, env=env)
    assert listed.returncode == 0, listed.stderr
    assert "kgc" in {m["name"] for m in json.loads(listed.stdout)["methods"]}


# ------------------------------------------------------------------ list and info


def test_list_json_has_every_registry_with_its_fields():
    from sphconv.kernels import KERNELS
    from sphconv.methods import METHODS

    r = _invoke("list", "--json")
    assert r.exit_code == 0, r.output
    doc = _json_stdout(r)
    assert list(doc) == ["methods", "kernels", "functions", "layouts"]
    from sphconv.plugin.discover import entry_point_names

    # the built-in methods, then the installed plugins (make install adds examples/cspm)
    assert [m["name"] for m in doc["methods"]] == [*METHODS, *entry_point_names()]
    assert [k["name"] for k in doc["kernels"]] == list(KERNELS)
    by_name = {m["name"]: m for m in doc["methods"]}
    assert by_name["sph"]["degree"] is None  # the text's "none"
    assert by_name["kgc"]["degree"] == METHODS["kgc"].degree
    assert set(by_name["kgc"]) == {"name", "equation", "degree", "min_neighbours", "form",
                                   "dims", "engine", "description"}
    assert all(set(f) == {"name", "dims", "formula", "params"} for f in doc["functions"])
    assert all(set(lay) == {"name", "dims", "params"} for lay in doc["layouts"])
    assert {"nodes"} <= {lay["name"] for lay in doc["layouts"]}


def test_list_text_still_shows_every_method():
    r = _invoke("list")
    assert r.exit_code == 0
    assert r.stdout.startswith("methods (")
    for m in _json_stdout(_invoke("list", "--json"))["methods"]:
        assert f"  {m['name']} " in r.stdout


def test_info_json_is_the_machine_info_dict():
    from sphconv.results.machine import machine_info

    r = _invoke("info", "--json")
    assert r.exit_code == 0, r.output
    doc = _json_stdout(r)
    assert list(doc) == list(machine_info())
    assert doc["cores"] == machine_info()["cores"]


def test_non_finite_numbers_become_null():
    doc = {"a": math.nan, "b": [math.inf, -math.inf, np.float64(1.5)], "c": np.int64(3),
           "d": np.bool_(True), "e": (1, "x")}
    assert json_value(doc) == {"a": None, "b": [None, None, 1.5], "c": 3, "d": True,
                                "e": [1, "x"]}


# ------------------------------------------------------------------ check


def test_check_json_rows_summary_and_exit_code(tmp_path):
    root = _folder(tmp_path, [PASSING, FAILING])
    r = _invoke("check", root, "--json")
    assert r.exit_code == 1, r.output  # a claim fails: as without --json
    doc = _json_stdout(r)
    assert [c["id"] for c in doc["claims"]] == ["w2", "kgc-exact"]
    assert [c["verdict"] for c in doc["claims"]] == ["pass", "fail"]
    assert all(list(c) == list(CLAIM_COLUMNS) for c in doc["claims"])
    assert doc["summary"] == {"n_claims": 2, "n_pass": 1, "n_fail": 1,
                              "status": {"reproduced": 1, "partial": 1, "not_reproduced": 0}}
    assert _invoke("check", root).exit_code == 1


def test_check_json_exit_0_when_every_claim_passes(tmp_path):
    r = _invoke("check", _folder(tmp_path, [PASSING, FAILING]), "--json",
                "--exclude", "kgc-exact")
    assert r.exit_code == 0, r.output
    assert [c["id"] for c in _json_stdout(r)["claims"]] == ["w2"]


def test_claims_csv_equals_the_json_rows(tmp_path):
    root = _folder(tmp_path, [PASSING, FAILING])
    doc = _json_stdout(_invoke("check", root, "--json"))
    with open(root / "claims.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert rows == [{k: str(v) for k, v in c.items()} for c in doc["claims"]]
    assert not list(root.glob(".claims.csv.tmp-*"))  # written through a renamed temp file


def test_check_without_claims_writes_a_header_only_csv(tmp_path):
    root = _folder(tmp_path, [])
    r = _invoke("check", root, "--json")
    assert r.exit_code == 0, r.output
    assert _json_stdout(r)["summary"]["n_claims"] == 0
    assert (root / "claims.csv").read_text().strip() == ",".join(CLAIM_COLUMNS)


@pytest.mark.parametrize("code", [errno.EROFS, errno.EACCES])
def test_an_unwritable_results_folder_is_a_write_error(tmp_path, code):
    """A read-only folder, injected (the tests run as root, whom permission bits do not
    stop; see tests/faults.py): claims.csv, a by-product, is a warning naming the cause
    and the check exits by its verdicts; --report, asked for, is exit 3; no claims.csv
    nor temporary file left."""
    root = _folder(tmp_path, [PASSING])
    with WriteFaults(root).fail(0, code, sticky=True) as faults:
        r = _invoke("check", root, "--json")
    assert faults.events and "claims.csv" in faults.events[0][1]
    assert_no_traceback(r)
    assert r.exit_code == 0, r.output
    assert f"cannot write {root / 'claims.csv'}: {os.strerror(code)}" in r.stderr
    assert _json_stdout(r)["summary"]["n_pass"] == 1
    with WriteFaults(root).fail(0, code, sticky=True):
        r = _invoke("check", root, "--json", "--report", root / "report.md")
    assert r.exit_code == 3, r.output  # sphconv.results.fileio.EXIT_WRITE
    assert f"cannot write {root / 'report.md'}: {os.strerror(code)}" in r.stderr
    assert not (root / "claims.csv").exists() and leftovers(root) == []


def test_a_missing_report_folder_still_exits_2_after_claims_csv(tmp_path):
    root = _folder(tmp_path, [PASSING])
    r = _invoke("check", root, "--report", tmp_path / "nowhere" / "report.md")
    assert r.exit_code == 2 and "does not exist" in r.stderr, r.output
    assert (root / "claims.csv").is_file()
