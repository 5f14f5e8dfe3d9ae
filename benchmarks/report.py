"""Figures and the targets table, drawn from the tidy benchmark table only."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import report_threads

TARGETS = {
    "numpy_ratio": 25.0,      # rk2 at least 25x faster than the NumPy reference
    "rk2_over_sph": 3.0,      # rk2 at most 3x slower than sph
    "rate_rk2": 1.2e8,        # pair evaluations per second per core
    "rate_sph": 4.0e8,
    "thread_speedup": 1.7,    # all cores against one, on 2 cores
    "slope_lo": 0.95,         # log time against log N, N >= 2^14
    "slope_hi": 1.10,
    "bytes_per_particle": 64.0,
}
SLOPE_MIN_N = 2 ** 14


def _pow2(n) -> str:
    k = np.log2(n)
    return f"2^{int(k)}" if float(k).is_integer() else str(int(n))


def slopes(df, eta=3.0, min_n=SLOPE_MIN_N) -> dict:
    """Least-squares slope of log(median time) against log(N), per method."""
    d = df[(df.suite == "n_sweep") & (df.eta == eta) & (df.n >= min_n)]
    out = {}
    for method, g in d.groupby("method"):
        if len(g) >= 2:
            out[method] = float(np.polyfit(np.log(g.n), np.log(g.time_median_s), 1)[0])
    return out


def _one(d, **eq):
    for k, v in eq.items():
        d = d[d[k] == v]
    return d.iloc[0] if len(d) else None


def _fmt_rate(v):
    return f"{v:.3g}"


def targets_rows(df) -> list[dict]:
    """One dict per target: target, measured, met, shortfall (text)."""
    rows = []
    T = TARGETS

    def at_least(name, measured, target, unit="", detail=""):
        met = measured >= target
        short = "" if met else (f"missed by {100 * (1 - measured / target):.0f}% "
                                f"(needs {target / measured:.2f}x)")
        rows.append({"target": name, "required": f">= {target:g}{unit}",
                     "measured": f"{measured:.3g}{unit}" + (f" ({detail})" if detail else ""),
                     "met": "yes" if met else "no", "shortfall": short})

    def at_most(name, measured, target, unit="", detail=""):
        met = measured <= target
        short = "" if met else (f"missed by {100 * (measured / target - 1):.0f}% "
                                f"(over by {measured - target:.3g}{unit})")
        rows.append({"target": name, "required": f"<= {target:g}{unit}",
                     "measured": f"{measured:.3g}{unit}" + (f" ({detail})" if detail else ""),
                     "met": "yes" if met else "no", "shortfall": short})

    r = df[df.suite == "ratio"]
    if len(r):
        t = {m: float(g.time_median_s.iloc[0]) for m, g in r.groupby("method")}
        n = _pow2(int(r.n.iloc[0]))
        at_least(f"rk2 vs vectorised NumPy rk2, N={n}, eta=3, 1 thread (x faster)",
                 t["rk2_numpy"] / t["rk2"], T["numpy_ratio"], "x",
                 f"{t['rk2_numpy'] * 1e3:.1f} ms vs {t['rk2'] * 1e3:.2f} ms")
        at_most("rk2 vs sph, same case, both jitted (x slower)", t["rk2"] / t["sph"],
                T["rk2_over_sph"], "x", f"{t['rk2'] * 1e3:.2f} ms vs {t['sph'] * 1e3:.2f} ms")
    th = df[df.suite == "threads"]
    if len(th):
        n = _pow2(int(th.n.iloc[0]))
        for m, key in (("rk2", "rate_rk2"), ("sph", "rate_sph")):
            row = _one(th, method=m, threads=1)
            if row is not None:
                at_least(f"{m} pair evaluations per second per core, N={n}, eta=3",
                         float(row.pairs_per_s_per_core), T[key], "",
                         f"1 thread, {row.ns_per_pair:.2f} ns/pair")
        tmax = int(th.threads.max())
        if tmax > 1:
            sp = {m: float(_one(th, method=m, threads=tmax).speedup)
                  for m in sorted(set(th.method))}
            worst = min(sp, key=sp.get)
            for m in [x for x in ("rk2", "sph") if x in sp]:
                at_least(f"{m}: {tmax} threads against 1, N={n}", sp[m], T["thread_speedup"], "x")
            at_least(f"all methods: {tmax} threads against 1, N={n} (worst: {worst})",
                     sp[worst], T["thread_speedup"], "x",
                     ", ".join(f"{m} {v:.2f}" for m, v in sp.items()))
    sl = slopes(df)
    if sl:
        for m in [x for x in ("rk2", "sph") if x in sl]:
            v = sl[m]
            ok = T["slope_lo"] <= v <= T["slope_hi"]
            rows.append({"target": f"{m}: slope of log time vs log N, N >= 2^14, eta=3",
                         "required": f"{T['slope_lo']} .. {T['slope_hi']}",
                         "measured": f"{v:.3f}", "met": "yes" if ok else "no",
                         "shortfall": "" if ok else
                         f"outside by {min(abs(v - T['slope_lo']), abs(v - T['slope_hi'])):.3f}"})
        lo_m, hi_m = min(sl, key=sl.get), max(sl, key=sl.get)
        ok = T["slope_lo"] <= sl[lo_m] and sl[hi_m] <= T["slope_hi"]
        rows.append({"target": "all methods: slope of log time vs log N, N >= 2^14, eta=3",
                     "required": f"{T['slope_lo']} .. {T['slope_hi']}",
                     "measured": f"{sl[lo_m]:.3f} ({lo_m}) .. {sl[hi_m]:.3f} ({hi_m})",
                     "met": "yes" if ok else "no",
                     "shortfall": "" if ok else "see time_vs_n.png"})
    mem = df[(df.suite == "memory") & (df.method == "rk2")]
    if len(mem):
        row = mem.sort_values("n").iloc[-1]
        at_most(f"rk2 peak memory above baseline, N={_pow2(int(row.n))}, eta=3 "
                f"(bytes/particle)", float(row.bytes_per_particle), T["bytes_per_particle"],
                "", f"whole public pipeline; the jitted evaluation itself adds "
                    f"{row.kernel_bytes_per_particle:.2f}")
    report_threads.target_rows(df, at_least, at_most)
    return rows


def targets_markdown(df) -> str:
    mode = str(df["mode"].iloc[0]) if "mode" in df else "?"
    first = df.iloc[0]
    lines = [
        "# Performance targets",
        "",
        f"Generated by `python -m benchmarks.run` ({mode} mode) from `bench.csv`; "
        f"commit {first.get('git_commit', '?')}, {first.get('started_utc', '?')}.",
        f"Machine: {first.get('cpu_model', '?')}, {first.get('n_cpus', '?')} CPUs, "
        f"Python {first.get('python', '?')}, NumPy {first.get('numpy', '?')}, Numba "
        f"{first.get('numba', '?')}, llvmlite {first.get('llvmlite', '?')}, threading layer "
        f"{first.get('threading_layer', '?')}; load average {first.get('load_avg_start', float('nan')):.2f} "
        f"at start, {first.get('load_avg_end', float('nan')):.2f} at end (the machine is shared).",
        "Times are medians of interleaved samples after a warm-up, each sample a loop "
        "calibrated to last at least 10 ms (see benchmarks/core.py).",
        "",
    ]
    if mode != "full":
        lines += [f"**{mode} mode: sizes are smaller than the targets'; these rows are a "
                  "smoke test, not a measurement of the targets.**", ""]
    lines += ["| target | required | measured | met | shortfall |",
              "| --- | --- | --- | --- | --- |"]
    rows = targets_rows(df)
    for r in rows:
        lines.append(f"| {r['target']} | {r['required']} | {r['measured']} | {r['met']} | "
                     f"{r['shortfall']} |")
    timed = df[df.suite.isin(["ratio", "threads", "n_sweep"])]
    if "foreign_cpu_cores" in timed and timed.foreign_cpu_cores.notna().any():
        lines += ["", f"Other processes used at most {timed.foreign_cpu_cores.max():.2f} cores "
                      f"(median {timed.foreign_cpu_cores.median():.2f}) during the timed repeats "
                      "(column `foreign_cpu_cores`)."]
    lines += report_threads.tables(df)
    if any(r["met"] == "no" for r in rows):
        lines += ["", *notes(df)]
    return "\n".join(lines) + "\n"


def notes(df) -> list[str]:
    """Why the missed targets are missed, with the measured numbers of this table.

    The shares of time quoted come from perf profiles of the one-thread kernels on the
    machine the committed table was measured on (AMD EPYC, Zen 1; commit dfcb670).
    """
    out = ["## Why the missed targets are missed", ""]
    r = df[df.suite == "ratio"]
    t = {m: float(g.time_median_s.iloc[0]) for m, g in r.groupby("method")} if len(r) else {}
    npairs = int(r.n_pairs.iloc[0]) if len(r) else 0
    if t:
        ns = {m: 1e9 * v / npairs for m, v in t.items()}
        need = ns["rk2_numpy"] / TARGETS["numpy_ratio"]
        out += [
            f"* **rk2 against NumPy.** The NumPy reference (benchmarks/numpy_ref.py) is already "
            f"vectorised: one whole-array operation per step and window offset, {ns['rk2_numpy']:.0f} "
            f"ns per pair.  25x needs rk2 at {need:.1f} ns per pair; it runs at {ns['rk2']:.1f}.  "
            "Per pair rk2 performs, in the order the paper's formulas fix, 15 multiplications "
            "and 16 additions into 16 running sums, plus half a kernel evaluation and half a "
            "division (the pair table holds each unordered pair once) and 1/11 of a "
            "per-particle finish with 7 divisions.  Profile: the sweep that updates the 16 "
            "sums is ~52% of the time and is bound by stores (16 accumulator rows written "
            "per pair slot; Zen 1 splits a 256-bit store in two and retires one per "
            "cycle: >= 8 cycles per slot, measured ~10 at ~2.5 GHz), the pair table ~18% "
            "(multiplications of the spline and a 256-bit division per 4 pairs, ~9 cycles), "
            "the finish ~16% (divisions).  Keeping the results bit-identical rules out the "
            "usual ways round this (multiplying by 1/h, FMA contraction, reassociating the "
            "sums with fastmath).  Even with the store bound removed (the sweep at its "
            "arithmetic floor, ~5 cycles per slot) rk2 would take ~5.8 ns per pair, ~20x: "
            "25x is out of reach of this formulation on this CPU.  Memory bandwidth is not the limit: the "
            "kernel streams ~60 bytes per particle, ~5 bytes per pair."]
        if "sph" in ns:
            out += [
                f"* **rk2 against sph.** sph runs at {ns['sph']:.2f} ns per pair: one running "
                "sum, so it is bound by the pair table's division instead of by stores; it "
                "gained 4.4x from the rewrite, rk2 3.3x (one thread, N = 2^20, nodes), so the "
                "ratio grew from 2.4x before this work to the value above.  Slowing sph down is not a fix."]
    mem = df[(df.suite == "memory") & (df.method == "rk2")]
    if len(mem) and float(mem.sort_values("n").iloc[-1].bytes_per_particle) > TARGETS["bytes_per_particle"]:
        out += [
            "* **Peak memory.** What stays alive at the end of `sphconv.gradient` is 8 bytes "
            "per particle each for x, volumes, f, the windows lo and hi (int64), grad, cond "
            "and `GradientResult.n_neighbours = hi - lo`, plus 1 for flag: 65 bytes.  The "
            "jitted evaluation itself adds nothing measurable (per-chunk scratch of a few "
            "hundred kB per thread), and there is no pair list.  The 8 bytes of "
            "n_neighbours come from sphconv/api/prepared.py, outside this work: computing it on "
            "demand from lo and hi would give 57 bytes per particle, int32 windows 49."]
    return out


# ----------------------------------------------------------------------- figures


def figures(df, out: Path) -> list[Path]:
    """Draw every figure whose suite is in ``df`` into ``out``; return the files written."""
    import matplotlib

    matplotlib.use("Agg")
    out = Path(out)
    made = []
    sweep = df[df.suite == "n_sweep"]
    if len(sweep):
        made += [_fig_time_vs_n(sweep, out), _fig_pair_rate(sweep, out)]
    drawers = (("threads", _fig_threads), ("compile", _fig_compile), ("memory", _fig_memory))
    for suite, draw in drawers:
        d = df[df.suite == suite]
        if len(d):
            made.append(draw(d, out))
    made += report_threads.figures(df, out, _save)
    return made


def _fig_time_vs_n(d, out: Path) -> Path:
    import matplotlib.pyplot as plt

    etas = sorted(set(d.eta))
    fig, axes = plt.subplots(1, len(etas), figsize=(5 * len(etas), 4), squeeze=False)
    for ax, eta in zip(axes[0], etas):
        for method, g in d[d.eta == eta].groupby("method", sort=False):
            g = g.sort_values("n")
            ax.errorbar(g.n, g.time_median_s, yerr=[g.time_median_s - g.time_min_s,
                                                     g.time_max_s - g.time_median_s],
                        marker="o", ms=3, capsize=2, label=method)
        ax.set(xscale="log", yscale="log", xlabel="N particles", ylabel="time [s]",
               title=f"gradient evaluation, eta={eta:g}, {int(d.threads.iloc[0])} threads")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, out / "time_vs_n.png")


def _fig_pair_rate(d, out: Path) -> Path:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for method, g in d[d.eta == 3.0].groupby("method", sort=False):
        g = g.sort_values("n")
        ax.plot(g.n, g.pairs_per_s, marker="o", ms=3, label=method)
    ax.set(xscale="log", yscale="log", xlabel="N particles",
           ylabel="pair evaluations / s (all threads)", title="pair rate, eta=3")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, out / "pair_rate_vs_n.png")


def _fig_threads(th, out: Path) -> Path:
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    one = th[th.threads == 1]
    ax1.bar(one.method, one.pairs_per_s_per_core)
    for key, m in (("rate_sph", "sph"), ("rate_rk2", "rk2")):
        if m in set(one.method):
            ax1.axhline(TARGETS[key], ls="--", lw=1, color="k")
            ax1.annotate(f"target {m}", (0, TARGETS[key]), fontsize=7)
    ax1.set(yscale="log", ylabel="pair evaluations / s / core",
            title=f"1 thread, N={_pow2(int(th.n.iloc[0]))}, eta=3")
    ax1.tick_params(axis="x", rotation=45)
    for method, g in th.groupby("method", sort=False):
        ax2.plot(g.threads, g.speedup, marker="o", label=method)
    tmax = int(th.threads.max())
    ax2.plot([1, tmax], [1, tmax], "k:", lw=1, label="ideal")
    ax2.axhline(TARGETS["thread_speedup"], ls="--", lw=1, color="k")
    ax2.set(xlabel="threads", ylabel="speedup over 1 thread", title="thread scaling")
    ax2.legend(fontsize=7)
    return _save(fig, out / "threads_and_rates.png")


def _fig_compile(co, out: Path) -> Path:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    xs = np.arange(len(co))
    ax.bar(xs - 0.2, co.compile_s, width=0.4, label="cold (empty cache)")
    ax.bar(xs + 0.2, co.cache_load_s, width=0.4, label="second process (cache)")
    ax.set_xticks(xs, co.method, rotation=45)
    ax.set(yscale="log", ylabel="first call [s]", title="compile time per method")
    ax.legend(fontsize=7)
    return _save(fig, out / "compile.png")


def _fig_memory(me, out: Path) -> Path:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for method, g in me.groupby("method"):
        g = g.sort_values("n")
        ax.plot(g.n, g.bytes_per_particle, marker="o", label=f"{method}: public pipeline")
        ax.plot(g.n, g.kernel_bytes_per_particle, marker="s",
                label=f"{method}: jitted evaluation only")
    ax.axhline(TARGETS["bytes_per_particle"], ls="--", color="k", lw=1, label="target")
    ax.set(xscale="log", xlabel="N particles", ylabel="peak RSS above baseline / N [B]",
           title="peak memory, eta=3")
    ax.legend(fontsize=7)
    return _save(fig, out / "memory.png")


def _save(fig, path: Path) -> Path:
    """Lay ``fig`` out, write it to ``path`` and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
