"""The cache key holds what computes a row, and nothing else (issue 22, item 4).

``sphconv.run.study.code_version`` hashes :data:`~sphconv.run.study.COMPUTING_SOURCES`.
Here: the list covers every sphconv module a case's evaluation loads (or that module is
in ``NOT_COMPUTING``, with a reason); in a copy of the package, editing the CLI and the
plots keeps every cached case, and editing a method recomputes them all.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import sphconv
from sphconv.run.study import COMPUTING_SOURCES, NOT_COMPUTING, code_version, source_hash

PACKAGE = Path(sphconv.__file__).resolve().parent

# A 1D and a 2D scene, so both engines (line and cells) and their modules are loaded.
PROBE_STUDY = """
[study]
name = "probe"
[defaults]
timing = { budget_s = 0.0, min_repeats = 1, max_repeats = 1 }
[[scenes]]
name = "line"
functions = [{ name = "power", p = 2 }]
methods = ["sph", "kgc", "rk1", "rk2"]
eta = [2.0]
dx = [0.1]
[[scenes]]
name = "plane"
dim = 2
domain = [[0.0, 1.0], [0.0, 1.0]]
functions = [{ name = "mono", terms = [[1.0, 2, 0], [1.0, 0, 2]], center = 0.5 }]
methods = ["sph", "kgc", "rk1"]
eta = [2.0]
dx = [0.25]
"""

PROBE = """
import json, sys
from sphconv.config.load import parse_study
from sphconv.run.study import compute_group, expand, group_cases
_, unique = expand(parse_study(sys.stdin.read()))
rows = [r for g in group_cases(list(unique)) for _, r, _ in compute_group(g, unique, 1)]
print(json.dumps({"statuses": sorted({r["status"] for r in rows}), "n": len(rows),
                  "files": sorted(m.__file__ for n, m in list(sys.modules.items())
                                  if n.split(".")[0] == "sphconv")}))
"""


def _covered(rel: str, table) -> bool:
    """Whether package-relative file ``rel`` is one of ``table``'s paths or below one."""
    return any(rel == p or rel.startswith(p.rstrip("/") + "/") for p in table)


def test_the_hashed_sources_exist_and_are_disjoint_from_the_unhashed():
    for rel in (*COMPUTING_SOURCES, *NOT_COMPUTING):
        assert (PACKAGE / rel).exists(), rel
    for rel in NOT_COMPUTING:
        assert not _covered(rel, COMPUTING_SOURCES), rel
    for rel in COMPUTING_SOURCES:
        assert not _covered(rel, NOT_COMPUTING), rel
    for table in (COMPUTING_SOURCES, NOT_COMPUTING):
        assert all(isinstance(why, str) and len(why) > 10 for why in table.values())
    # never the readers and writers around the computation
    for rel in ("cli/main.py", "plots/draw.py", "claims/kinds.py", "analysis/slopes.py",
                "run/runner.py", "results/store.py"):
        assert not _covered(rel, COMPUTING_SOURCES), rel
    assert code_version() == source_hash(PACKAGE, COMPUTING_SOURCES)


def test_source_hash_follows_only_the_listed_sources(tmp_path):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "pkg" / "b.py").write_text("y = 2\n")
    listed = source_hash(tmp_path, ["pkg"])
    (tmp_path / "a.py").write_text("x = 2\n")               # not listed: same hash
    assert source_hash(tmp_path, ["pkg"]) == listed
    (tmp_path / "pkg" / "b.py").write_text("y = 3\n")       # listed: a new hash
    assert source_hash(tmp_path, ["pkg"]) != listed
    assert source_hash(tmp_path, ["a.py"]) != source_hash(tmp_path, ["pkg"])
    with pytest.raises(ValueError, match="does not exist"):
        source_hash(tmp_path, ["gone.py"])


@pytest.mark.slow
def test_every_module_a_case_evaluation_loads_is_accounted_for():
    out = subprocess.run([sys.executable, "-c", PROBE], input=PROBE_STUDY, text=True,
                         capture_output=True, check=True,
                         env={**os.environ, "PYTHONPATH": str(PACKAGE.parent)}).stdout
    info = json.loads(out.splitlines()[-1])
    assert set(info["statuses"]) <= {"ok", "roundoff"} and info["n"] == 7  # all computed
    rels = [Path(f).resolve().relative_to(PACKAGE).as_posix() for f in info["files"]]
    assert "methods/cells/engine.py" in rels and "methods/line/engine.py" in rels
    unaccounted = [r for r in rels
                   if not _covered(r, COMPUTING_SOURCES) and not _covered(r, NOT_COMPUTING)]
    assert unaccounted == [], ("modules loaded while computing a row, in neither "
                               "COMPUTING_SOURCES nor NOT_COMPUTING (sphconv.run.study)")


TINY_STUDY = """
[study]
name = "tiny"
[defaults]
timing = { budget_s = 0.0, min_repeats = 1, max_repeats = 1 }
[[scenes]]
name = "q"
functions = [{ name = "power", p = 2 }]
methods = ["sph", "kgc"]
eta = [2.0]
dx = [0.1, 0.05]
"""


def _run(site: Path, cfg: Path, out: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(site)}
    subprocess.run([sys.executable, "-m", "sphconv", "run", str(cfg), "--out", str(out), "-q"],
                   cwd=site, env=env, check=True, capture_output=True, text=True)
    return json.loads((out / "manifest.json").read_text())


def _append(path: Path, text: str) -> None:
    with open(path, "a") as fh:
        fh.write(text)


@pytest.mark.slow
def test_editing_the_cli_or_plots_keeps_the_cache_and_editing_a_method_recomputes(tmp_path):
    site = tmp_path / "site"
    # copy2 keeps the mtimes, so Numba's cache beside the sources stays valid in the copy
    shutil.copytree(PACKAGE, site / "sphconv")
    cfg, out = tmp_path / "tiny.toml", tmp_path / "out"
    cfg.write_text(TINY_STUDY)
    first = _run(site, cfg, out)
    assert first["n_cases"] == 4 and first["n_run"] == 4 and first["n_cached"] == 0

    _append(site / "sphconv" / "cli" / "main.py", "# a docstring fix in the CLI\n")
    _append(site / "sphconv" / "plots" / "draw.py", "# a change of the figures\n")
    again = _run(site, cfg, out)
    assert again["code_version"] == first["code_version"]
    assert again["n_run"] == 0 and again["n_cached"] == 4  # every case from the cache

    _append(site / "sphconv" / "methods" / "line" / "plain.py", "# a method edited\n")
    edited = _run(site, cfg, out)
    assert edited["code_version"] != first["code_version"]
    assert edited["n_run"] == 4 and edited["n_cached"] == 0  # every case computed again
