"""configs/stress.toml, reduced (3 coarsest dx levels, minimum repeats): every case says
what happened, and no case reports a silent wrong number."""
import json

import numpy as np
import pandas as pd
import pytest
from study_runs import reduced_run

from sphconv.methods import METHODS
from sphconv.analysis.stability import stability_matrix
from sphconv.statuses import STATUSES

# Whole studies or worker processes: left out by `make test-fast` (tests/conftest.py).
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def stress(tmp_path_factory):
    return pd.read_parquet(reduced_run("stress", tmp_path_factory) / "cases.parquet")


def test_every_case_has_a_status_and_none_failed(stress):
    assert set(stress.status) <= set(STATUSES)
    assert not (stress.status == "failed").any(), stress[stress.status == "failed"].message.tolist()
    # A NaN that no flag explains would be a bug in a method, not a property of the case.
    assert not (stress.status == "nonfinite").any()
    assert (stress.n_nonfinite <= stress.n_singular).all()


def test_flags_and_nans_agree(stress):
    sing = stress[stress.status == "singular"]
    assert (sing.n_singular > 0).all() and sing.rmse.isna().all()
    fine = stress[stress.status.isin(["ok", "roundoff"])]
    assert (fine.n_singular == 0).all() and np.isfinite(fine.rmse).all()
    fixed = stress[stress.status == "fallback"]
    assert len(fixed) and (fixed.n_fixed == fixed.n_singular).all() and np.isfinite(fixed.rmse).all()


def test_exact_degree_cases_reproduce_or_are_flagged(stress):
    """Where the diagnostics say ok, a polynomial of degree <= the method's exact degree
    must come out at round-off level: status 'roundoff' (within 10x the floor estimate)."""
    rows = []
    for _, r in stress.iterrows():
        params = json.loads(r.function_params)
        if r.function_name != "power" or r.status in ("singular", "fallback", "overflow"):
            continue
        if r.scene in EXTREME:  # subnormal spacings: the eps-based floor does not apply
            continue
        if params["p"] <= METHODS[r.method].degree:
            rows.append((r.scene, r.method, r.function, r.dx, r.status, r.rmse, r.roundoff_floor))
    assert len(rows) > 50  # the check must actually cover many cases
    bad = [row for row in rows if row[4] != "roundoff"]
    assert not bad, bad[:5]


def test_edge_support_is_singular_for_every_correction(stress):
    """eta = 0.5, kappa = 2 on nodes: the support holds the particle alone."""
    edge = stress[stress.scene == "edge_support"]
    corrected = edge[edge.method != "sph_diff"]
    assert len(corrected) and (corrected.status == "singular").all()
    assert (corrected.n_singular == corrected.n_particles).all()


def test_large_offset_costs_digits_in_direct_sums(stress):
    """f = (x-1)^2 + C: rk2 sums f_j directly, so its error grows like eps * C / h."""
    off = stress[(stress.scene == "offset") & (stress.method == "rk2")]
    err = off.groupby("function").rmse.max()
    assert err["power(offset=1000000000000,p=2)"] > 1e6 * err["power(p=2)"]


def test_stability_matrix_names_every_scene(stress):
    text = stability_matrix(stress)
    for scene in stress.scene.unique():
        assert f"| {scene} | 1 |" in text  # the dim column: this study is 1D
    assert "**singular**" in text


EXTREME = ["tiny_support", "huge_values", "subnormal_spacing", "tiny_spacing"]


def test_extreme_legal_parameters_never_give_an_unexplained_non_finite_number(stress):
    ext = stress[stress.scene.isin(EXTREME)]
    assert set(ext.scene) == set(EXTREME)
    assert not (ext.status == "nonfinite").any()
    # every non-finite gradient is flagged, and every finite case has finite norms
    assert (ext.n_nonfinite <= ext.n_singular).all()
    fine = ext[ext.status.isin(["ok", "roundoff"])]
    assert np.isfinite(fine[["rmse", "rmse_finite", "max_error", "l1"]].to_numpy()).all()
    # an empty support (kappa far below the spacing) is flagged, not NaN'd silently
    tiny = ext[(ext.scene == "tiny_support") & ext.method.isin(["kgc", "cgck", "rk1", "rk2"])]
    assert (tiny.n_few == tiny.n_particles).all() and (tiny.status == "singular").all()
    # sums that overflow float64 get the overflow flag and status, and are counted
    over = ext[ext.status == "overflow"]
    assert len(over) and (over.n_overflow > 0).all()
    assert (ext.n_overflow <= ext.n_singular).all()
