"""Schema 5 (issue 22): ``box`` is the only domain.

A schema-4 table held the domain twice (``a``, ``b`` and a ``box`` text empty in 1D);
``sphconv.results.schema.upgrade`` turns it into schema 5 (``box`` filled on every row,
``[[a, b]]`` in 1D, ``a`` and ``b`` dropped) and refuses a version it does not know.  A
case id still hashes the schema-4 form of the domain, so the committed tables'
``case_id`` columns are what this code computes for the same case and code version.
"""
import json

import pandas as pd
import pytest

from sphconv.config.load import load_study, parse_study
from sphconv.errors import UserError
from sphconv.results.schema import (COLUMNS, IDENTITY_COLUMNS, READABLE_VERSIONS,
                                    SCHEMA_VERSION, axis0, box_of, box_text, failed_row,
                                    infer_version, upgrade, v4_domain)
from sphconv.results.store import read_cases
from sphconv.run.study import expand

from test_committed_results import COMMITTED, STUDIES

CONFIGS = {"cspm": "examples/cspm/study.toml"}

STUDY = '''[study]
name = "v5"
[defaults]
methods = ["kgc"]
eta = [1.3]
dx = [0.5]
[[scenes]]
name = "line"
functions = [{ name = "power", p = 2 }]
domain = [-1.0, 2.0]
[[scenes]]
name = "plane"
dim = 2
domain = [[0, 2], [0, 1]]
functions = [{ name = "mono", terms = [[1.0, 1, 0]], label = "x" }]
[[scenes]]
name = "cube"
dim = 3
domain = [[0, 1], [-1, 1], [0, 0.5]]
functions = [{ name = "mono", terms = [[1.0, 1, 0, 0]], label = "x" }]
'''
BOXES = {"line": ((-1.0, 2.0),), "plane": ((0.0, 2.0), (0.0, 1.0)),
         "cube": ((0.0, 1.0), (-1.0, 1.0), (0.0, 0.5))}


def _v5_table():
    """A current-schema table of one case per scene of STUDY (result columns as of a
    failed case: what is upgraded here is the case columns)."""
    rows = []
    for scene, case in expand(parse_study(STUDY))[0]:
        result = failed_row(case.n_particles, case.h, 1, "")
        rows.append({"scene": scene, "case_id": case.key("v"), **case.columns(), **result,
                     "code_version": "v", "host": "h"})
    return pd.DataFrame(rows)[[c.name for c in COLUMNS]]


def _as_v4(df):
    """``df`` as schema 4 wrote it: ``a``, ``b`` (axis 0) before ``box``, ``box`` empty
    in 1D."""
    old = df.copy()
    v4 = [v4_domain(box_of(t), d) for t, d in zip(df["box"], df["dim"])]
    at = old.columns.get_loc("box")
    old["box"] = [v["box"] for v in v4]
    old.insert(at, "b", [v["b"] for v in v4])
    old.insert(at, "a", [v["a"] for v in v4])
    return old


def test_the_scene_and_the_case_hold_box_only_in_every_dim():
    rows = expand(parse_study(STUDY))[0]
    assert {s: c.box for s, c in rows} == BOXES
    for scene, case in rows:
        assert not hasattr(case, "a") and not hasattr(case, "b")
        assert json.loads(case.columns()["box"]) == [list(ab) for ab in BOXES[scene]]
        assert axis0(case.box) == BOXES[scene][0]
    assert {s.name: s.box for s in parse_study(STUDY).scenes} == BOXES


def test_a_v4_table_upgrades_to_v5_with_box_filled_in_1d_2d_and_3d():
    new = _v5_table()
    old = _as_v4(new)
    assert list(old["box"]) == ["", box_text(BOXES["plane"]), box_text(BOXES["cube"])]
    assert list(old["a"]) == [-1.0, 0.0, 0.0] and list(old["b"]) == [2.0, 2.0, 1.0]
    assert infer_version(old.columns) == 4 and infer_version(new.columns) == SCHEMA_VERSION
    up = upgrade(old, 4)
    assert list(up.columns) == [c.name for c in COLUMNS] and "a" not in up.columns
    assert list(up["box"]) == ["[[-1.0, 2.0]]", "[[0.0, 2.0], [0.0, 1.0]]",
                               "[[0.0, 1.0], [-1.0, 1.0], [0.0, 0.5]]"]
    pd.testing.assert_frame_equal(up, new)


def test_a_v4_folder_is_read_as_v5(tmp_path):
    """Through the reader: the version its manifest records, or its columns show."""
    new = _v5_table()
    _as_v4(new).to_parquet(tmp_path / "cases.parquet", index=False)
    pd.testing.assert_frame_equal(read_cases(tmp_path), new)  # no manifest: the columns
    (tmp_path / "manifest.json").write_text(json.dumps({"schema_version": 4}))
    pd.testing.assert_frame_equal(read_cases(tmp_path), new)


@pytest.mark.parametrize("version", [SCHEMA_VERSION + 1, 0, 99, "5", True, None])
def test_an_unknown_version_is_refused_by_the_upgrade(version):
    assert SCHEMA_VERSION == 5 and READABLE_VERSIONS == (1, 2, 3, 4, 5)
    with pytest.raises(ValueError, match="reads versions 1 to 5"):
        upgrade(_v5_table(), version)


@pytest.mark.parametrize("version", [SCHEMA_VERSION + 1, 0, 99])
def test_a_folder_of_an_unknown_version_is_refused_by_the_reader(tmp_path, version):
    _v5_table().to_parquet(tmp_path / "cases.parquet", index=False)
    (tmp_path / "manifest.json").write_text(json.dumps({"schema_version": version}))
    with pytest.raises(UserError, match=f"cannot be read by this sphconv \\(schema version "
                                        f"{version}; this sphconv reads versions 1 to 5"):
        read_cases(tmp_path)


def test_the_case_id_hashes_the_v4_domain():
    """The id of a case is the one it had at schema 4: pinned for 1D, 2D and 3D (the
    ids the schema-4 code gave these cases), and it changes with the domain."""
    ids = {s: c.key("v") for s, c in expand(parse_study(STUDY))[0]}
    assert ids == {"line": "2e3e1bf5617b17f62a91", "plane": "c97155f26289c44e5a47",
                   "cube": "72991bc9b127f419aa6c"}
    moved = parse_study(STUDY.replace("domain = [-1.0, 2.0]", "domain = [-1.0, 3.0]"))
    assert expand(moved)[0][0][1].key("v") != ids["line"]


@pytest.mark.parametrize("name", STUDIES)
def test_the_committed_case_ids_are_this_codes_for_their_code_version(name):
    """Every committed (schema-4) row's ``case_id`` is the key this code gives the same
    case (matched on the identity columns after the upgrade) with the row's
    ``code_version``: case ids and cache keys did not change with the schema."""
    committed = read_cases(COMMITTED / name)
    ids = {tuple(r[c] for c in IDENTITY_COLUMNS): (r["case_id"], r["code_version"])
           for r in committed.to_dict("records")}
    rows = expand(load_study(CONFIGS.get(name, f"configs/{name}.toml")))[0]
    assert len(rows) == len(committed)
    wrong = []
    for scene, case in rows:
        case_id, version = ids[(scene, *case.columns().values())]
        if case.key(version) != case_id:
            wrong.append((scene, case_id))
    assert not wrong, f"{len(wrong)} of {len(rows)} ids differ, e.g. {wrong[:3]}"
