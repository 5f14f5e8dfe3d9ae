"""Damaged or foreign results folders (issue 12, class 2), as classes of damage.

Every command reads a results folder through one validating reader
(``sphconv.results.store.read_manifest`` and ``read_cases``).  The damages: each file of a
folder cut in half, emptied, garbled, replaced by a folder or removed; every key of the
manifest and of its scenes given each JSON type; a manifest written by another run or
study beside the tables; tables missing a column or holding text in a number column.
Whatever the damage: no traceback; a reader that needs the damaged file exits 2 with
a message naming it and the remedy; ``run`` rebuilds the manifest and tables from an
intact cache (ending with the tables of an uninterrupted run), and refuses, naming
it, only a folder where a file belongs or the other way round.
"""
import json
import shutil

import pandas as pd
import pytest
from faults import TINY, assert_no_traceback, invoke, stable_table, tiny_config

FILES = ("manifest.json", "cases.parquet", "cases.csv", "cache/cases.jsonl")
DAMAGES = {
    "half": lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]),
    "empty": lambda p: p.write_bytes(b""),
    "garbled": lambda p: p.write_bytes(b"\x00\xff{[ not what it was \xfe" * 7),
    "folder": lambda p: (p.unlink(), p.mkdir()),
    "missing": lambda p: p.unlink(),
}
READERS = {"check": lambda r: ["check", r], "matrix": lambda r: ["matrix", r],
           "plot": lambda r: ["plot", r, "--format", "png"]}
#: One value of each JSON type, for the wrongly shaped manifests.
JSON_VALUES = (None, True, 7, "text", [1, "a"], {"k": 1})


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    folder = tmp_path_factory.mktemp("damaged")
    cfg = tiny_config(folder)
    ref = folder / "ref"
    assert invoke("run", cfg, "--out", ref, "-q").exit_code == 0
    return cfg, ref, stable_table(ref)


def _copy(ref, dest):
    shutil.copytree(ref, dest)
    return dest


def _assert_refused_naming(res, path):
    assert_no_traceback(res)
    assert res.exit_code == 2, res.output
    assert str(path) in res.output, res.output
    assert "sphconv run" in res.output or "move it away" in res.output, res.output


@pytest.mark.parametrize("name", FILES)
@pytest.mark.parametrize("damage", DAMAGES)
def test_a_damaged_file_is_refused_by_readers_and_rebuilt_by_run(tiny, tmp_path, name, damage,
                                                                  monkeypatch):
    cfg, ref, table = tiny
    monkeypatch.chdir(tmp_path)
    root = _copy(ref, tmp_path / "r")
    DAMAGES[damage](root / name)
    read = name in ("manifest.json", "cases.parquet")  # cases.csv only without the parquet
    for command, args in READERS.items():
        if command == "plot" and not read:
            continue  # drawing what check and matrix read already: seconds, nothing new
        res = invoke(*args(root))
        if read and (damage != "missing" or (command == "check" and name == "manifest.json")):
            _assert_refused_naming(res, root / name)
        else:  # it does not read that file, or can do without it
            assert_no_traceback(res)
            assert res.exit_code == 0, (command, res.output)
    res = invoke("run", cfg, "--out", root)
    assert_no_traceback(res)
    if damage == "folder":
        _assert_refused_naming(res, root / name)
        return
    assert res.exit_code == 0, res.output
    if name == "manifest.json" and damage != "missing":
        assert "manifest.json" in res.output and "rebuilds it from the cache" in res.output
    pd.testing.assert_frame_equal(stable_table(root), table)
    assert invoke("check", root).exit_code == 0  # and the readers take it again


def test_a_cache_folder_that_is_a_file_is_refused_by_run(tiny, tmp_path):
    cfg, ref, _ = tiny
    root = _copy(ref, tmp_path / "r")
    shutil.rmtree(root / "cache")
    (root / "cache").write_text("not a folder")
    _assert_refused_naming(invoke("run", cfg, "--out", root), root / "cache")
    assert (root / "cache").read_text() == "not a folder"  # sphconv deletes nothing


#: The manifest keys some reader uses (plots, claims, the reader itself); the others
#: are only written (machine, versions, times), so a cheaper command reads them.
READ_KEYS = {"schema_version", "format_version", "scenes", "n_rows", "tables_sha",
             "config_path", "study"}


def _manifest_variants(manifest: dict):
    """(command, description, manifest): one key of the manifest or of its first scene
    set to each JSON value in turn, and the manifest itself replaced by each; `check`
    (which reads the most of it) for the keys readers use, `matrix` for the rest."""
    scene = manifest["scenes"][0]
    for value in JSON_VALUES:
        yield "check", f"manifest = {value!r}", value
        for key in manifest:
            yield ("check" if key in READ_KEYS else "matrix"), f"{key} = {value!r}", \
                {**manifest, key: value}
        for key in [*scene, "expect[0]"]:
            bad = {**scene, "expect": [value]} if key == "expect[0]" else {**scene, key: value}
            yield "check", f"scenes[0].{key} = {value!r}", {**manifest, "scenes": [bad]}


def test_a_wrongly_shaped_manifest_is_never_a_traceback(tiny, tmp_path):
    _, ref, _ = tiny
    root = _copy(ref, tmp_path / "r")
    manifest = json.loads((root / "manifest.json").read_text())
    n = 0
    for command, what, variant in _manifest_variants(manifest):
        (root / "manifest.json").write_text(json.dumps(variant))
        res = invoke(command, root)
        assert_no_traceback(res)
        assert res.exit_code in (0, 1, 2), (what, res.output)
        if res.exit_code == 2:
            assert str(root / "manifest.json") in res.output, (what, res.output)
        n += res.exit_code == 2
    # the keys the readers use, each given a wrong type, are refused (not all pass)
    assert n >= 40, n


def _other_run(tmp_path, text, name):
    cfg = tiny_config(tmp_path, name, text)
    out = tmp_path / f"{name}-run"
    assert invoke("run", cfg, "--out", out, "-q").exit_code == 0
    return out


@pytest.mark.parametrize("other", ["another study", "same rows, other cases", "fewer rows"])
def test_a_manifest_of_another_run_beside_the_tables_is_noticed(tiny, tmp_path, other):
    cfg, ref, table = tiny
    text = {"another study": TINY.replace('name = "q"', 'name = "c"').replace(
                '"power", p = 2', '"power", p = 3'),
            "same rows, other cases": TINY.replace("eta = [2.0]", "eta = [3.0]"),
            "fewer rows": TINY.replace("dx = [0.1, 0.05]", "dx = [0.1]")}[other]
    foreign = _other_run(tmp_path, text, "other")
    root = _copy(ref, tmp_path / "r")
    shutil.copy(foreign / "manifest.json", root / "manifest.json")
    for _command, args in READERS.items():
        res = invoke(*args(root))
        _assert_refused_naming(res, root / "manifest.json")
        assert "does not describe" in res.output and "different runs" in res.output
    res = invoke("run", cfg, "--out", root)  # the run's own study: it rewrites both
    assert res.exit_code == 0 and "0 computed" in res.output, res.output
    pd.testing.assert_frame_equal(stable_table(root), table)


@pytest.mark.parametrize("change", ["drop a column", "text in a number column"])
def test_a_wrongly_shaped_table_is_refused(tiny, tmp_path, change):
    cfg, ref, table = tiny
    root = _copy(ref, tmp_path / "r")
    df = pd.read_parquet(root / "cases.parquet")
    if change == "drop a column":
        df = df.drop(columns=["rmse"])
    else:
        df["n_particles"] = "many"
    df.to_parquet(root / "cases.parquet", index=False)
    for _command, args in READERS.items():
        res = invoke(*args(root))
        _assert_refused_naming(res, root / "cases.parquet")
        assert ("rmse" if change == "drop a column" else "n_particles") in res.output
    res = invoke("run", cfg, "--out", root)
    assert res.exit_code == 0 and "0 computed" in res.output, res.output
    pd.testing.assert_frame_equal(stable_table(root), table)


def test_a_results_folder_that_is_missing_is_named(tmp_path):
    for command in READERS:
        res = invoke(command, tmp_path / "nowhere")
        assert_no_traceback(res)
        assert res.exit_code == 2 and "nowhere" in res.output, res.output


def test_missing_tables_are_named_with_the_remedy(tiny, tmp_path):
    cfg, ref, table = tiny
    root = _copy(ref, tmp_path / "r")
    (root / "cases.parquet").unlink()
    (root / "cases.csv").unlink()
    for _command, args in READERS.items():
        res = invoke(*args(root))
        assert_no_traceback(res)
        assert res.exit_code == 2 and "no cases.parquet or cases.csv" in res.output
        assert f"sphconv run {cfg} --out {root}" in res.output, res.output  # the study's own
    assert invoke("run", cfg, "--out", root, "-q").exit_code == 0
    pd.testing.assert_frame_equal(stable_table(root), table)
