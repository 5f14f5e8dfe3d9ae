"""Smoke test of the benchmark suite (benchmarks/): it runs, and its NumPy reference is
the same method as sphconv's rk2.  No timing is asserted: the numbers depend on the
machine and on whatever else runs on it.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import sphconv

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ is not installed
from benchmarks import report  # noqa: E402
from benchmarks import run as bench_run  # noqa: E402
from benchmarks.numpy_ref import rk2_numpy  # noqa: E402

# Whole studies or worker processes: left out by `make test-fast` (tests/conftest.py).
pytestmark = pytest.mark.slow


@pytest.mark.parametrize("layout", ["cells", "nodes", "jittered", "random"])
@pytest.mark.parametrize("eta", [1.0, 3.0, 5.0])
def test_numpy_reference_equals_rk2(layout, eta):
    # Bit-for-bit: the reference does the same operations in the same order (per-pair
    # formula, terms in ascending j); any difference means it is not the same method.
    n = 300
    x, vol = sphconv.make_particles(layout, 0.0, 1.0, 1.0 / n, seed=3)
    h = eta / n
    f = np.cos(5 * x) + (x - 0.3) ** 3
    res = sphconv.gradient("rk2", x, vol, f, h)
    p = sphconv.prepare(x, vol, h)
    grad, cond, flag = rk2_numpy(p.x, p.volume, f, p.h, p.neighbours.lo, p.neighbours.hi,
                                 p.qscale, p.norm, 1e12)
    np.testing.assert_array_equal(flag, res.flag)
    np.testing.assert_array_equal(grad, res.grad)  # NaN where flagged, in both
    np.testing.assert_array_equal(cond, res.cond)


def test_quick_core_on_tiny_sizes(tmp_path):
    cfg = bench_run.tiny_config()
    df = bench_run.run_suites(cfg, log=lambda msg: None, subprocesses=False)
    assert set(df.suite) == {"ratio", "threads", "n_sweep", "crossover", "paper_threads",
                             "api_overhead"}
    cross = df[df.suite == "crossover"]
    assert set(cross.variant) == {"1 thread", "all threads", "auto"}
    assert set(cross.n) == set(cfg["crossover_n"]) and set(cross.method) == set(cfg["methods"])
    auto = cross[cross.variant == "auto"]
    from sphconv.threads import threads_for
    assert list(auto.threads) == [threads_for(m, n, p) for m, n, p in
                                  zip(auto.method, auto.n, auto.n_pairs)]
    paper = df[(df.suite == "paper_threads") & (df.variant == "auto")]
    assert len(paper) and (paper.ratio_to_1_thread > 0).all()
    over = df[df.suite == "api_overhead"]
    assert set(over.variant) == {"routine", "gradient", "run_prepared", "run_prepared_out"}
    assert (over[over.variant == "routine"].ratio_to_routine == 1.0).all()
    assert set(df[df.suite == "ratio"].method) == {"rk2", "sph", "rk2_numpy"}
    sweep = df[df.suite == "n_sweep"]
    assert set(sweep.method) == set(cfg["methods"])
    assert set(sweep.n) == set(cfg["n_sweep"])
    for col in ("time_median_s", "time_min_s", "time_max_s", "pairs_per_s", "repeats",
                "cpu_model", "numba", "llvmlite", "numpy", "python", "threads"):
        assert col in df.columns, col
    timed = df[df.suite != "compile"]
    assert (timed.time_min_s <= timed.time_median_s).all()
    assert (timed.time_median_s <= timed.time_max_s).all()
    assert (timed.n_pairs > 0).all()

    bench_run.write(df, tmp_path, log=lambda msg: None)
    for name in ("bench.csv", "bench.parquet", "targets.md", "time_vs_n.png",
                 "threads_and_rates.png", "crossover.png", "api_overhead.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    md = (tmp_path / "targets.md").read_text()
    assert "| target | required | measured | met | shortfall |" in md
    assert len(report.targets_rows(df)) >= 5
    assert "## Serial/parallel crossover" in md and "## The API's own overhead" in md
    assert "every configs/paper.toml case" in md


def test_nd_suites_on_tiny_sizes(tmp_path):
    # benchmarks/nd.py in-process (rates, build) on tiny lattices; the flop table is
    # what its documented formulas give, and the rows carry exact pair counts.
    import pandas as pd

    from benchmarks import nd, report_nd

    for key, counts in nd.FLOPS.items():
        assert nd.derive_flops(*key) == counts, key
    cfg = nd.tiny_config()
    df = pd.DataFrame(nd.run(cfg, log=lambda msg: None, subprocesses=False))
    df["mode"] = "tiny"
    assert set(df.suite) == {"nd_rates", "nd_build"}
    rates = df[df.suite == "nd_rates"]
    # the gather row (kernel_sum_nd alone) is the profile's first split: its absence
    # means the engine's routine changed under benchmarks/nd.py's _gather_call
    assert set(rates.method) == set(cfg["methods"]) | {nd.GATHER}
    assert set(rates.dim) == {2, 3}
    for d in (2, 3):
        r = rates[(rates.dim == d) & (rates.threads == 1)]
        assert set(r.side) == set(cfg["sides"][d])
        side, eta = cfg["sides"][d][0], cfg["etas"][0]
        x, _ = nd.lattice(d, side)
        assert x.shape == ((side + 1) ** d, d)
        # brute force: no lattice distance equals 2 eta dx at eta = 1.3 (6.76 is no sum
        # of d squares of integers), so rounding cannot move a pair across the radius
        dist = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(axis=-1))
        assert (r[r.side == side].n_pairs == int((dist < 2 * eta / side).sum())).all()
    assert (rates.n_candidates >= rates.n_pairs).all()
    top = rates[rates.top_n]
    assert set(top.threads) == {1, nd._n_threads()}
    assert (rates.time_min_s <= rates.time_median_s).all()
    assert (rates.gflops_per_s > 0).all()
    est = nd.estimate_s(nd.full_config(), df)  # the full run's duration at these rates
    assert est[2, 1.3] > 0 and est[3, 1.3] > 0
    bench_run.write(df, tmp_path, log=lambda msg: None)
    md = (tmp_path / "targets.md").read_text()
    assert "## Two and three dimensions" in md and "| sph | " in md
    c, p, q = nd.FLOPS["rk2_ig", 2]
    assert f"| rk2_ig | {c:g} / {p:g} / {q:g}" in (tmp_path / "nd.md").read_text()
    assert len(report_nd.target_rows(df)) >= 6  # 2 rates x 2 d, speed-ups, builds
    for name in ("nd_pair_rate_vs_n.png", "nd_time_vs_n.png", "nd_speedup.png",
                 "nd_build.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    # --only nd: a partial run (3D) replaces the 3D rows, keeps the 2D and 1D ones
    prev = pd.concat([df, pd.DataFrame([{"suite": "n_sweep", "method": "sph"}])])
    prev.to_parquet(tmp_path / "bench.parquet", index=False)
    new = df[df.dim == 3].assign(marker=1)
    merged = nd.merge_previous(new, tmp_path, log=lambda msg: None)
    assert len(merged) == len(prev)
    assert (merged[merged.dim == 3].marker == 1).all()
    assert merged[merged.dim == 2].marker.isna().all() and "n_sweep" in set(merged.suite)
