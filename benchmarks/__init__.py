"""Performance benchmarks of sphconv's gradient kernels.

Usage
-----
::

    python -m benchmarks.run            # full suite -> results/bench/
    python -m benchmarks.run --quick    # CI smoke test (< 60 s) -> results/bench/quick/
    python -m benchmarks.run --out DIR  # elsewhere
    python -m benchmarks.cells_vs_line  # the cells engine at d = 1 against the line engine

What it writes
--------------
``bench.csv`` and ``bench.parquet``: one tidy row per measurement, with the columns

* ``suite``: ``n_sweep`` (time against N), ``threads`` (1..all cores), ``ratio``
  (rk2 against the NumPy reference and against sph), ``compile``, ``memory``;
* the case: ``method, kernel, layout, eta, n, n_pairs, threads`` (``n_pairs`` counts
  the ordered pairs (i, j) evaluated, the particle itself included);
* timings: ``time_median_s`` (the time), ``time_min_s, time_max_s, time_q1_s,
  time_q3_s, repeats``, ``warmup_s`` (the first call, excluded), ``cpu_median_s``
  (process CPU time of the same runs); ``pairs_per_s``, ``pairs_per_s_per_core``,
  ``ns_per_pair`` (per core), ``speedup`` (threads suite);
* compile: ``compile_s`` (first call in a fresh interpreter with an empty
  NUMBA_CACHE_DIR), ``cache_load_s`` and ``warm_cache_misses`` (a second interpreter on
  the same directory: 0 misses means nothing was recompiled);
* memory: ``bytes_per_particle`` (peak RSS of the public pipeline above the
  interpreter's baseline, over N) and ``kernel_bytes_per_particle`` (the jitted call
  alone);
* provenance: ``cpu_model, n_cpus, python, numpy, numba, llvmlite, threading_layer,
  numba_max_threads, git_commit, mode, started_utc, load_avg_start, load_avg_end``, and
  what decides whether another machine gives the same numbers (read by
  ``sphconv.results.machine``, as in every manifest): ``cpu_flags, numpy_simd_baseline,
  numpy_simd_dispatch, numpy_cpu_features, libc``.

Figures (PNG, drawn from the table only): ``time_vs_n``, ``pair_rate_vs_n``,
``threads_and_rates``, ``compile``, ``memory``; and ``targets.md``, the issue's
targets with the measured values, met or not and by how much.

Protocol (benchmarks/core.py): the timed call is the jitted routine on a ``Prepared``
built once (``sphconv.api.evaluate_into``); median of interleaved repeats after a
warm-up.  The machine may be shared: compare ``cpu_median_s`` with ``time_median_s``
and the load averages before reading much into a small difference.  ``numpy_ref.py`` is the
vectorised NumPy rk2 used as the
speed reference; it is bit-identical to sphconv's rk2 (tests/test_bench_smoke.py).
"""
