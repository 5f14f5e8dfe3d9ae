"""Figures and the targets section of the d = 2, 3 suites (benchmarks/nd.py), drawn from
the tidy benchmark table only.

``markdown(df)`` is the section appended to targets.md: one table row per target of
issue 13 (target, measured, met, by how much), then the detail tables (rates and flops
per method, slopes, build, memory, compile).  ``figures(df, out, save)`` draws
``nd_pair_rate_vs_n.png``, ``nd_time_vs_n.png`` (with the fitted slopes),
``nd_speedup.png`` and ``nd_build.png``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

#: Issue 13's targets: one thread, N at the top of the range, pairs/s per core.
RATE_TARGETS = {
    "sph": {2: 2.5e8, 3: 2e8},
    "kgc": {2: 1.5e8, 3: 1.2e8},
    "rk1": {2: 8e7, 3: 6e7},
    "rk2_ig": {2: 6e7, 3: 2.5e7},
    "rk2": {2: 2.5e7, 3: 8e6},
}
TARGETS = {
    "build_ns": 60.0,          # cell-list build, ns per particle
    "bytes_3d": 250.0,         # peak memory per particle in 3D
    "speedup": 1.8,            # 2 threads against 1
    "slope_lo": 0.95,          # log time against log N
    "slope_hi": 1.10,
    "compile_s": 5.0,          # cold compile per method per dimension
}
#: Sizes from which the slope is fitted (the 1D suite's 2^14).
SLOPE_MIN_N = 2 ** 14


def _sel(df, suite):
    """The rows of ``suite``, ``dim`` as int (a float column once merged with 1D rows)."""
    d = df[df.suite == suite] if "suite" in df else df.iloc[0:0]
    if len(d) and "dim" in d:
        d = d.assign(dim=d.dim.astype(int))
    return d


def slopes(df, min_n=SLOPE_MIN_N) -> list[dict]:
    """Least-squares slopes of log(one-thread time) against log(N) and against
    log(n_pairs), per method, d and eta (N >= ``min_n``, at least 2 sizes)."""
    r = _sel(df, "nd_rates")
    r = r[(r.threads == 1) & (r.n >= min_n)]
    out = []
    for (m, d, eta), g in r.groupby(["method", "dim", "eta"], sort=False):
        if len(g) >= 2:
            lt = np.log(g.time_median_s.to_numpy(float))
            out.append({"method": m, "dim": int(d), "eta": float(eta),
                        "slope": float(np.polyfit(np.log(g.n.to_numpy(float)), lt, 1)[0]),
                        "slope_pairs": float(np.polyfit(np.log(g.n_pairs.to_numpy(float)),
                                                        lt, 1)[0]),
                        "n_min": int(g.n.min()), "n_max": int(g.n.max()), "sizes": len(g)})
    return out


def _row(name, required, measured, met, short=""):
    return {"target": name, "required": required, "measured": measured,
            "met": "yes" if met else "no", "shortfall": short}


def _at_least(name, v, target, unit="", detail=""):
    ok = v >= target
    short = "" if ok else f"missed by {100 * (1 - v / target):.0f}% (needs {target / v:.2f}x)"
    return _row(name, f">= {target:.3g}{unit}",
                f"{v:.3g}{unit}" + (f" ({detail})" if detail else ""), ok, short)


def _at_most(name, v, target, unit="", detail=""):
    ok = v <= target
    short = "" if ok else (f"missed by {100 * (v / target - 1):.0f}% (over by "
                           f"{v - target:.3g}{unit})")
    return _row(name, f"<= {target:.3g}{unit}",
                f"{v:.3g}{unit}" + (f" ({detail})" if detail else ""), ok, short)


def _top(r):
    """The one-thread rows at the largest N of each (d, eta)."""
    return r[(r.threads == 1) & r.top_n.astype(bool)]


def _gather_note(top, x) -> str:
    """", gather X% of the time" for the row ``x`` of ``top`` ("" without a gather row)."""
    g = top[(top.method == "gather") & (top.dim == x.dim) & (top.eta == x.eta)]
    if not len(g):
        return ""
    return f", gather {100 * float(g.time_median_s.iloc[0]) / x.time_median_s:.0f}% of the time"


def why_lines(df) -> list[str]:
    """What the table says about the missed rate targets: the gather's own rate (a floor
    under every method's time) and the candidates the stencil scans per pair."""
    r = _sel(df, "nd_rates")
    if not len(r):
        return []
    top = _top(r)
    g = top[top.method == "gather"]
    if not len(g):
        return []
    out = ["", "Reading the rate targets: every method first gathers its neighbours (the "
           "`gather` row: candidate scan, exact test, kernel and gradient values).  At the "
           "largest N the gather alone runs at " + "; ".join(
               f"{x.pairs_per_s_per_core:.3g} pairs/s ({int(x.dim)}D, eta={x.eta:g}, "
               f"{x.n_candidates / x.n_pairs:.1f} candidates scanned per pair)"
               for _, x in g.iterrows())
           + ".  A method runs at most about as fast as its gather (sph, sph_diff and kgc "
           "skip the kernel value w, a few flops per pair less), so a target well above the "
           "gather's rate is missed whatever the method's own sums cost.  The 3^d stencil "
           "of cells of edge "
           ">= R scans 3^d (edge/R)^d / (volume of the unit d-ball) times the support: "
           ">= 2.9 in 2D and >= 6.4 in 3D."]
    return out


def target_rows(df) -> list[dict]:
    """One dict per target of issue 13 found in ``df``."""
    rows = []
    r = _sel(df, "nd_rates")
    if len(r):
        top = _top(r)
        for m, per_d in RATE_TARGETS.items():
            for d, target in per_d.items():
                for eta in sorted(set(top.eta)):
                    g = top[(top.method == m) & (top.dim == d) & (top.eta == eta)]
                    if len(g):
                        x = g.iloc[0]
                        rows.append(_at_least(
                            f"{m} pairs/s per core, {d}D, eta={eta:g}, N={int(x.n)}, 1 thread",
                            float(x.pairs_per_s_per_core), target, "",
                            f"{x.ns_per_pair:.2f} ns/pair, {x.n_candidates / x.n_pairs:.1f} "
                            f"candidates/pair, {100 * x.peak_fraction:.1f}% of DP peak"
                            + _gather_note(top, x)))
        two = r[(r.threads > 1) & r.top_n.astype(bool)]
        for d in sorted(set(two.dim)):
            g = two[two.dim == d]
            w = g.loc[g.speedup.idxmin()]
            rows.append(_at_least(
                f"{int(w.threads)} threads against 1, {d}D, largest N, every method and eta "
                f"(worst: {w.method} eta={w.eta:g})", float(w.speedup), TARGETS["speedup"], "x",
                f"median {float(g.speedup.median()):.2f}"))
    sl = slopes(df)
    for d in sorted({s["dim"] for s in sl}):
        s = [v for v in sl if v["dim"] == d]
        lo, hi = min(s, key=lambda v: v["slope"]), max(s, key=lambda v: v["slope"])
        ok = TARGETS["slope_lo"] <= lo["slope"] and hi["slope"] <= TARGETS["slope_hi"]
        out_by = max(TARGETS["slope_lo"] - lo["slope"], hi["slope"] - TARGETS["slope_hi"])
        short = "" if ok else f"outside by {out_by:.3f}"
        rows.append(_row(f"slope of log time vs log N, {d}D, N >= {SLOPE_MIN_N}, every method "
                         "and eta", f"{TARGETS['slope_lo']} .. {TARGETS['slope_hi']}",
                         f"{lo['slope']:.3f} ({lo['method']} eta={lo['eta']:g}) .. "
                         f"{hi['slope']:.3f} ({hi['method']} eta={hi['eta']:g})", ok, short))
    b = _sel(df, "nd_build")
    b = b[b.method == "build"] if len(b) else b
    for d in sorted(set(b.dim)):
        g = b[(b.dim == d) & (b.n == b[b.dim == d].n.max())]
        w = g.loc[g.ns_per_particle.idxmax()]
        rows.append(_at_most(f"cell-list build, {d}D, N={int(w.n)} (ns/particle, worst eta)",
                             float(w.ns_per_particle), TARGETS["build_ns"], " ns",
                             ", ".join(f"eta={e:g}: {v:.1f}" for e, v in
                                       zip(g.eta, g.ns_per_particle))))
    me = _sel(df, "nd_memory")
    for _, x in me[me.dim == 3].iterrows() if len(me) else []:
        rows.append(_at_most(
            f"peak memory, 3D, N={int(x.n)}, {x.method} (bytes/particle)",
            float(x.bytes_per_particle), TARGETS["bytes_3d"], " B",
            f"inputs x, vol, f {x.inputs_bytes_per_particle:.0f}, prepare + bind + one "
            f"evaluation {x.engine_bytes_per_particle:.0f}, the evaluation alone "
            f"{x.kernel_bytes_per_particle:.1f}; no pair list"))
    co = _sel(df, "nd_compile")
    for d in sorted(set(co.dim)):
        g = co[co.dim == d]
        w = g.loc[g.compile_s.idxmax()]
        rows.append(_at_most(f"cold compile per method, {d}D (s, worst: {w.method})",
                             float(w.compile_s), TARGETS["compile_s"], " s",
                             ", ".join(f"{m} {v:.1f}" for m, v in zip(g.method, g.compile_s))))
    return rows


def markdown(df) -> str:
    """The targets.md section of the nd suites ("" if ``df`` has none)."""
    from .nd import SUITES

    nd = df[df.suite.isin(SUITES)] if "suite" in df else df.iloc[0:0]
    if not len(nd):
        return ""
    first = nd.iloc[0]
    mode = first.get("nd_mode", "?")
    load = first.get("load_avg_start", float("nan"))
    lines = ["", "## Two and three dimensions: the cells engine (issue 13, `benchmarks/nd.py`)",
             "", f"Measured {first.get('started_utc', '?')} ({mode} mode), commit "
             f"{first.get('git_commit', '?')}, load average {load:.2f} at start.  Nodes "
             "lattice on [0, 1]^d, cubic spline (support 2h), h = eta dx; the bound call of "
             "`sphconv.api.bind` (routine + copy of f into cell order), median of calibrated "
             "interleaved repeats after a warm-up; n_pairs exact (self included).", ""]
    if mode != "full":
        lines += [f"**{mode} mode: sizes are far below the targets'; a smoke test, not a "
                  "measurement of the targets.**", ""]
    lines += ["| target | required | measured | met | shortfall |",
              "| --- | --- | --- | --- | --- |"]
    lines += [f"| {r['target']} | {r['required']} | {r['measured']} | {r['met']} | "
              f"{r['shortfall']} |" for r in target_rows(df)]
    lines += why_lines(df)
    timed = nd[nd.suite.isin(["nd_rates", "nd_build"])]
    if "foreign_cpu_cores" in timed and timed.foreign_cpu_cores.notna().any():
        lines += ["", f"Other processes used at most {timed.foreign_cpu_cores.max():.2f} cores "
                      f"(median {timed.foreign_cpu_cores.median():.2f}) during the timed repeats "
                      "(column `foreign_cpu_cores`; `cpu_median_s / time_median_s` shows how many "
                      "cores a 2-thread row really got)."]
    lines += _summary_table(df)
    lines += ["", "Per method: rates, flops, fractions of the peak, the gather's share, slopes, "
              "build, memory and compile times in `nd.md` beside this file."]
    return "\n".join(lines) + "\n"


def detail_markdown(df) -> str:
    """nd.md: the detail tables of the nd suites ("" if ``df`` has none)."""
    from .nd import FLOPS, SUITES

    nd = df[df.suite.isin(SUITES)] if "suite" in df else df.iloc[0:0]
    if not len(nd):
        return ""
    first = nd.iloc[0]
    lines = ["# Two and three dimensions: detail of the nd suites", "",
             f"Generated by `python -m benchmarks.run` from `bench.csv` "
             f"({first.get('nd_mode', '?')} mode, {first.get('started_utc', '?')}, commit "
             f"{first.get('git_commit', '?')}); the targets are in `targets.md`."]
    lines += _rates_table(df) + _flops_table(FLOPS) + _slopes_table(df) + _memory_table(df)
    lines += _compile_table(df)
    lines = [line[1:] if line.startswith("### ") else line for line in lines]
    return "\n".join(lines) + "\n"


def _summary_table(df) -> list[str]:
    """Pairs/s per core of every method at the largest N, one thread, per (d, eta)."""
    r = _sel(df, "nd_rates")
    if not len(r):
        return []
    top = _top(r)
    keys = sorted(set(zip(top.dim, top.eta)))
    t = top.set_index(["method", "dim", "eta"])
    n_top = {(d, e): int(g.n.iloc[0]) for (d, e), g in top.groupby(["dim", "eta"])}
    out = ["", "Pairs/s per core at the largest N, one thread (GF/s and % of one core's DP "
           "peak in brackets):", "",
           "| method | " + " | ".join(f"{d}D eta={e:g}, N={n_top[d, e]}" for d, e in keys)
           + " |",
           "|---|" + "---|" * len(keys)]
    for m in dict.fromkeys(top.method):
        cells = []
        for d, e in keys:
            if (m, d, e) in t.index:
                x = t.loc[(m, d, e)]
                cells.append(f"{x.pairs_per_s_per_core:.3g} ({x.gflops_per_s:.2f}, "
                             f"{100 * x.peak_fraction:.1f}%)")
            else:
                cells.append("-")
        out.append(f"| {m} | " + " | ".join(cells) + " |")
    return out


def document(df, targets_markdown) -> str:
    """The whole targets.md: the 1D report (``report.targets_markdown``) of the rows of
    the other suites, as it is without the nd suites, then ``markdown(df)``."""
    from .nd import SUITES

    one_d = df[~df.suite.isin(SUITES)]
    head = targets_markdown(one_d) if len(one_d) else "# Performance targets\n"
    return head + markdown(df)


def _rates_table(df) -> list[str]:
    from .nd import FLOPS

    r = _sel(df, "nd_rates")
    if not len(r):
        return []
    top = _top(r)
    x0 = top.iloc[0]
    out = ["", "### Rates at the largest N (suite `nd_rates`)", "",
           f"One thread unless stated; `spread` is (max - min) / median of the repeats.  Peak "
           f"(derived, not measured): {x0.peak_isa}, {x0.peak_ghz:.2f} GHz (/proc/cpuinfo) x "
           f"{int(x0.peak_flops_per_cycle)} DP flops/cycle = {x0.peak_gflops_core:.1f} GF/s per "
           f"core, {x0.peak_gflops_machine:.1f} GF/s for {int(x0.peak_cores)} cores; the "
           f"ceiling of scalar code without FMA (fastmath off) is {x0.scalar_gflops_core:.1f} "
           "GF/s per core.  flops/pair: all the call's flops (candidate scan and per-particle "
           "finish included) over n_pairs; `% flops in scan`: the share of the candidate scan "
           "(3 d flops per stencil candidate, most of them outside the support).  `gather` is "
           "`kernel_sum_nd`: the engine's neighbour gather (candidate scan, exact test, kernel "
           "and gradient values) with a one-sum body, what every method pays before its own "
           "sums; `gather share` is its time over the method's (the first split of a "
           "profile: the rest is the method's sums and per-particle solve).", "",
           "| d | eta | method | N | pairs/particle | candidates/pair | time [s] | spread | "
           "pairs/s/core | ns/pair | flops/pair | % flops in scan | gather share | GF/s | "
           "% DP peak | % scalar | 2-thread time [s] | speed-up |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    gt = {(x.dim, x.eta): x.time_median_s for _, x in top[top.method == "gather"].iterrows()}
    two = r[(r.threads > 1) & r.top_n.astype(bool)].set_index(["method", "dim", "eta"])
    for _, x in top.iterrows():
        key = (x.method, x.dim, x.eta)
        t2 = (f"{two.time_median_s[key]:.3g} | {two.speedup[key]:.2f}x" if key in two.index
              else "- | -")
        spread = (x.time_max_s - x.time_min_s) / x.time_median_s
        scan = FLOPS[x.method, int(x.dim)][0] * x.n_candidates / x.flops if (
            x.method, int(x.dim)) in FLOPS else np.nan
        out.append(f"| {int(x.dim)} | {x.eta:g} | {x.method} | {int(x.n)} | "
                   f"{x.n_pairs / x.n:.1f} | {x.n_candidates / x.n_pairs:.2f} | "
                   f"{x.time_median_s:.3g} | {100 * spread:.0f}% | {x.pairs_per_s_per_core:.3g} | "
                   f"{x.ns_per_pair:.2f} | {x.flops / x.n_pairs:.0f} | {100 * scan:.0f} | "
                   f"{100 * gt.get((x.dim, x.eta), np.nan) / x.time_median_s:.0f}% | "
                   f"{x.gflops_per_s:.2f} | {100 * x.peak_fraction:.1f} | "
                   f"{100 * x.scalar_fraction:.0f} | {t2} |")
    return out


def _flops_table(flops) -> list[str]:
    out = ["", "Flops counted from the code (benchmarks/nd.py, `FLOPS`: how), m = 1: per "
           "candidate of the stencil / per accepted pair / per particle.", "",
           "| method | 2D | 3D |", "|---|---|---|"]
    for m in dict.fromkeys(k[0] for k in flops):
        out.append(f"| {m} | " + " | ".join(
            "{:g} / {:g} / {:g}".format(*flops[m, d]) if (m, d) in flops else "-"
            for d in (2, 3)) + " |")
    return out


def _slopes_table(df) -> list[str]:
    sl = slopes(df)
    if not sl:
        return []
    out = ["", f"### Time against N (one thread, N >= {SLOPE_MIN_N})", "",
           "Slope of log time against log N, and against log n_pairs (pairs per particle "
           "grow with N near the faces of the box: in 3D a layer 2h thick holds a large "
           "share of the particles at these sizes).", "",
           "| d | eta | method | slope vs N | slope vs n_pairs | N range | sizes |",
           "|---|---|---|---|---|---|---|"]
    for s in sl:
        out.append(f"| {s['dim']} | {s['eta']:g} | {s['method']} | {s['slope']:.3f} | "
                   f"{s['slope_pairs']:.3f} | {s['n_min']} .. {s['n_max']} | {s['sizes']} |")
    b = _sel(df, "nd_build")
    if len(b):
        out += ["", "### Cell-list build (suite `nd_build`)", "",
                "ns per particle of `CellList.build` (lattice in its input order, and shuffled) "
                "and of the whole `sphconv.api.prepare` (validation, build, volumes in cell "
                "order), one thread.", "",
                "| d | eta | N | cells | build [ns/particle] | build, shuffled input | prepare |",
                "|---|---|---|---|---|---|---|"]
        for (d, eta, n), g in b.groupby(["dim", "eta", "n"], sort=True):
            v = g.set_index("method").ns_per_particle
            out.append(f"| {int(d)} | {eta:g} | {int(n)} | {int(g.n_cells.iloc[0])} | "
                       f"{v.get('build', np.nan):.1f} | {v.get('build_shuffled', np.nan):.1f} | "
                       f"{v.get('prepare', np.nan):.1f} |")
    return out


def _memory_table(df) -> list[str]:
    me = _sel(df, "nd_memory")
    if not len(me):
        return []
    out = ["", "### Peak memory (suite `nd_memory`, a fresh interpreter per row)", "",
           "Peak RSS above the baseline of an interpreter that already ran the method once "
           "(glibc set to map every block >= 64 kB fresh), over N.", "",
           "| d | method | eta | N | whole [B/particle] | inputs x, vol, f | prepare + bind + "
           "evaluation | evaluation alone |", "|---|---|---|---|---|---|---|---|"]
    for _, x in me.iterrows():
        out.append(f"| {int(x.dim)} | {x.method} | {x.eta:g} | {int(x.n)} | "
                   f"{x.bytes_per_particle:.1f} | {x.inputs_bytes_per_particle:.1f} | "
                   f"{x.engine_bytes_per_particle:.1f} | {x.kernel_bytes_per_particle:.1f} |")
    return out


def _compile_table(df) -> list[str]:
    co = _sel(df, "nd_compile")
    if not len(co):
        return []
    out = ["", "### Cold compile (suite `nd_compile`)", "",
           "First evaluation in a fresh interpreter with an empty NUMBA_CACHE_DIR (its CPU "
           "time beside it), and in a second one on the same directory.  rk1 and rk2 share "
           "one routine (`rk_nd`), rk1_ig and rk2_ig another (`rk_ig_nd`): each is compiled "
           "once per dimension, whichever method comes first.", "",
           "| d | method | cold [s] | cold CPU [s] | from cache [s] | cache misses then | "
           "first prepare [s] |", "|---|---|---|---|---|---|---|"]
    for _, x in co.iterrows():
        out.append(f"| {int(x.dim)} | {x.method} | {x.compile_s:.2f} | {x.compile_cpu_s:.2f} | "
                   f"{x.cache_load_s:.3f} | {int(x.warm_cache_misses)} | "
                   f"{x.prepare_compile_s:.2f} |")
    return out


# ----------------------------------------------------------------------- figures


def figures(df, out: Path, save) -> list[Path]:
    """Draw the nd figures whose suites are in ``df``; return the files written."""
    made = []
    r = _sel(df, "nd_rates")
    if len(r):
        made += [_fig_rates(r, out, save), _fig_time(df, r, out, save),
                 _fig_speedup(r, out, save)]
    b = _sel(df, "nd_build")
    if len(b):
        made.append(_fig_build(b, out, save))
    return made


def _fig_rates(r, out, save):
    import matplotlib.pyplot as plt

    one = r[r.threads == 1]
    dims = sorted(set(one.dim))
    fig, axes = plt.subplots(1, len(dims), figsize=(6 * len(dims), 4.5), squeeze=False)
    for ax, d in zip(axes[0], dims):
        for k, m in enumerate(dict.fromkeys(one.method)):
            for eta, ls in zip(sorted(set(one.eta)), ("-", ":", "--")):
                g = one[(one.dim == d) & (one.method == m) & (one.eta == eta)].sort_values("n")
                ax.plot(g.n, g.pairs_per_s_per_core, ls=ls, marker="o", ms=2.5,
                        color=f"C{k % 10}", label=f"{m} eta={eta:g}")
            if m in RATE_TARGETS:
                ax.axhline(RATE_TARGETS[m][d], color=f"C{k % 10}", lw=0.7, alpha=0.6)
        ax.set(xscale="log", yscale="log", xlabel="N particles",
               ylabel="pair evaluations / s, one thread",
               title=f"{d}D nodes, cubic spline (thin lines: targets)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
    return save(fig, Path(out) / "nd_pair_rate_vs_n.png")


def _fig_time(df, r, out, save):
    import matplotlib.pyplot as plt

    sl = {(s["method"], s["dim"], s["eta"]): s["slope"] for s in slopes(df)}
    one = r[r.threads == 1]
    dims, etas = sorted(set(one.dim)), sorted(set(one.eta))
    fig, axes = plt.subplots(len(dims), len(etas), figsize=(5.5 * len(etas), 4 * len(dims)),
                             squeeze=False)
    for i, d in enumerate(dims):
        for j, eta in enumerate(etas):
            ax = axes[i][j]
            for m, g in one[(one.dim == d) & (one.eta == eta)].groupby("method", sort=False):
                g = g.sort_values("n")
                s = sl.get((m, d, eta))
                ax.errorbar(g.n, g.time_median_s, yerr=[g.time_median_s - g.time_min_s,
                                                         g.time_max_s - g.time_median_s],
                            marker="o", ms=2.5, capsize=2,
                            label=f"{m} (slope {s:.2f})" if s is not None else m)
            ax.set(xscale="log", yscale="log", xlabel="N particles", ylabel="time [s]",
                   title=f"{d}D, eta={eta:g}, one thread")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=6)
    return save(fig, Path(out) / "nd_time_vs_n.png")


def _fig_speedup(r, out, save):
    import matplotlib.pyplot as plt

    two = r[(r.threads > 1) & r.top_n.astype(bool)]
    fig, ax = plt.subplots(figsize=(8, 4))
    keys = sorted(set(zip(two.dim, two.eta)))
    methods = list(dict.fromkeys(two.method))
    width = 0.8 / max(1, len(keys))
    for k, (d, eta) in enumerate(keys):
        g = two[(two.dim == d) & (two.eta == eta)].set_index("method")
        ax.bar(np.arange(len(methods)) + (k - (len(keys) - 1) / 2) * width,
               [g.speedup.get(m, np.nan) for m in methods], width=width,
               label=f"{int(d)}D eta={eta:g}, N={int(g.n.iloc[0])}")
    ax.axhline(TARGETS["speedup"], ls="--", color="k", lw=1, label="target 1.8x")
    ax.set_xticks(range(len(methods)), methods, rotation=30)
    ax.set(ylabel="1-thread time / 2-thread time", title="thread scaling at the largest N")
    ax.legend(fontsize=7)
    return save(fig, Path(out) / "nd_speedup.png")


def _fig_build(b, out, save):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for (what, d, eta), g in b.groupby(["method", "dim", "eta"], sort=True):
        g = g.sort_values("n")
        ls = {"build": "-", "build_shuffled": "--"}.get(what, ":")
        ax.plot(g.n, g.ns_per_particle, marker="o", ms=3, ls=ls,
                label=f"{what} {int(d)}D eta={eta:g}")
    ax.axhline(TARGETS["build_ns"], ls="--", color="k", lw=1, label="target (build)")
    ax.set(xscale="log", xlabel="N particles", ylabel="ns per particle",
           title="cell-list build and prepare")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6)
    return save(fig, Path(out) / "nd_build.png")
