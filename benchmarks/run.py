"""Run the benchmark suite and write results/bench/ (see benchmarks/__init__.py).

    python -m benchmarks.run            # full suite, about 10 minutes on 2 cores
    python -m benchmarks.run --quick    # CI smoke test, under two minutes
    python -m benchmarks.run --only nd  # the d = 2, 3 suites alone (benchmarks/nd.py)
"""
from __future__ import annotations

import argparse
import datetime as _dt
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import core, nd, threads_api

if TYPE_CHECKING:
    import pandas

ALL_METHODS = ["sph", "sph_diff", "kgc", "cgck", "rk1", "rk2", "rk2_solve", "rk4"]
ETA_SUBSET = ["sph", "kgc", "rk1", "rk2"]


def full_config() -> dict:
    return {
        "mode": "full",
        "methods": ALL_METHODS,
        "n_sweep": [2 ** k for k in range(10, 23)],
        "eta_subset": ETA_SUBSET,
        "eta_other": [1.0, 5.0],
        "n_sweep_other": [2 ** k for k in range(10, 23, 2)],
        "n_threads_case": 2 ** 20,
        "n_ratio_case": 2 ** 18,
        "memory_n": [2 ** 20, 2 ** 22, 2 ** 24],
        "memory_methods": ["rk2"],
        "compile_methods": ALL_METHODS,
        "min_repeats": 7,
        "budget_s": 1.5,
        "min_sample_s": 0.01,
        "crossover_n": [2 ** k for k in range(5, 21)],
        "crossover_budget_s": 0.3,
        "paper_budget_s": 0.1,
        "paper_stride": 1,
        "overhead_n": [2 ** 17, 2 ** 20],
        "overhead_eta": [1.0, 3.0],
        "overhead_budget_s": 0.5,
        "quiet": (0.25, 300.0, 4),
        "nd": nd.full_config(),
        "out": core.ROOT / "results" / "bench",
    }


def quick_config() -> dict:
    return {
        "mode": "quick",
        "methods": ["sph", "rk2"],
        "n_sweep": [2 ** k for k in range(10, 17, 2)],
        "eta_subset": ["rk2"],
        "eta_other": [1.0],
        "n_sweep_other": [2 ** 12, 2 ** 14],
        "n_threads_case": 2 ** 16,
        "n_ratio_case": 2 ** 14,
        "memory_n": [2 ** 18],
        "memory_methods": ["rk2"],
        "compile_methods": ["rk2"],
        "min_repeats": 3,
        "budget_s": 0.2,
        "min_sample_s": 0.01,
        "crossover_n": [2 ** k for k in (5, 8, 11, 14)],
        "crossover_budget_s": 0.1,
        "paper_budget_s": 0.05,
        "paper_stride": 20,
        "overhead_n": [2 ** 14],
        "overhead_eta": [3.0],
        "overhead_budget_s": 0.1,
        "quiet": None,
        "nd": nd.quick_config(),
        "out": core.ROOT / "results" / "bench" / "quick",
    }


def tiny_config() -> dict:
    """What the smoke test runs: the in-process suites on tiny N, no subprocesses."""
    cfg = quick_config()
    cfg.update(mode="tiny", n_sweep=[2 ** 8, 2 ** 9], n_sweep_other=[2 ** 8],
               n_threads_case=2 ** 9, n_ratio_case=2 ** 9, memory_n=[], compile_methods=[],
               min_repeats=1, budget_s=0.0, min_sample_s=0.0, crossover_n=[2 ** 5, 2 ** 9],
               crossover_budget_s=0.0, paper_budget_s=0.0, paper_stride=100,
               overhead_n=[2 ** 9], overhead_budget_s=0.0, nd=None)
    return cfg


# ---------------------------------------------------------------------- suites


def _case_cols(c: core.BenchCase, method: str) -> dict:
    return {"method": method, "kernel": c.kernel, "layout": c.layout, "eta": c.eta,
            "n": c.n, "n_pairs": c.n_pairs}


def suite_n_sweep(cfg, log) -> list[dict]:
    """Time of one gradient evaluation against N, all threads."""
    import numba
    from sphconv.methods import METHODS

    threads = numba.config.NUMBA_NUM_THREADS
    rows = []
    plan = [(3.0, m, cfg["n_sweep"]) for m in cfg["methods"]]
    plan += [(eta, m, cfg["n_sweep_other"]) for eta in cfg["eta_other"]
             for m in cfg["eta_subset"]]
    for eta, method, sizes in plan:
        for n in sizes:
            c = core.make_case("cells", eta, n)
            meth = METHODS[method]
            r = core.measure({method: lambda meth=meth, c=c: core.call(meth, c)}, cfg["min_repeats"],
                             cfg["budget_s"], cfg["quiet"], log,
                         cfg["min_sample_s"])[method]
            row = {"suite": "n_sweep", **_case_cols(c, method), "threads": threads, **r}
            rows.append(core.rate_columns(row, c.n_pairs, threads))
            log(f"n_sweep {method:9s} eta={eta:g} n=2^{int(np.log2(n)):<2d} "
                f"{r['time_median_s'] * 1e3:9.3f} ms")
            del c
    return rows


def suite_threads(cfg, log) -> list[dict]:
    """Thread scaling at one case; the 1-thread rows give the per-core pair rates."""
    import numba
    from sphconv.methods import METHODS

    c = core.make_case("cells", 3.0, cfg["n_threads_case"])
    counts = list(range(1, numba.config.NUMBA_NUM_THREADS + 1))
    rows = []
    for method in cfg["methods"]:
        meth = METHODS[method]
        fns = {t: core.with_threads(t, lambda: core.call(meth, c)) for t in counts}
        res = core.measure(fns, cfg["min_repeats"], cfg["budget_s"], cfg["quiet"], log,
                         cfg["min_sample_s"])
        t1 = res[1]["time_median_s"]
        for t in counts:
            row = {"suite": "threads", **_case_cols(c, method), "threads": t, **res[t],
                   "speedup": t1 / res[t]["time_median_s"]}
            rows.append(core.rate_columns(row, c.n_pairs, t))
        log(f"threads {method:9s} " + " ".join(
            f"{t}:{res[t]['time_median_s'] * 1e3:.2f}ms" for t in counts))
    return rows


def suite_ratios(cfg, log) -> list[dict]:
    """rk2 against the NumPy reference and against sph on one case, one thread,
    the three timed in interleaved repeats."""
    from sphconv.methods import METHODS

    from .numpy_ref import rk2_numpy

    c = core.make_case("cells", 3.0, cfg["n_ratio_case"])
    p, w = c.prepared, c.prepared.neighbours
    rk2, sph = METHODS["rk2"], METHODS["sph"]
    fns = {
        "rk2": core.with_threads(1, lambda: core.call(rk2, c)),
        "sph": core.with_threads(1, lambda: core.call(sph, c)),
        "rk2_numpy": lambda: rk2_numpy(p.x, p.volume, c.f, p.h, w.lo, w.hi, p.qscale, p.norm,
                                       1e12),
    }
    res = core.measure(fns, cfg["min_repeats"], 2 * cfg["budget_s"], cfg["quiet"], log,
                         cfg["min_sample_s"])
    rows = []
    for name, r in res.items():
        row = {"suite": "ratio", **_case_cols(c, name), "threads": 1, **r}
        rows.append(core.rate_columns(row, c.n_pairs, 1))
    log("ratio   " + " ".join(f"{k}:{v['time_median_s'] * 1e3:.2f}ms" for k, v in res.items()))
    return rows


def suite_compile(cfg, log) -> list[dict]:
    """Compile time per method: a fresh interpreter and an empty NUMBA_CACHE_DIR each,
    then a second interpreter on the same directory (load from cache, no recompile)."""
    rows = []
    for method in cfg["compile_methods"]:
        if cfg["quiet"]:
            core.wait_for_quiet(cfg["quiet"][0], cfg["quiet"][1], log)
        with tempfile.TemporaryDirectory(prefix="sphconv-numba-cache-") as cache:
            env = {"NUMBA_CACHE_DIR": cache}
            cold = core.run_worker(["compile", method], env)
            warm = core.run_worker(["compile", method], env)
        rows.append({"suite": "compile", "method": method, "kernel": "cubic_spline",
                     "layout": "cells", "eta": 3.0, "n": 1000,
                     "compile_s": cold["first_call_s"], "cache_load_s": warm["first_call_s"],
                     "import_s": cold["import_s"],
                     "windows_compile_s": cold["windows_first_call_s"],
                     "cold_cache_misses": cold["cache_misses"],
                     "warm_cache_hits": warm["cache_hits"],
                     "warm_cache_misses": warm["cache_misses"]})
        log(f"compile {method:9s} cold {cold['first_call_s']:6.2f} s, from cache "
            f"{warm['first_call_s']:.3f} s (misses {warm['cache_misses']})")
    return rows


def suite_memory(cfg, log) -> list[dict]:
    rows = []
    for method in cfg["memory_methods"]:
        for n in cfg["memory_n"]:
            m = core.run_worker(["memory", method, n, 3.0])
            rows.append({"suite": "memory", "method": method, "kernel": "cubic_spline",
                         "layout": "cells", "eta": 3.0, **m})
            log(f"memory  {method:9s} n=2^{int(np.log2(n)):<2d} "
                f"{m['bytes_per_particle']:6.2f} B/particle (kernel scratch "
                f"{m['kernel_bytes_per_particle']:.2f})")
    return rows


# ------------------------------------------------------------------------ run


def run_suites(cfg, log=print, subprocesses=True, only="all") -> pandas.DataFrame:
    """Run every suite of ``cfg`` (``only="1d"``: the 1D suites, ``"nd"``: those of
    benchmarks/nd.py, ``cfg["nd"]``); return the tidy table (one row per measurement)."""
    import pandas as pd

    started = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    load0 = core.load_average()
    t0 = time.perf_counter()
    rows = []
    if only != "nd":
        rows += suite_ratios(cfg, log)
        rows += suite_threads(cfg, log)
        rows += suite_n_sweep(cfg, log)
        rows += threads_api.suite_crossover(cfg, log)
        rows += threads_api.suite_paper_threads(cfg, log)
        rows += threads_api.suite_api_overhead(cfg, log)
        if subprocesses:
            rows += suite_memory(cfg, log)
            rows += suite_compile(cfg, log)
    if only != "1d" and cfg.get("nd"):
        rows += nd.run(cfg["nd"], log, subprocesses)
    info = core.machine_info()
    df = pd.DataFrame(rows)
    for k, v in info.items():
        df[k] = v
    df["mode"] = cfg["mode"]
    df["started_utc"] = started
    df["load_avg_start"] = load0
    df["load_avg_end"] = core.load_average()
    df["suite_wall_s"] = time.perf_counter() - t0
    return df


def write(df, out: Path, log=print) -> None:
    from . import report, report_nd

    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "bench.csv", index=False)
    df.to_parquet(out / "bench.parquet", index=False)
    one_d = df[~df.suite.isin(nd.SUITES)]
    if len(one_d):
        report.figures(one_d, out)
    report_nd.figures(df, out, report._save)
    (out / "targets.md").write_text(report_nd.document(df, report.targets_markdown))
    detail = report_nd.detail_markdown(df)
    if detail:
        (out / "nd.md").write_text(detail)
    log(f"wrote {out}/bench.csv, bench.parquet, targets.md and figures")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.run", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small sizes, under a minute (CI)")
    ap.add_argument("--out", type=Path, default=None, help="output directory")
    ap.add_argument("--only", choices=("all", "1d", "nd"), default="all",
                    help="run only the 1D suites or only the d = 2, 3 ones (the rows of "
                         "the others are kept from OUT/bench.parquet)")
    ap.add_argument("--nd", action="append", default=[], metavar="KEY=JSON",
                    help="override a key of the nd config (benchmarks/nd.py), e.g. --nd "
                         "'dims=[3]' --nd 'etas=[2.0]'; repeatable")
    args = ap.parse_args(argv)
    cfg = quick_config() if args.quick else full_config()
    if args.nd:
        cfg["nd"] = nd.override(cfg["nd"], args.nd)
    out = args.out or cfg["out"]

    def log(msg):
        print(msg, flush=True)

    df = run_suites(cfg, log, only=args.only)
    if args.only != "all":
        df = nd.merge_previous(df, out, log)
    write(df, out, log)
    return 0


if __name__ == "__main__":
    sys.exit(main())
