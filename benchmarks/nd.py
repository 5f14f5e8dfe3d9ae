"""Benchmarks of the cells engine in d = 2 and 3 (issue 13, "Performance").

    python -m benchmarks.run --only nd           # these suites alone, full sizes
    python -m benchmarks.run --only nd --quick   # the same, small sizes (under a minute)
    python -m benchmarks.run --only nd --nd 'dims=[3]' --nd 'etas=[2.0]'   # a part
    python -m benchmarks.nd memory METHOD D SIDE ETA   # (worker) one memory measurement
    python -m benchmarks.nd compile METHOD D           # (worker) one cold/warm compile
    python -m benchmarks.nd estimate [BENCH.parquet]   # the full run's duration, at the
                                                       # rates of an earlier (quick) run

``--only nd`` keeps the other rows of OUT/bench.parquet (the 1D suites, and the nd
cases a partial run did not measure) and regenerates every table and figure.  The full
run's time is dominated by the largest N (3D, eta = 2: 2.7e8 pairs per call, about
half of the total): about 30 minutes if every method ran at its target rate, and
proportionally more below it (each timed case costs about 6 calls per method at one
thread, and at the largest N as many again at 2 threads).

Cases.  The ``nodes`` lattice on [0, 1]^d with ``SIDE`` intervals per axis (``dx = 1 /
SIDE``, ``N = (SIDE + 1)^d`` particles, uniform volumes ``dx^d``), ``h = eta dx``, the
cubic spline (support ``kappa h = 2 h``), the field ``f = sin(2 pi x_0) + x_1^3 (+ cos(x_2))``.
``n_pairs`` is the exact count of ordered pairs (i, j) with ``|x_i - x_j| < 2h``, self
included (``CellList.n_pairs``); ``n_candidates`` the pairs the 3^d stencil scans
(``CellList.n_pairs_estimate``, exact for that purpose).

Suites (one tidy row per measurement, in the same table as the 1D suites):

* ``nd_rates``: every method, d, eta and N: the bound call of ``sphconv.api.bind``
  (the routine plus the copy of f into cell order) forced to one thread
  (``call.threads = 1``), timed by ``core.measure`` (first call apart, calibrated
  loops of >= 10 ms, median of interleaved repeats, min/max/quartiles kept); all
  methods of a case are interleaved.  At the largest N of each (d, eta) the methods
  are also timed at 2 threads in the same interleaved repeats (``speedup``).  The
  pseudo-method ``gather`` (``kernel_sum_nd``: the engine's neighbour gather with a
  one-sum body) is timed with them: what every method pays before its own sums.  Rates:
  ``pairs_per_s_per_core = n_pairs / time / threads``.  Flops: ``FLOPS`` below
  (per candidate, per pair, per particle), ``gflops_per_s`` and the fractions of the
  peak of ``machine_peak``.
* ``nd_build``: ``CellList.build(x, 2 eta dx)`` on the lattice in its input order (and
  shuffled, ``build_shuffled``, and the whole ``sphconv.api.prepare``), one thread,
  calibrated and interleaved; ``ns_per_particle``.
* ``nd_memory``: in a fresh interpreter (``python -m benchmarks.nd memory``): peak RSS
  (VmHWM, reset through /proc/self/clear_refs) above the baseline of an interpreter that
  already ran the method once on a tiny case; split into the inputs (x, vol, f), the
  engine (prepare + bind + one evaluation, above the inputs) and the evaluation alone.
* ``nd_compile``: per method and d, the first ``call()`` in a fresh interpreter with an
  empty NUMBA_CACHE_DIR (cold compile of that dimension's specialisation), then in a
  second interpreter on the same directory (load from cache).

The slope of log time against log N and every target are computed from the table by
``report_nd``.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from math import comb
from pathlib import Path

_T0 = time.perf_counter()  # before sphconv is imported (through core): import_s

import numpy as np  # noqa: E402

from . import core  # noqa: E402

METHODS_ND = ["sph", "sph_diff", "kgc", "cgck", "rk1", "rk2", "rk1_ig", "rk2_ig"]
SUITES = ("nd_rates", "nd_build", "nd_memory", "nd_compile")
KERNEL = "cubic_spline"


def full_config() -> dict:
    """Full sizes: N from ~1e3 to ~4.2e6 (2D) and ~1e6 (3D), 2 sizes per decade (the
    largest N costs as much as all the others together)."""
    return {
        "mode": "full",
        "methods": METHODS_ND,
        "dims": [2, 3],
        "etas": [1.3, 2.0],
        "sides": {2: [31, 56, 100, 178, 316, 562, 1000, 2047],
                  3: [9, 14, 21, 31, 46, 68, 99]},
        "build_sides": {2: [31, 63, 127, 255, 511, 1023, 2047], 3: [9, 15, 24, 39, 62, 99]},
        "memory": [(2, 2047), (3, 99)],
        "memory_methods": ["rk2"],
        "memory_eta": 1.3,
        "compile_methods": METHODS_ND,
        "compile_dims": [2, 3],
        "min_repeats": 3,
        "budget_s": 1.0,
        "min_sample_s": 0.01,
        "quiet": (0.25, 60.0, 1),  # wait <= 60 s for a quiet machine; no re-runs
    }


def quick_config() -> dict:
    """Small sizes (the whole nd part in well under a minute with a warm cache)."""
    cfg = full_config()
    cfg.update(mode="quick", sides={2: [31, 63, 127], 3: [7, 11, 15]},
               build_sides={2: [63, 255], 3: [15, 39]}, memory=[(2, 255), (3, 31)],
               compile_methods=["sph"], compile_dims=[2], budget_s=0.03, quiet=None)
    return cfg


def tiny_config() -> dict:
    """What the smoke test runs: two methods, tiny N, no subprocesses."""
    cfg = quick_config()
    cfg.update(mode="tiny", methods=["sph", "rk2_ig"], etas=[1.3],
               sides={2: [15, 31], 3: [5, 7]}, build_sides={2: [15], 3: [5]},
               memory=[], compile_methods=[], min_repeats=1, budget_s=0.0, min_sample_s=0.0)
    return cfg


# ------------------------------------------------------------------ flop counts

#: Floating-point operations of each method's inner loops, counted from the code of
#: sphconv/methods/cells/engine.py, cells/plain.py, cells/rk.py and methods/small.py (their state of
#: 2026-12-15 10:34 UTC: recount if those loops change), m = 1 field component, cubic
#: spline; ``(method, d) -> (per candidate, per pair, per particle)``.  One flop = one
#: +, -, *, / or sqrt on a double (a division or a square root counts 1 like an
#: addition, although it costs 4-16 times its throughput; comparisons, abs, max and index
#: arithmetic count 0).  "Per pair" is per slot of ``gather``'s output: the neighbours
#: plus the rare candidates with r^2 below R^2 (1 + 1e-14) but sqrt(r^2) >= R (on a
#: lattice, the nodes exactly at R: 4 in 2D and 6 in 3D at eta = 2, none at eta = 1.3),
#: counted as pairs.
#:
#: Per candidate (``gather`` pass 1, every j of the stencil runs): per axis
#: ``t = x_i - x_j; r2 += t * t``: 3 d.
#:
#: Per pair, the part every method shares (``gather`` passes 2-3): ``sqrt`` 1, ``Q =
#: dist * qh`` 1, ``vj = vol * ihd`` 1, ``rs = R * ih`` 1, ``g = vj * nq * D / rs`` 3,
#: per axis ``sk = S * ih; B = g * sk`` 2 d; the spline's ``dw`` (``-3 q + 2.25 q q``: 4
#: for q < 1; ``t = 2 - q; -0.75 t t``: 3 for 1 <= q < 2) weighted by the share of
#: pairs with q < 1, (1/2)^d of the support's volume: ``3 + 2^-d``; with ``A`` (cgck,
#: rk_p, rk_p_ig, gather) also ``w`` (7 below q = 1, 4 above: ``4 + 3 2^-d``) and ``A =
#: vj * norm * W`` 2.  Total ``7 + 2 d + 3 + 2^-d`` (+ ``6 + 3 2^-d`` with A); per
#: particle 4 (``qh``, ``ih``, ``ihd``, ``nq``).
#:
#: Per pair, the method's own sums (``*_body``):
#: sph ``g_k += f_j B_k``: 2 d (``f_j - 0.0`` folds away); sph_diff ``fj = f_j - f_i``
#: 1 and ``g_k += fj B_k`` 2 d;
#: kgc ``M_kl -= B_k S_l`` 2 d^2 and ``G_k += (f_j - f_i) B_k`` 3 d;
#: cgck ``m0 += a`` 1, ``m1_l += a S_l`` 2 d, ``d0_k += B_k`` d, ``M_kl -= B_k S_l``
#: 2 d^2, ``G_k += f_j B_k`` 2 d, ``f0 += f_j a`` 2;
#: rk_p (nm = C(2p + d, d) moments, nb = C(p + d, d) basis terms; ``_moments``): the
#: powers ``P[al] = P[par] * s`` nm - 1, ``Z = f_j a`` 1 and ``f_j B_k`` d, then one
#: 2-flop term per pair of each dot product (``_dot4``): Mom nm, Dm d nm, F nb, G d nb;
#: rk_p_ig: the same without the ``f_j B_k``, Dm and G.
#:
#: Per particle (the finish): every method 4 (above).  sph, sph_diff ``grad / h`` d.
#: kgc: norm1 d^2, LU with partial pivoting sum_k (d-k-1)(1 + 2(d-k-1)), ``||M^-1||_1``
#: by d solves 2 d^3, 1, the solve 2 d^2 - d, ``/ h`` d; cgck adds d (3 d + 4) + 1.
#: rk_p: each dot product's 3 final additions, and its slots padded to a multiple of 4
#: (1.5 slots on average: the powers and the dot terms on zeros); norm1 nb^2, Cholesky
#: sum_k (2k + 1 + (nb-1-k)(2k + 1)), ``||M^-1||_1`` 2 nb^3 + nb^2, 1, the solves for c
#: and y 2 nb^2 each, and per axis 4 nb + 5 nb^2 + 1; rk_p_ig: its dot products
#: likewise, the same factorisation, one solve 2 nb^2 and d divisions.
#: ``gather`` (``kernel_sum_nd``: the gather with A, body ``sum A``): the shared part
#: with A, + 1 per pair.
#: ``derive_flops`` evaluates these formulas; tests/test_bench_smoke.py checks that it
#: reproduces this table.
FLOPS = {
    ("sph", 2): (6, 18.25, 6), ("sph", 3): (9, 22.125, 7),
    ("sph_diff", 2): (6, 19.25, 6), ("sph_diff", 3): (9, 23.125, 7),
    ("kgc", 2): (6, 28.25, 36), ("kgc", 3): (9, 43.125, 99),
    ("cgck", 2): (6, 42.0, 57), ("cgck", 3): (9, 58.5, 139),
    ("rk1", 2): (6, 83.0, 412.5), ("rk1", 3): (9, 147.5, 899.5),
    ("rk2", 2): (6, 164.0, 1553.0), ("rk2", 3): (9, 420.5, 5744.0),
    ("rk1_ig", 2): (6, 45.0, 172.5), ("rk1_ig", 3): (9, 60.5, 327.5),
    ("rk2_ig", 2): (6, 78.0, 821.0), ("rk2_ig", 3): (9, 147.5, 3114.0),
    ("gather", 2): (6, 22.0, 4), ("gather", 3): (9, 23.5, 4),
}


def _chol(n):
    return sum(2 * k + 1 + (n - 1 - k) * (2 * k + 1) for k in range(n))


def _lu(n):
    return sum((n - k - 1) * (1 + 2 * (n - k - 1)) for k in range(n))


def derive_flops(method: str, d: int) -> tuple:
    """``(per candidate, per pair, per particle)`` from the formulas of ``FLOPS``'s
    comment (m = 1, cubic spline)."""
    half = 0.5 ** d
    with_a = method in ("cgck", "rk1", "rk2", "rk1_ig", "rk2_ig", "gather")
    shared = 7 + 2 * d + (3 + half) + ((4 + 3 * half) + 2 if with_a else 0)
    if method == "gather":
        body, fin = 1, 0
    elif method in ("sph", "sph_diff"):
        body, fin = 2 * d + (method == "sph_diff"), d
    elif method in ("kgc", "cgck"):
        fin = d * d + _lu(d) + 2 * d ** 3 + 1 + (2 * d * d - d) + d
        if method == "kgc":
            body = 2 * d * d + 3 * d
        else:
            body = 1 + 2 * d + d * (1 + 2 * d + 2) + 2
            fin += d * (3 * d + 4) + 1
    else:
        p = int(method[2])
        nm, nb = comb(2 * p + d, d), comb(p + d, d)
        fact = nb * nb + _chol(nb) + 2 * nb ** 3 + nb * nb + 1
        ig = method.endswith("_ig")
        dots = nm + nb if ig else (nm + nb) * (1 + d)
        body = (nm - 1) + (1 if ig else 1 + d) + 2 * dots
        fin = fact + 3 * dots + 1.5 * ((nm - 1) + 2 * dots)
        fin += 2 * nb * nb + d if ig else 4 * nb * nb + d * (4 * nb + 5 * nb * nb + 1)
    return 3 * d, shared + body, fin + 4


def flops_of_call(method: str, d: int, n: int, n_pairs: int, n_candidates: int) -> float:
    """Flops of one evaluation by ``FLOPS`` (NaN for a method not in the table)."""
    if (method, d) not in FLOPS:
        return float("nan")
    c, p, q = FLOPS[method, d]
    return float(c * n_candidates + p * n_pairs + q * n)


def _cpu_mhz() -> float:
    """The first processor's ``cpu MHz`` of /proc/cpuinfo (NaN where absent)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("cpu MHz"):
                return float(line.split(":")[1])
    except (OSError, ValueError, IndexError):
        pass
    return float("nan")


def machine_peak() -> dict:
    """The double-precision peak, derived (not measured): cores x GHz x flops/cycle.

    GHz: /proc/cpuinfo's ``cpu MHz`` (the clock the kernel reports; turbo may run
    higher).  Flops/cycle per core from the flags: AVX-512F with FMA 32 (two 512-bit
    FMA units x 8 doubles x 2; a part with one unit has 16), AVX2 with FMA 16, AVX 8,
    otherwise SSE2 4.  ``scalar`` is the ceiling of the code as compiled: scalar
    double operations without FMA (fastmath is off, so no contraction), two FP ports,
    2 flops/cycle/core."""
    from sphconv.results import machine

    flags = set((machine.cpu_flags() or "").split())
    if "avx512f" in flags and "fma" in flags:
        isa, fpc = "AVX-512F+FMA (2 FMA units assumed)", 32
    elif "avx2" in flags and "fma" in flags:
        isa, fpc = "AVX2+FMA", 16
    elif "avx" in flags:
        isa, fpc = "AVX", 8
    else:
        isa, fpc = "SSE2", 4
    ghz = _cpu_mhz() / 1000.0
    cores = os.cpu_count() or 1
    return {"peak_isa": isa, "peak_flops_per_cycle": fpc, "peak_ghz": ghz,
            "peak_cores": cores, "peak_gflops_core": ghz * fpc,
            "peak_gflops_machine": ghz * fpc * cores, "scalar_gflops_core": ghz * 2}


# ---------------------------------------------------------------------- cases


def lattice(d: int, side: int):
    """``(x, vol)``: the nodes lattice on [0, 1]^d with ``side`` intervals per axis
    (``sphconv.make_particles``; NumPy if it cannot build it)."""
    import sphconv

    dx = 1.0 / side
    try:
        x, vol = sphconv.make_particles("nodes", 0.0, 1.0, dx, dim=d)
        if x.shape == ((side + 1) ** d, d):
            return x, vol
    except (TypeError, ValueError):
        pass
    axis = np.arange(side + 1) * dx
    axis[-1] = 1.0
    grids = np.meshgrid(*([axis] * d), indexing="ij")
    x = np.ascontiguousarray(np.stack([g.ravel() for g in grids[::-1]], axis=1))
    return x, np.full(x.shape[0], dx ** d)


def field(x: np.ndarray) -> np.ndarray:
    f = np.sin(2.0 * np.pi * x[:, 0]) + x[:, 1] ** 3
    if x.shape[1] > 2:
        f += np.cos(x[:, 2])
    return f


def _n_threads() -> int:
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def _rates_case(cfg, d, eta, side, top, log, peak) -> list[dict]:
    """Every method on one (d, eta, N) case, one thread (and 2 threads if ``top``),
    interleaved."""
    import sphconv.api as api

    x, vol = lattice(d, side)
    f = field(x)
    p = api.prepare(x, vol, eta / side, KERNEL)
    n, n_pairs, n_cand = p.n, p.neighbours.n_pairs, p.neighbours.n_pairs_estimate
    counts = [1] + ([_n_threads()] if top and _n_threads() > 1 else [])
    fns, res = {}, None
    for m in cfg["methods"]:
        for t in counts:
            call, res = api.bind(m, p, f, out=res)
            call.threads = t
            fns[m, t] = call
    gather = _gather_call(p, log)
    if gather is not None:
        fns[GATHER, 1] = gather
    r = core.measure(fns, cfg["min_repeats"], cfg["budget_s"], cfg["quiet"], log,
                     cfg["min_sample_s"])
    rows = []
    for (m, t), v in r.items():
        row = {"suite": "nd_rates", "method": m, "kernel": KERNEL, "layout": "nodes",
               "dim": d, "eta": eta, "side": side, "n": n, "n_pairs": n_pairs,
               "n_candidates": n_cand, "threads": t, "top_n": bool(top), **v}
        row = core.rate_columns(row, n_pairs, t)
        row["speedup"] = r[m, 1]["time_median_s"] / v["time_median_s"]
        fl = flops_of_call(m, d, n, n_pairs, n_cand)
        row["flops"] = fl
        row["gflops_per_s"] = fl / v["time_median_s"] / 1e9
        row["peak_fraction"] = row["gflops_per_s"] / (peak["peak_gflops_core"] * t)
        row["scalar_fraction"] = row["gflops_per_s"] / (peak["scalar_gflops_core"] * t)
        rows.append(row)
    log(f"nd_rates {d}D eta={eta:g} N={n:<8d} pairs/particle {n_pairs / n:6.1f} "
        + " ".join(f"{m}:{v['time_median_s'] * 1e3:.3g}ms" for (m, t), v in r.items() if t == 1)
        + ("" if len(counts) == 1 else f"  x{counts[-1]}: " + " ".join(
            f"{r[m, 1]['time_median_s'] / r[m, counts[-1]]['time_median_s']:.2f}"
            for m in cfg["methods"])))
    return rows


#: The pseudo-method of ``nd_rates`` that times the engine's gather alone.
GATHER = "gather"


def _gather_call(p, log):
    """One-thread ``kernel_sum_nd`` on ``p``: the cells engine's gather (candidate scan,
    exact test, kernel values and gradients) with the one-sum body ``sum_j V_j W_ij``,
    what every method pays before its own sums (a profile's first split).  None, with a
    message, if the engine's routine cannot be called so."""
    try:
        from sphconv.methods.cells.plain import kernel_sum_nd
        from sphconv.methods.cells.rk import rk_tables

        cl = p.neighbours
        f0, grad3 = np.zeros((p.n, 1)), np.empty((p.n, 1, p.dim))
        out, flag = np.empty(p.n), np.empty(p.n, dtype=np.int8)
        tabs = rk_tables(p.dim, 0)

        def run():
            kernel_sum_nd(p.x, p.volume, f0, p.h, p.kernel.index, p.qscale, p.norm, p.radius,
                          cl.start, cl.shape, 0, tabs, math.inf, cl.order, grad3, out, flag)

        call = core.with_threads(1, run)
        call()
        return call
    except Exception as exc:  # a diagnostic only: the engine may have moved on
        log(f"  (no gather row: kernel_sum_nd failed: {type(exc).__name__}: {exc})")
        return None


def suite_rates(cfg, log) -> list[dict]:
    """``nd_rates`` (module docstring)."""
    peak = machine_peak()
    rows = []
    for d in cfg["dims"]:
        for eta in cfg["etas"]:
            sides = cfg["sides"][d]
            for side in sides:
                rows += _rates_case(cfg, d, eta, side, side == sides[-1], log, peak)
    for row in rows:
        row.update(peak)
    return rows


def suite_build(cfg, log) -> list[dict]:
    """``nd_build``: the cell list's build (and the whole prepare) per particle."""
    import sphconv.api as api
    from sphconv.kernels import get_kernel
    from sphconv.neighbours.cells import CellList

    kappa = get_kernel(KERNEL).kappa
    rows = []
    for d in cfg["dims"]:
        for eta in cfg["etas"]:
            for side in cfg["build_sides"][d]:
                x, vol = lattice(d, side)
                xs = x[np.random.default_rng(0).permutation(x.shape[0])]
                h = eta / side
                fns = {"build": core.with_threads(1, lambda: CellList.build(x, kappa * h)),
                       "build_shuffled": core.with_threads(
                           1, lambda: CellList.build(xs, kappa * h)),
                       "prepare": core.with_threads(1, lambda: api.prepare(x, vol, h, KERNEL))}
                r = core.measure(fns, cfg["min_repeats"], cfg["budget_s"], cfg["quiet"], log,
                                 cfg["min_sample_s"])
                n = x.shape[0]
                cells = CellList.build(x, kappa * h).n_cells
                for what, v in r.items():
                    rows.append({"suite": "nd_build", "method": what, "kernel": KERNEL,
                                 "layout": "nodes", "dim": d, "eta": eta, "side": side,
                                 "n": n, "n_cells": cells, "threads": 1, **v,
                                 "ns_per_particle": 1e9 * v["time_median_s"] / n})
                log(f"nd_build {d}D eta={eta:g} N={n:<8d} build "
                    f"{1e9 * r['build']['time_median_s'] / n:6.1f} ns/particle, prepare "
                    f"{1e9 * r['prepare']['time_median_s'] / n:6.1f}")
    return rows


def run_worker(args, env_extra=None, timeout=3600) -> dict:
    """``python -m benchmarks.nd ARGS`` in a fresh interpreter; its last JSON line."""
    env = dict(os.environ)
    env.update(env_extra or {})
    env["PYTHONPATH"] = str(core.ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run([sys.executable, "-m", "benchmarks.nd", *map(str, args)],
                          cwd=core.ROOT, env=env, capture_output=True, text=True,
                          timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"nd benchmark worker {args} failed:\n{proc.stderr[-4000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


#: glibc: every block of 64 kB or more mapped fresh and unmapped when freed, so that the
#: peak RSS counts the arrays a step allocates, not heap left over from earlier steps.
MALLOC_ENV = {"MALLOC_MMAP_THRESHOLD_": "65536", "MALLOC_TRIM_THRESHOLD_": "65536"}


def suite_memory(cfg, log) -> list[dict]:
    """``nd_memory``: one worker per (method, d, N)."""
    rows = []
    eta = cfg["memory_eta"]
    for method in cfg["memory_methods"]:
        for d, side in cfg["memory"]:
            m = run_worker(["memory", method, d, side, eta], MALLOC_ENV)
            if m["compiled_in_worker"]:  # the cache was stale: measure again, warm
                m = run_worker(["memory", method, d, side, eta], MALLOC_ENV)
            rows.append({"suite": "nd_memory", "method": method, "kernel": KERNEL,
                         "layout": "nodes", "dim": d, "eta": eta, "side": side, **m})
            log(f"nd_memory {method} {d}D N={m['n']:<8d} {m['bytes_per_particle']:6.1f} "
                f"B/particle (inputs {m['inputs_bytes_per_particle']:.1f}, engine "
                f"{m['engine_bytes_per_particle']:.1f}, evaluation alone "
                f"{m['kernel_bytes_per_particle']:.1f})")
    return rows


def suite_compile(cfg, log) -> list[dict]:
    """``nd_compile``: cold (empty NUMBA_CACHE_DIR) then warm, per method and d."""
    rows = []
    for d in cfg["compile_dims"]:
        for method in cfg["compile_methods"]:
            if cfg["quiet"]:
                core.wait_for_quiet(cfg["quiet"][0], cfg["quiet"][1], log)
            with tempfile.TemporaryDirectory(prefix="sphconv-nd-cache-") as cache:
                env = {"NUMBA_CACHE_DIR": cache}
                cold = run_worker(["compile", method, d], env)
                warm = run_worker(["compile", method, d], env)
            rows.append({"suite": "nd_compile", "method": method, "kernel": KERNEL,
                         "layout": "nodes", "dim": d, "eta": 1.3, "n": cold["n"],
                         "compile_s": cold["first_call_s"],
                         "compile_cpu_s": cold["first_call_cpu_s"],
                         "cache_load_s": warm["first_call_s"],
                         "import_s": cold["import_s"],
                         "prepare_compile_s": cold["prepare_first_s"],
                         "cold_cache_misses": cold["cache_misses"],
                         "warm_cache_hits": warm["cache_hits"],
                         "warm_cache_misses": warm["cache_misses"]})
            log(f"nd_compile {method:8s} {d}D cold {cold['first_call_s']:6.2f} s (cpu "
                f"{cold['first_call_cpu_s']:.2f}), from cache {warm['first_call_s']:.3f} s "
                f"(misses {warm['cache_misses']})")
    return rows


def run(cfg, log=print, subprocesses=True) -> list[dict]:
    """Every nd suite of ``cfg`` (``full_config``, ``quick_config``, ``tiny_config``)."""
    suites = [suite_build, suite_rates] + ([suite_memory, suite_compile] if subprocesses
                                           else [])
    rows, spent = [], []
    for suite in suites:
        t = time.perf_counter()
        rows += suite(cfg, log)
        spent.append(f"{suite.__name__[6:]} {time.perf_counter() - t:.0f} s")
    log("nd suites: " + ", ".join(spent))
    for row in rows:
        row["nd_mode"] = cfg["mode"]
    return rows


#: What identifies a case across runs: a new row replaces the old rows of its key.
_CASE_KEY = ("suite", "method", "dim", "eta")


def _keys(frame) -> list[tuple]:
    """``_CASE_KEY`` of each row, numbers as floats (an int column turns float when
    merged with rows that lack it)."""
    return list(zip(frame.suite.astype(str), frame.method.astype(str),
                    frame.dim.astype(float), frame.eta.astype(float)))


def merge_previous(df, out: Path, log=print):
    """``df`` (the rows of ``--only nd`` or ``--only 1d``) with the rows of
    ``out/bench.parquet`` it does not replace: the 1D rows unless ``df`` has 1D rows (so
    that the 1D sections are regenerated from their rows), and the nd rows of cases
    (``_CASE_KEY``) this run did not measure (so that a partial run, ``--nd
    'dims=[3]'``, keeps the rest)."""
    import pandas as pd

    old = Path(out) / "bench.parquet"
    if not old.exists():
        return df
    prev = pd.read_parquet(old)
    new_nd = df[df.suite.isin(SUITES)]
    new_keys = set(_keys(new_nd)) if len(new_nd) else set()
    is_nd = prev.suite.isin(SUITES).to_numpy()
    replaced = ~is_nd & bool((~df.suite.isin(SUITES)).any())
    if is_nd.any() and len(new_keys):
        replaced[is_nd] = [k in new_keys for k in _keys(prev[is_nd])]
    keep = prev[~replaced]
    log(f"kept {len(keep)} rows of {old} ({int((~replaced & is_nd).sum())} of "
        "them nd rows of cases not re-measured)")
    return pd.concat([keep, df], ignore_index=True, sort=False)


def override(cfg: dict, items) -> dict:
    """``cfg`` with ``KEY=JSON`` items applied (``--nd`` of benchmarks.run), e.g.
    ``dims=[3]``, ``etas=[2.0]``, ``methods=["rk2"]``, ``sides={"3": [31, 99]}``; the
    keys of ``sides`` and ``build_sides`` become ints.  KeyError for an unknown key."""
    cfg = dict(cfg)
    for item in items:
        key, _, value = item.partition("=")
        if key not in cfg:
            raise KeyError(f"--nd {key!r}: not a key of the nd config ({', '.join(cfg)})")
        v = json.loads(value)
        if key in ("sides", "build_sides"):
            v = {**cfg[key], **{int(k): list(s) for k, s in v.items()}}
        if key == "memory":
            v = [tuple(x) for x in v]
        cfg[key] = v
    return cfg


# ------------------------------------------------------------------- workers


def _status(field_name: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field_name + ":"):
            return int(line.split()[1]) * 1024
    raise KeyError(field_name)


def _malloc_trim() -> None:
    """Give the heap's free memory back to the system (glibc), so the baseline is tight."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def _reset_peak() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def memory_worker(method: str, d: int, side: int, eta: float) -> dict:
    """Peak RSS per particle of the inputs, of prepare + bind + one evaluation, and of
    the evaluation alone (module docstring)."""
    import gc

    import sphconv.api as api
    from sphconv.methods import METHODS

    x, vol = lattice(d, 4)
    call, _ = api.bind(method, api.prepare(x, vol, eta / 4, KERNEL), field(x))
    call()  # load the code; the baseline includes Numba's thread pool
    del call, x, vol
    compiled = int(sum(METHODS[method].nd_routine.stats.cache_misses.values())) > 0
    gc.collect()  # a compile's garbage freed now would lower the RSS during the steps
    _malloc_trim()
    ok = _reset_peak()
    base = _status("VmRSS")
    x, vol = lattice(d, side)
    f = field(x)
    hwm_inputs = _status("VmHWM")
    ok = _reset_peak() and ok
    base2 = _status("VmRSS")
    p = api.prepare(x, vol, eta / side, KERNEL)
    call, res = api.bind(method, p, f)
    call()
    hwm_engine = _status("VmHWM")
    ok = _reset_peak() and ok
    base3 = _status("VmRSS")
    call()
    hwm_call = _status("VmHWM")
    n = int(x.shape[0])
    total = max(hwm_inputs, hwm_engine) - base
    return {"n": n, "n_candidates": int(p.neighbours.n_pairs_estimate),
            "rss_baseline_bytes": base, "peak_delta_bytes": total,
            "bytes_per_particle": total / n,
            "inputs_bytes_per_particle": (hwm_inputs - base) / n,
            "engine_bytes_per_particle": (hwm_engine - base2) / n,
            "kernel_bytes_per_particle": (hwm_call - base3) / n,
            "threads_used": int(call.threads), "peak_reset": ok,
            "compiled_in_worker": compiled}


def compile_worker(method: str, d: int) -> dict:
    """Import, first prepare (the cell list's compile) and first evaluation of
    ``method`` in d dimensions, in this (fresh) interpreter."""
    c0 = time.process_time()
    import sphconv.api as api
    from sphconv.methods import METHODS

    imp = time.perf_counter() - _T0  # benchmarks.nd's imports, sphconv's among them
    side = 15 if d == 2 else 7
    x, vol = lattice(d, side)
    f = field(x)
    t1 = time.perf_counter()
    p = api.prepare(x, vol, 1.3 / side, KERNEL)
    prep = time.perf_counter() - t1
    t2, c2 = time.perf_counter(), time.process_time()
    call, _ = api.bind(method, p, f)
    call()
    first, first_cpu = time.perf_counter() - t2, time.process_time() - c2
    routine = METHODS[method].nd_routine
    stats = routine.stats

    return {"n": int(x.shape[0]), "import_s": imp, "prepare_first_s": prep,
            "first_call_s": first, "first_call_cpu_s": first_cpu,
            "total_cpu_s": time.process_time() - c0,
            "cache_hits": int(sum(stats.cache_hits.values())),
            "cache_misses": int(sum(stats.cache_misses.values()))}


def _interior_pairs(d: int, eta: float) -> int:
    """Neighbours of a particle far from the faces of the nodes lattice (self included):
    the integer vectors v with |v| < 2 eta."""
    r = int(math.ceil(2 * eta))
    axis = np.arange(-r, r + 1)
    grid = np.stack(np.meshgrid(*([axis] * d), indexing="ij"), axis=-1).reshape(-1, d)
    return int((np.sqrt((grid.astype(float) ** 2).sum(axis=1)) < 2 * eta).sum())


def estimate_s(cfg: dict, rates) -> dict:
    """Seconds the ``nd_rates`` suite of ``cfg`` would take, per (d, eta), at the
    one-thread rates of ``rates`` (``nd_rates`` rows of an earlier run, e.g. --quick:
    the rate at its largest N per method, d and eta; gather included), interior pair
    counts and the protocol of ``core.time_calls`` (first call, calibration, one untimed
    loop, then max(min_repeats, budget / sample) repeats; 2 threads at ~0.55x the time
    at the largest N)."""
    top = rates[(rates.suite == "nd_rates") & (rates.threads == 1) & rates.top_n.astype(bool)]
    rate = {(m, int(d), float(e)): v for m, d, e, v in
            zip(top.method, top.dim, top.eta, top.pairs_per_s_per_core)}
    out = {}
    for d in cfg["dims"]:
        for eta in cfg["etas"]:
            ppp = _interior_pairs(d, eta)
            total = 0.0
            for side in cfg["sides"][d]:
                pairs = ppp * (side + 1) ** d
                methods = [*cfg["methods"], GATHER]
                t = sum(pairs / rate[m, d, eta] for m in methods if (m, d, eta) in rate)
                if side == cfg["sides"][d][-1]:
                    t += 0.55 * sum(pairs / rate[m, d, eta] for m in cfg["methods"]
                                    if (m, d, eta) in rate)
                total += t * (3 + max(cfg["min_repeats"], cfg["budget_s"] / max(t, 1e-9)))
            out[d, eta] = total
    return out


def main(argv) -> None:
    what = argv[0] if argv else ""
    if what == "estimate":
        import pandas as pd

        src = argv[1] if len(argv) > 1 else str(core.ROOT / "results/bench/quick/bench.parquet")
        est = estimate_s(full_config(), pd.read_parquet(src))
        for (d, eta), v in est.items():
            print(f"{d}D eta={eta:g}: {v / 60:6.1f} min")
        print(f"nd_rates of the full run at the rates of {src}: "
              f"{sum(est.values()) / 60:.1f} min (+ build, memory, compile: ~5 min)")
        return
    if what == "memory":
        out = memory_worker(argv[1], int(argv[2]), int(argv[3]), float(argv[4]))
    elif what == "compile":
        out = compile_worker(argv[1], int(argv[2]))
    else:
        raise SystemExit("use: python -m benchmarks.nd memory METHOD D SIDE ETA | "
                         "compile METHOD D | estimate [BENCH.parquet]  (the suites run from "
                         "benchmarks.run --only nd)")
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])
