"""Suites of issue 11: the serial/parallel crossover, the paper's cases at the default
thread count, and the API's own overhead.

* ``crossover``: every method at eta = 3, N from ``cfg["crossover_n"]``, timed three
  ways in interleaved samples: the routine forced to one thread, forced to all threads,
  and as sphconv runs it (``auto``: ``sphconv.api.BoundCall``, serial below
  ``sphconv.threads.PARALLEL_MIN_S``).  Where "all threads" first beats "1 thread" is
  the measured crossover.
* ``paper_threads``: every case of configs/paper.toml (method, eta, dx), timed as a
  study times it (``auto``, default thread count) against one thread.  The target: no
  case above 1.2x its one-thread time.
* ``api_overhead``: per method and N, the whole ``sphconv.gradient`` call (validation,
  neighbour windows, allocation, the routine), ``run_prepared`` on a ``Prepared``
  (field check and allocation), ``run_prepared(..., out=res)`` (field check only) and
  the bound routine alone.  The target: the whole call at most 1.25x the routine.
"""
from __future__ import annotations

import numpy as np

from . import core

VARIANTS = ("1 thread", "all threads", "auto")


def _row(suite, c: core.BenchCase, method, variant, threads, r) -> dict:
    row = {"suite": suite, "method": method, "kernel": c.kernel, "layout": c.layout,
           "eta": c.eta, "n": c.n, "n_pairs": c.n_pairs, "variant": variant,
           "threads": threads, **r}
    return core.rate_columns(row, c.n_pairs, max(1, threads))


def suite_crossover(cfg, log) -> list[dict]:
    """One-thread, all-thread and automatic times against N for every method."""
    import numba
    import sphconv
    from sphconv.methods import METHODS

    tmax = numba.config.NUMBA_NUM_THREADS
    rows = []
    for method in cfg["methods"]:
        meth = METHODS[method]
        for n in cfg["crossover_n"]:
            c = core.make_case("cells", 3.0, n)
            bound, _ = sphconv.api.bind(method, c.prepared, c.f, out=c.out)
            fns = {"1 thread": core.with_threads(1, lambda: core.call(meth, c)),
                   "all threads": core.with_threads(tmax, lambda: core.call(meth, c)),
                   "auto": bound}
            res = core.measure(fns, cfg["min_repeats"], cfg["crossover_budget_s"],
                               cfg["quiet"], log, cfg["min_sample_s"])
            used = {"1 thread": 1, "all threads": tmax, "auto": bound.threads}
            rows += [_row("crossover", c, method, v, used[v], res[v]) for v in VARIANTS]
            t1, tn = res["1 thread"]["time_median_s"], res["all threads"]["time_median_s"]
            log(f"crossover {method:9s} n={n:<8d} 1t {t1 * 1e6:10.1f} us  {tmax}t "
                f"{tn * 1e6:10.1f} us  auto({bound.threads}t) "
                f"{res['auto']['time_median_s'] * 1e6:10.1f} us")
    return rows


def _paper_cases(cfg):
    """The unique (method, eta, dx, function) of the paper study, coarse to fine."""
    from sphconv.config.load import load_study
    from sphconv.run.study import expand

    study = load_study(core.ROOT / "configs" / "paper.toml")
    _, unique = expand(study)
    cases = sorted(unique, key=lambda c: (c.method, c.eta, -c.dx, c.function))
    return cases[::cfg.get("paper_stride", 1)]


def suite_paper_threads(cfg, log) -> list[dict]:
    """Every case of configs/paper.toml as a study times it against one thread."""
    import sphconv
    from sphconv.methods import METHODS
    from sphconv.particles import make_particles

    rows = []
    for case in _paper_cases(cfg):
        x, vol = make_particles(case.layout, *case.lo_hi, case.dx)
        prep = sphconv.prepare(x, vol, case.h, case.kernel)
        f, _ = case.field()(prep.x)
        c = core.BenchCase(prep, f, prep.new_result(), case.layout, case.eta, case.kernel)
        meth = METHODS[case.method]
        bound, _ = sphconv.api.bind(case.method, prep, f, case.cond_limit, out=c.out)
        fns = {"1 thread": core.with_threads(1, lambda: core.call(meth, c, case.cond_limit)),
               "auto": bound}
        res = core.measure(fns, cfg["min_repeats"], cfg["paper_budget_s"], cfg["quiet"], log,
                           cfg["min_sample_s"])
        ratio = res["auto"]["time_median_s"] / res["1 thread"]["time_median_s"]
        for v, t in (("1 thread", 1), ("auto", bound.threads)):
            row = _row("paper_threads", c, case.method, v, t, res[v])
            row["ratio_to_1_thread"] = ratio if v == "auto" else 1.0
            row["dx"] = case.dx
            rows.append(row)
    worst = max((r for r in rows if r["variant"] == "auto"), key=lambda r: r["ratio_to_1_thread"])
    log(f"paper_threads {len(rows) // 2} cases, worst auto/1-thread "
        f"{worst['ratio_to_1_thread']:.2f} ({worst['method']} eta={worst['eta']:g} n={worst['n']})")
    return rows


def suite_api_overhead(cfg, log) -> list[dict]:
    """The whole public call against its routine, per method, N and eta."""
    import sphconv

    rows = []
    for eta in cfg["overhead_eta"]:
        for n in cfg["overhead_n"]:
            c = core.make_case("cells", eta, n)
            p = c.prepared
            x, vol, h = p.x.copy(), p.volume.copy(), p.h
            for method in cfg["methods"]:
                bound, res_out = sphconv.api.bind(method, p, c.f, out=c.out)
                fns = {
                    "routine": bound,
                    "gradient": lambda m=method, c=c: sphconv.gradient(m, x, vol, c.f, h),
                    "run_prepared": lambda m=method, c=c: sphconv.run_prepared(m, p, c.f),
                    "run_prepared_out": lambda m=method, c=c: sphconv.run_prepared(m, p, c.f,
                                                                              out=res_out),
                }
                res = core.measure(fns, cfg["min_repeats"], cfg["overhead_budget_s"],
                                   cfg["quiet"], log, cfg["min_sample_s"])
                base = res["routine"]["time_median_s"]
                for v, r in res.items():
                    row = _row("api_overhead", c, method, v, bound.threads, r)
                    row["ratio_to_routine"] = r["time_median_s"] / base
                    rows.append(row)
                log(f"api_overhead {method:9s} eta={eta:g} n={n:<8d} routine "
                    f"{base * 1e3:8.3f} ms, gradient x{res['gradient']['time_median_s'] / base:.2f}"
                    f", run_prepared(out=) x{res['run_prepared_out']['time_median_s'] / base:.2f}")
            del c
    return rows


def crossover_n(df, method) -> float:
    """Smallest N from which "all threads" beats "1 thread" at every larger N (NaN: never)."""
    d = df[(df.suite == "crossover") & (df.method == method)]
    t1 = d[d.variant == "1 thread"].set_index("n").time_median_s
    tn = d[d.variant == "all threads"].set_index("n").time_median_s
    common = t1.index.intersection(tn.index).sort_values()
    wins = np.asarray([tn[n] < t1[n] for n in common])
    for i in range(len(common)):
        if wins[i:].all():
            return float(common[i])
    return float("nan")
