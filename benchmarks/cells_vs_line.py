"""The cells engine at d = 1 against the line engine: same particles, same methods.

    python -m benchmarks.cells_vs_line                 # N = 2^16, 2^20; eta 1.3, 2
    python -m benchmarks.cells_vs_line --quick         # N = 2^12, one eta: a smoke run
    python -m benchmarks.cells_vs_line --n 4096 --eta 2 --out rows.csv

What it measures
----------------
For each case (1D ``nodes`` on [0, 1] with ``dx = 1 / N``, ``h = eta dx``, field
``sin(2 pi x) + x^3``) and each method both engines run (sph, kgc, rk1, rk2; rk1 and rk2
are the paper's closed forms on the line engine and the solved moment system on the
cells engine), the same particles are prepared twice: x of shape (N,) (the line engine,
sorted windows) and x of shape (N, 1) (the cells engine, a cell list,
``sphconv.api.prepare``).  The timed call is the bound evaluation of
``sphconv.api.bind`` at one Numba thread (for the cells engine it includes its gather
of f into cell order, which every cells call does).  Both calls of a case are timed
interleaved by ``benchmarks.core.measure`` (first call excluded, loop counts calibrated
to at least 10 ms, median of the repeats), and the row reports
``ratio = cells time / line time`` (above 1: the line engine is faster), the spread of
each (fastest and slowest sample: ``*_min_s``, ``*_max_s``) and the largest
difference of the two gradients relative to the largest |grad| (the engines agree to
round-off, not bit for bit: their sums are ordered differently).

It writes nothing under results/ unless given ``--out``; the table is printed.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from . import core

METHODS = ["sph", "kgc", "rk1", "rk2"]
FULL = {"n": [2 ** 16, 2 ** 20], "eta": [1.3, 2.0], "min_repeats": 5, "budget_s": 1.0}
QUICK = {"n": [2 ** 12], "eta": [2.0], "min_repeats": 3, "budget_s": 0.1}


def _engines(method: str, n: int, eta: float):
    """``(line call, cells call)`` for one case: two ``BoundCall`` run at one thread,
    and their results."""
    import sphconv
    from sphconv.api import bind

    dx = 1.0 / n
    x, vol = sphconv.make_particles("nodes", 0.0, 1.0, dx)
    f = core.field(x)
    line = sphconv.prepare(x, vol, eta * dx)
    cells = sphconv.prepare(x.reshape(-1, 1), vol, eta * dx)
    assert line.engine == "line" and cells.engine == "cells"
    lcall, lres = bind(method, line, f)
    ccall, cres = bind(method, cells, f)
    return (core.with_threads(1, lcall), lres, line), (core.with_threads(1, ccall), cres, cells)


def measure_case(method: str, n: int, eta: float, cfg: dict) -> dict:
    """One row: the two engines timed on the same particles, and their ratio."""
    (lfn, lres, line), (cfn, cres, cells) = _engines(method, n, eta)
    times = core.measure({"line": lfn, "cells": cfn}, cfg["min_repeats"], cfg["budget_s"])
    lt, ct = times["line"]["time_median_s"], times["cells"]["time_median_s"]
    lg, cg = lres.grad, cres.grad.reshape(-1)
    ok = (lres.flag == 0) & (cres.flag == 0)
    scale = float(np.max(np.abs(lg[ok]))) if ok.any() else float("nan")
    diff = float(np.max(np.abs(lg[ok] - cg[ok]))) / scale if ok.any() else float("nan")
    return {"suite": "cells_vs_line", "method": method, "layout": "nodes", "eta": eta,
            "n": line.n, "threads": 1, "n_pairs_line": int(line.neighbours.n_pairs),
            "line_s": lt, "cells_s": ct, "ratio": ct / lt,
            "line_min_s": times["line"]["time_min_s"], "line_max_s": times["line"]["time_max_s"],
            "cells_min_s": times["cells"]["time_min_s"],
            "cells_max_s": times["cells"]["time_max_s"],
            "line_repeats": times["line"]["repeats"], "cells_repeats": times["cells"]["repeats"],
            "line_warmup_s": times["line"]["warmup_s"],
            "cells_warmup_s": times["cells"]["warmup_s"],
            "foreign_cpu_cores": times["line"]["foreign_cpu_cores"],
            "max_rel_diff": diff}


def run(cfg: dict, log=print) -> list[dict]:
    """Every (N, eta, method) row of ``cfg``; each row is logged as it is measured."""
    rows = []
    for n in cfg["n"]:
        for eta in cfg["eta"]:
            for method in cfg["methods"]:
                row = measure_case(method, n, eta, cfg)
                rows.append(row)
                log(f"{method:5s} N={row['n']:8d} eta={eta:3.1f}"
                    f"  line {row['line_s'] * 1e3:9.3f} ms"
                    f" [{row['line_min_s'] * 1e3:.3f}, {row['line_max_s'] * 1e3:.3f}]"
                    f"  cells {row['cells_s'] * 1e3:9.3f} ms"
                    f" [{row['cells_min_s'] * 1e3:.3f}, {row['cells_max_s'] * 1e3:.3f}]"
                    f"  ratio {row['ratio']:6.2f}  max rel diff {row['max_rel_diff']:.1e}")
    return rows


def markdown(rows: list[dict], machine: dict) -> str:
    """The rows as a Markdown table: median time of each engine with its spread (fastest,
    slowest sample), the ratio and the gradients' largest relative difference."""
    out = [f"Measured on {machine.get('cpu_model', '?')} ({machine.get('n_cpus', '?')} cores), "
           f"commit {machine.get('git_commit', '?')}, one thread; median [fastest, slowest] "
           "of the calibrated samples.", "",
           "| method | N | eta | line engine, ms | cells engine at d = 1, ms | cells / line "
           "| max rel. diff |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        out.append(f"| {r['method']} | {r['n']} | {r['eta']:g} "
                   f"| {r['line_s'] * 1e3:.3f} [{r['line_min_s'] * 1e3:.3f}, "
                   f"{r['line_max_s'] * 1e3:.3f}] "
                   f"| {r['cells_s'] * 1e3:.2f} [{r['cells_min_s'] * 1e3:.2f}, "
                   f"{r['cells_max_s'] * 1e3:.2f}] "
                   f"| {r['ratio']:.1f} | {r['max_rel_diff']:.1e} |")
    ratios = [r["ratio"] for r in rows]
    faster = "line" if min(ratios) > 1 else "cells" if max(ratios) < 1 else None
    out += ["", (f"The {faster} engine is the faster in every row: cells / line from "
                 f"{min(ratios):.1f} to {max(ratios):.1f}." if faster else
                 f"Neither engine is the faster in every row: cells / line from "
                 f"{min(ratios):.1f} to {max(ratios):.1f}.")]
    return "\n".join(out) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--quick", action="store_true", help="N = 2^12, eta 2: a smoke run")
    ap.add_argument("--n", type=int, nargs="+", help="particle counts (default 2^16 2^20)")
    ap.add_argument("--eta", type=float, nargs="+", help="h / dx values (default 1.3 2)")
    ap.add_argument("--methods", nargs="+", default=METHODS, choices=METHODS)
    ap.add_argument("--out", help="also write the rows to this CSV file, and beside it the "
                    "Markdown table (same name, .md) that docs/performance.md shows")
    args = ap.parse_args(argv)
    cfg = dict(QUICK if args.quick else FULL, methods=args.methods)
    if args.n:
        cfg["n"] = args.n
    if args.eta:
        cfg["eta"] = args.eta
    rows = run(cfg)
    if args.out:
        import pandas as pd

        frame = pd.DataFrame(rows)
        for key, value in core.machine_info().items():
            frame[key] = [value] * len(frame)
        frame.to_csv(args.out, index=False)
        md = str(Path(args.out).with_suffix(".md"))
        Path(md).write_text(markdown(rows, core.machine_info()))
        print(f"wrote {args.out} and {md}")


if __name__ == "__main__":
    main(sys.argv[1:])
