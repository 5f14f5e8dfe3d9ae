"""A reduced paper run (6 of the 11 dx levels, minimum repeats), then `sphconv check` on
the claims that hold at that size: CI reproduces the figures' key facts on every change.

Left out, with the reason:
- c3-eta3-most-accurate: at the reduced finest dx (0.003125) eta = 2 is still the most
  accurate W2; eta = 3 only overtakes it below dx ~ 1e-3 (the full run shows it).
- c4-*: run-time comparisons; a timed assertion in CI would test the machine's load,
  not the code (performance is measured by `make bench`, never asserted in tests).
"""
import pandas as pd
import pytest
from click.testing import CliRunner
from study_runs import reduced_run

from sphconv.cli.main import main

# Whole studies or worker processes: left out by `make test-fast` (tests/conftest.py).
pytestmark = pytest.mark.slow

EXCLUDED = ["c3-eta3-most-accurate", "c4-support-costs-time", "c4-w2-costs-more"]


def test_reduced_paper_run_checks_its_claims_and_plots(tmp_path_factory):
    out = reduced_run("paper", tmp_path_factory)
    args = ["check", str(out), "--report", str(out / "report.md")]
    for claim in EXCLUDED:
        args += ["--exclude", claim]
    check = CliRunner().invoke(main, args, catch_exceptions=False)
    assert check.exit_code == 0, check.output
    assert "9 claims: 9 pass, 0 fail" in check.output
    report = (out / "report.md").read_text()
    assert "c1-first-order-agree" in report and "| no |" in report
    plot = CliRunner().invoke(main, ["plot", str(out), "--format", "png"], catch_exceptions=False)
    assert plot.exit_code == 0, plot.output
    for scene, fig in [("fig2", "rmse_dx"), ("fig3a", "rmse_dx"), ("fig3b", "rmse_dx"),
                       ("fig3", "rmse_time"), ("fig3", "time_n")]:
        assert (out / "figures" / f"{scene}_{fig}.png").stat().st_size > 0
    slopes = pd.read_parquet(out / "slopes.parquet")
    rk2 = slopes[(slopes.scene == "fig3a") & (slopes.column == "rmse") & (slopes.eta == 3.0)]
    assert 2.0 < float(rk2.slope.iloc[0]) < 2.6
