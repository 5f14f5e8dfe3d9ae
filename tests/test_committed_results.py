"""A fresh run reproduces the committed results/paper, results/stress, the 2D/3D
results/paper2d, paper3d and stress_nd, and the plugin example's results/cspm bit for bit, and
the committed tables (written at schema 4) stay readable by `plot`, `check` and
`matrix`, and a schema-1 table (tests/data/results_v1) is upgraded by the reader.

The fresh runs are the reduced ones of tests/study_runs.py (the coarsest dx levels,
minimum repeats), so every fresh row is a row of the committed full run.  Both tables go
through the one reader, ``sphconv.results.store.read_cases``, which upgrades older tables
(the committed schema-4 ones to the fresh run's schema 5: ``box`` filled in 1D, ``a`` and
``b`` dropped), so they are compared in one schema; rows are matched on the identity
columns of a case (``schema.IDENTITY_COLUMNS``; ``case_id`` also hashes the code
version, so it differs by design: tests/test_schema_v5.py shows that it is the committed
one with the committed code version).  Every derived,
error, diagnostic and status column must be equal to the last bit (NaN equal to NaN);
timing and provenance columns differ between runs by nature and are not compared.

Should a change move a value on purpose (e.g. at round-off level), the failure names
each column that moved, how many rows and the largest relative difference, which is
what the commit that regenerates results/ has to report.
"""
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from study_runs import reduced_run

from sphconv.cli.main import main
from sphconv.results.schema import IDENTITY_COLUMNS, columns_of
from sphconv.results.store import read_cases

# Whole studies or worker processes: left out by `make test-fast` (tests/conftest.py).
pytestmark = pytest.mark.slow

COMMITTED = Path(__file__).resolve().parent.parent / "results"
COMPARED = columns_of("derived", "error", "diagnostic", "status")


def _keyed(df: pd.DataFrame) -> pd.DataFrame:
    """Identity columns as plain objects (str columns may be object or string dtype)."""
    out = df.copy()
    for c in IDENTITY_COLUMNS:
        if not pd.api.types.is_numeric_dtype(out[c]):
            out[c] = out[c].astype(str).astype(object)
    return out


#: The committed studies (the nD ones of issue 14 included, and the plugin example's).
STUDIES = ["paper", "stress", "paper2d", "paper3d", "stress_nd", "cspm"]


@pytest.fixture(scope="module", params=STUDIES)
def matched(request, tmp_path_factory):
    """(study, fresh rows joined with their committed rows: column c and c + '_committed')."""
    fresh = _keyed(read_cases(reduced_run(request.param, tmp_path_factory)))
    committed = _keyed(read_cases(COMMITTED / request.param))
    joined = fresh.merge(committed, on=list(IDENTITY_COLUMNS), how="left",
                         suffixes=("", "_committed"), indicator=True, validate="one_to_one")
    return request.param, joined


def _differences(a: pd.Series, b: pd.Series) -> tuple[int, float]:
    """(rows that differ, largest relative difference among them; inf where one side is
    NaN or the values are not numbers)."""
    if pd.api.types.is_numeric_dtype(a) and pd.api.types.is_numeric_dtype(b):
        x, y = a.to_numpy(dtype=np.float64), b.to_numpy(dtype=np.float64)
        both_nan = np.isnan(x) & np.isnan(y)
        differ = ~both_nan & (x.view(np.uint64) != y.view(np.uint64))  # the bits, -0.0 too
        if not differ.any():
            return 0, 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.abs(x - y) / np.maximum(np.abs(y), np.finfo(np.float64).tiny)
        rel = np.where(np.isfinite(rel), rel, np.inf)
        return int(differ.sum()), float(rel[differ].max())
    differ = a.astype(str).to_numpy() != b.astype(str).to_numpy()
    return int(differ.sum()), (np.inf if differ.any() else 0.0)


def test_every_fresh_case_is_a_committed_case(matched):
    study, joined = matched
    lost = joined[joined["_merge"] != "both"]
    assert len(joined) > 100, "the reduced run must cover many cases"
    assert lost.empty, (f"{len(lost)} fresh {study} cases have no committed row, e.g. "
                        f"{lost[list(IDENTITY_COLUMNS)].head(3).to_dict('records')}")


def test_error_diagnostic_and_status_columns_equal_the_committed_bits(matched):
    study, joined = matched
    joined = joined[joined["_merge"] == "both"]
    report = []
    for col in COMPARED:
        n, rel = _differences(joined[col], joined[f"{col}_committed"])
        if n:
            report.append(f"{col}: {n} of {len(joined)} rows differ, largest relative "
                          f"difference {rel:.3g}")
    assert not report, f"results/{study} moved:\n" + "\n".join(report)


def test_the_comparison_can_fail():
    """Negative control: one ulp, a NaN against a number, another status all count."""
    ulp = np.nextafter(1.0, 2.0)
    assert _differences(pd.Series([1.0, 2.0]), pd.Series([ulp, 2.0])) == (1, pytest.approx(2.2e-16, rel=0.01))
    assert _differences(pd.Series([np.nan]), pd.Series([1.0])) == (1, np.inf)
    assert _differences(pd.Series([np.nan, 0.0]), pd.Series([np.nan, 0.0])) == (0, 0.0)
    assert _differences(pd.Series([0.0]), pd.Series([-0.0]))[0] == 1
    assert _differences(pd.Series(["ok"]), pd.Series(["roundoff"]))[0] == 1


# ------------------------------------------------------------------ the v1 tables read


@pytest.fixture(scope="module")
def committed_copy(tmp_path_factory):
    """Copies of the committed results (the commands write beside the tables)."""
    root = tmp_path_factory.mktemp("committed")
    for name in STUDIES:
        shutil.copytree(COMMITTED / name, root / name)
    return root


V1 = Path(__file__).resolve().parent / "data" / "results_v1"


def test_a_schema_1_table_is_upgraded_by_the_reader():
    """tests/data/results_v1 is a subset of results/stress as committed at schema 1 (one
    column per layout parameter): the reader turns them into ``layout_params`` holding
    exactly what each row's layout declares."""
    import json

    raw = pd.read_parquet(V1 / "cases.parquet")
    assert "jitter" in raw.columns and "layout_params" not in raw.columns
    df = read_cases(V1)
    assert not {"jitter", "ratio", "base", "gap"} & set(df.columns)
    assert len(df) == len(raw) and set(raw["layout"]) >= {"nodes", "jittered", "graded", "pinched"}
    declared = {"nodes": (), "cells": (), "random": (), "jittered": ("base", "jitter"),
                "graded": ("ratio",), "pinched": ("gap",)}
    for (_, old), text in zip(raw.iterrows(), df["layout_params"]):
        want = {k: old[k] for k in declared[old["layout"]]}
        assert json.loads(text) == want, (old["layout"], text)
    for c in COMPARED:  # nothing but the layout columns is touched
        if c in raw.columns:
            assert raw[c].equals(df[c]) or np.array_equal(raw[c].to_numpy(), df[c].to_numpy(),
                                                          equal_nan=True), c


def test_the_committed_tables_read_as_the_current_schema(committed_copy):
    """The committed tables were written at schema 4 (``a``, ``b``, a ``box`` empty in
    1D) or, those regenerated since, at schema 5; the reader, which every comparison
    above goes through, gives them all in the current schema: every column of COLUMNS
    in order, ``box`` filled on every row."""
    from sphconv.results.schema import COLUMNS, READABLE_VERSIONS, SCHEMA_VERSION
    from sphconv.results.store import read_manifest

    assert SCHEMA_VERSION == 5 and 4 in READABLE_VERSIONS
    for name in STUDIES:
        version = read_manifest(committed_copy / name).get("schema_version")
        assert version in (4, 5), name
        raw = pd.read_parquet(committed_copy / name / "cases.parquet")
        assert ({"layout_params", "a", "b"} <= set(raw.columns)) == (version == 4), name
        df = read_cases(committed_copy / name)
        assert list(df.columns) == [c.name for c in COLUMNS]
        assert df["box"].str.startswith("[[").all(), name


@pytest.mark.parametrize("name", ["paper", "paper2d", "paper3d", "cspm"])
def test_check_passes_every_claim_on_the_committed_paper(committed_copy, name):
    res = CliRunner().invoke(main, ["check", str(committed_copy / name)],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert "0 fail" in res.output


def test_plot_draws_the_committed_paper(committed_copy):
    out = committed_copy / "paper"
    shutil.rmtree(out / "figures", ignore_errors=True)
    res = CliRunner().invoke(main, ["plot", str(out), "--format", "png"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert (out / "figures" / "fig3a_rmse_dx.png").stat().st_size > 0
    assert "layout_params" in pd.read_parquet(out / "slopes.parquet").columns


def test_matrix_reads_the_committed_stress(committed_copy):
    res = CliRunner().invoke(main, ["matrix", str(committed_copy / "stress")],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    for scene in ("edge_support", "jittered", "pinched", "policy_lstsq"):
        assert f"| {scene} |" in res.output
    res = CliRunner().invoke(main, ["matrix", str(committed_copy / "stress_nd")],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert "| corners_2d | 2 |" in res.output and "| ball_3d | 3 |" in res.output
    assert "nonfinite" not in res.output.split("\n\n")[0]  # no cell of the matrix
