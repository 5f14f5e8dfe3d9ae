"""Reduced runs of the 2D and 3D studies (issue 14): configs/paper2d.toml (4 of its 8 dx
levels, N up to 6,561), configs/paper3d.toml (2 of 5, N up to 1,331) and
configs/stress_nd.toml (2 of its levels), minimum repeats; then `sphconv check` on the
claims that hold at that size, the figures, and the stress study's statuses.

Claims left out of the reduced check, with the reason (the full run, `make paper-nd`,
checks every claim; results/paper2d and results/paper3d hold it):
- the slopes and orders (c1-first-order-agree, c1-first-order-slopes, c3-*): a slope fitted
  to four (2D) or two (3D) levels is not the asymptotic one;
- c3-ig-interior in 3D: the reduced 3D run keeps dx 0.4 and 0.2, where eta = 3 leaves
  no particle interior (the 2D run keeps dx 0.1 to 0.025 and checks it);
- c4-*: run-time comparisons; a timed assertion in CI would test the machine's load;
- c5-*: which method is cheapest is a question of run time too.
"""
import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from study_runs import reduced_run

from sphconv.cli.main import main
from sphconv.methods import METHODS
from sphconv.statuses import STATUSES

# Whole studies or worker processes: left out by `make test-fast` (tests/conftest.py).
pytestmark = pytest.mark.slow

#: The claims of configs/paper2d.toml and paper3d.toml checked on the reduced runs.
COMMON = ["c1-eta05-singular", "c2-w2-exact", "c2-w2-eta05", "c2-w2-eta1-corners"]
CHECKED = {"paper2d": COMMON + ["c3-ig-interior"], "paper3d": COMMON}


def _claim_ids(config: str) -> list[str]:
    import tomllib

    with open(config, "rb") as fh:
        study = tomllib.load(fh)
    return [e["id"] for s in study["scenes"] for e in s.get("expect", [])]


@pytest.mark.parametrize("name", ["paper2d", "paper3d"])
def test_reduced_nd_paper_run_checks_its_claims_and_plots(name, tmp_path_factory):
    out = reduced_run(name, tmp_path_factory)
    ids = _claim_ids(f"configs/{name}.toml")
    checked = CHECKED[name]
    assert set(checked) <= set(ids)
    args = ["check", str(out), "--report", str(out / "report.md")]
    for claim in ids:
        if claim not in checked:
            args += ["--exclude", claim]
    check = CliRunner().invoke(main, args, catch_exceptions=False)
    assert check.exit_code == 0, check.output
    assert f"{len(checked)} claims: {len(checked)} pass, 0 fail" in check.output
    plot = CliRunner().invoke(main, ["plot", str(out), "--format", "png"], catch_exceptions=False)
    assert plot.exit_code == 0, plot.output
    figs = {p.name for p in (out / "figures").glob("*.png")}
    for fig in ("test1_rmse_dx", "test1_rmse_classes", "test1_rmse_time", "test1_error_map",
                "test1_cond_map", "test2wide_rmse_dx"):
        assert any(f.startswith(fig) for f in figs), (fig, sorted(figs))
    cases = pd.read_parquet(out / "cases.parquet")
    dim = 2 if name == "paper2d" else 3
    assert (cases.dim == dim).all()
    # the boundary sets the error: every first-order method is exact inside the lattice
    # on the quadratic (a symmetric support) and not on its faces
    first = cases[(cases.scene == "test1") & cases.method.isin(["kgc", "cgck", "rk1"])
                  & (cases.eta == 1.3) & (cases.n_interior > 0)]
    assert len(first) and (first.rmse_interior < 1e-13).all() and (first.rmse_face > 1e-4).all()


@pytest.fixture(scope="module")
def stress_nd(tmp_path_factory):
    return pd.read_parquet(reduced_run("stress_nd", tmp_path_factory) / "cases.parquet")


def test_the_nd_stress_cases_all_say_what_happened(stress_nd):
    assert set(stress_nd.dim) == {2, 3}
    assert set(stress_nd.status) <= set(STATUSES)
    assert not (stress_nd.status == "failed").any(), \
        stress_nd[stress_nd.status == "failed"].message.tolist()[:3]
    assert not (stress_nd.status == "nonfinite").any()  # a NaN always comes with a flag
    assert (stress_nd.n_nonfinite <= stress_nd.n_singular).all()
    fine = stress_nd[stress_nd.status.isin(["ok", "roundoff"])]
    assert (fine.n_singular == 0).all() and np.isfinite(fine.rmse).all()


def test_nd_stress_polynomials_of_the_exact_degree_come_out_at_roundoff(stress_nd):
    rows = []
    for _, r in stress_nd.iterrows():
        if r.function_name != "mono" or r.status == "singular":
            continue
        degree = max(sum(t[1:]) for t in json.loads(r.function_params)["terms"])
        if degree <= METHODS[r.method].degree:
            rows.append((r.scene, r.method, r.eta, r.dx, r.status, r.rmse, r.roundoff_floor))
    assert len(rows) > 10
    bad = [row for row in rows if row[4] != "roundoff"]
    assert not bad, bad[:5]
