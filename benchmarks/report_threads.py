"""Figures, tables and target rows of the issue-11 suites (benchmarks/threads_api.py)
and of the cold compile time, drawn from the tidy benchmark table only."""
from __future__ import annotations

from pathlib import Path

import numpy as np

TARGETS = {
    "paper_auto_over_1": 1.2,   # every paper case at the default threads <= 1.2x one thread
    "large_speedup": 1.7,       # at large N, all threads >= 1.7x faster (2 cores)
    "api_over_routine": 1.25,   # sphconv.gradient <= 1.25x its routine at N >= 1e5
    "compile_s": 5.0,           # cold compile of one method's first call
}
API_MIN_N = 100_000


def target_rows(df, at_least, at_most) -> None:
    """Add this module's targets through the callbacks of ``report.targets_rows``."""
    pt = df[(df.suite == "paper_threads") & (df.variant == "auto")]
    if len(pt):
        w = pt.loc[pt.ratio_to_1_thread.idxmax()]
        at_most("every configs/paper.toml case: default threads against 1 thread (x)",
                float(w.ratio_to_1_thread), TARGETS["paper_auto_over_1"], "x",
                f"worst of {len(pt)}: {w.method} eta={w.eta:g} N={int(w.n)}, "
                f"{int(w.threads)} thread(s) used; median "
                f"{float(pt.ratio_to_1_thread.median()):.2f}")
    cx = df[df.suite == "crossover"]
    if len(cx):
        n_big = int(cx.n.max())
        big = cx[cx.n == n_big]
        sp = {}
        for m, g in big.groupby("method", sort=False):
            t = g.set_index("variant").time_median_s
            sp[m] = float(t["1 thread"] / t["auto"])
        worst = min(sp, key=sp.get)
        at_least(f"all methods at N={n_big}: default threads against 1 (worst: {worst})",
                 sp[worst], TARGETS["large_speedup"], "x",
                 ", ".join(f"{m} {v:.2f}" for m, v in sp.items()))
    ov = df[(df.suite == "api_overhead") & (df.variant == "gradient") & (df.n >= API_MIN_N)]
    if len(ov):
        w = ov.loc[ov.ratio_to_routine.idxmax()]
        at_most("sphconv.gradient against its routine, N >= 1e5, every method (x)",
                float(w.ratio_to_routine), TARGETS["api_over_routine"], "x",
                f"worst: {w.method} eta={w.eta:g} N={int(w.n)}")
    co = df[df.suite == "compile"]
    if len(co):
        w = co.loc[co.compile_s.idxmax()]
        at_most("cold compile of a method's first call (s)", float(w.compile_s),
                TARGETS["compile_s"], " s", f"worst: {w.method}; " + ", ".join(
                    f"{m} {v:.1f}" for m, v in zip(co.method, co.compile_s)))


def tables(df) -> list[str]:
    """Markdown tables of the crossover and of the API overhead (the targets' detail)."""
    from .threads_api import crossover_n

    out = []
    cx = df[df.suite == "crossover"]
    if len(cx):
        from sphconv.threads import PARALLEL_MIN_S

        out += ["", "## Serial/parallel crossover (suite `crossover`, eta = 3)", "",
                "Median time of one evaluation forced to one thread, forced to all threads, "
                "and as sphconv runs it (`auto`: serial while the estimated one-thread time "
                f"is below {PARALLEL_MIN_S * 1e6:.0f} us, sphconv/threads.py).  Crossover: "
                "the smallest N from which all threads win at every larger N.", "",
                "| method | crossover N | one-thread time there | " + " | ".join(
                    f"N={n}" for n in sorted(set(cx.n))) + " |",
                "|---|---|---|" + "---|" * len(set(cx.n))]
        for m, g in cx.groupby("method", sort=False):
            nc = crossover_n(df, m)
            t1 = g[g.variant == "1 thread"].set_index("n").time_median_s
            there = f"{t1[nc] * 1e6:.0f} us" if np.isfinite(nc) else "-"
            cells = []
            for n in sorted(set(cx.n)):
                t = g[g.n == n].set_index("variant").time_median_s
                cells.append(f"{t['1 thread'] * 1e6:.3g} / {t['all threads'] * 1e6:.3g} / "
                             f"{t['auto'] * 1e6:.3g}")
            out.append(f"| {m} | {int(nc) if np.isfinite(nc) else 'never'} | {there} | "
                       + " | ".join(cells) + " |")
        out += ["", "Cells: microseconds, 1 thread / all threads / auto."]
    ov = df[df.suite == "api_overhead"]
    if len(ov):
        out += ["", "## The API's own overhead (suite `api_overhead`)", "",
                "Median time against the bound routine (`sphconv.api.bind`'s call: the "
                "routine with outputs preallocated), at the default thread count.", "",
                "| method | eta | N | routine | gradient | run_prepared | run_prepared(out=) |",
                "|---|---|---|---|---|---|---|"]
        for (m, eta, n), g in ov.groupby(["method", "eta", "n"], sort=False):
            t = g.set_index("variant")
            out.append(f"| {m} | {eta:g} | {int(n)} | {t.time_median_s['routine'] * 1e3:.3g} ms | "
                       + " | ".join(f"{t.ratio_to_routine[v]:.2f}x" for v in
                                    ("gradient", "run_prepared", "run_prepared_out")) + " |")
    return out


def figures(df, out: Path, save) -> list[Path]:
    made = []
    if len(df[df.suite == "crossover"]):
        made.append(_fig_crossover(df, out, save))
    if len(df[df.suite == "api_overhead"]):
        made.append(_fig_overhead(df[df.suite == "api_overhead"], out, save))
    return made


def _fig_crossover(df, out: Path, save) -> Path:
    import matplotlib.pyplot as plt

    from .threads_api import crossover_n

    cx = df[df.suite == "crossover"]
    methods = list(dict.fromkeys(cx.method))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for k, m in enumerate(methods):
        colour = f"C{k % 10}"
        g = cx[cx.method == m]
        for v, ls in (("1 thread", "-"), ("all threads", ":")):
            d = g[g.variant == v].sort_values("n")
            ax1.plot(d.n, d.time_median_s, ls=ls, color=colour, marker="o", ms=2.5,
                     label=f"{m}" if v == "1 thread" else None)
        t = {v: g[g.variant == v].set_index("n").time_median_s.sort_index() for v in
             ("1 thread", "all threads", "auto")}
        ax2.plot(t["auto"].index, t["auto"] / t["1 thread"], color=colour, marker="o", ms=2.5,
                 label=m)
        nc = crossover_n(df, m)
        if np.isfinite(nc):
            ax1.axvline(nc, color=colour, lw=0.6, alpha=0.5)
    ax1.set(xscale="log", yscale="log", xlabel="N particles", ylabel="time [s]",
            title="eta=3: 1 thread (solid) and all threads (dotted)")
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=7)
    ax2.axhline(1.2, ls="--", color="k", lw=1)
    ax2.axhline(1 / 1.7, ls=":", color="k", lw=1)
    ax2.set(xscale="log", yscale="log", xlabel="N particles",
            ylabel="auto time / one-thread time",
            title="as sphconv runs it (<= 1.2 at every N; 1/1.7 dotted)")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=7)
    return save(fig, out / "crossover.png")


def _fig_overhead(ov, out: Path, save) -> Path:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    labels, x = [], 0
    for (m, eta, n), g in ov.groupby(["method", "eta", "n"], sort=False):
        t = g.set_index("variant").ratio_to_routine
        for j, (v, c) in enumerate((("gradient", "C0"), ("run_prepared", "C1"),
                                    ("run_prepared_out", "C2"))):
            ax.bar(x + 0.27 * (j - 1), t[v], width=0.27, color=c,
                   label=v if x == 0 else None)
        labels.append(f"{m}\neta={eta:g}\nN=2^{int(np.log2(n))}")
        x += 1
    ax.axhline(1.25, ls="--", color="k", lw=1, label="target 1.25x")
    ax.set_xticks(range(len(labels)), labels, fontsize=5)
    ax.set(ylabel="time / routine time", title="whole call against the routine")
    ax.legend(fontsize=7)
    return save(fig, out / "api_overhead.png")
