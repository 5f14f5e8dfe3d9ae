"""The largest sizes a study file, a command-line option or an API call may ask for.

Contract
--------
Every count and size that follows from a configuration is checked against these caps
arithmetically (Python ints and floats, ``math.isfinite``) before anything is built,
so that an absurd value is refused at once with a message naming its key, instead of
a hang, an unbounded allocation or an ``OverflowError``.  The caps are far beyond
any useful study (the paper's has 352 scene rows and at most 20481 particles a case,
the stress study 1548 rows and 2e7 intervals in its finest case) and far below what would exhaust
the arithmetic; the memory estimate of a run (``sphconv.run.runner.check_memory``)
refuses a case that does not fit in memory well before :data:`MAX_INTERVALS`.

No imports from sphconv: every module may use these.
"""
from __future__ import annotations

__all__ = ["MAX_STUDY_BYTES", "MAX_ROWS", "MAX_INTERVALS", "MAX_PARTICLES", "MAX_DX_LEVELS",
           "MAX_REPEATS",
           "MAX_BUDGET_S", "MAX_DEGREE", "MAX_WORKERS", "MAX_RETRIES", "MAX_SEED"]

#: A study file larger than this (4 MiB) is refused before it is parsed; the paper's
#: is 8 kB.
MAX_STUDY_BYTES = 4 * 2**20
#: (scene, case) rows of one study, summed over its scenes before they are expanded;
#: at 1 ms a case, 10^5 cases take more than a day.
MAX_ROWS = 100_000
#: Intervals N = (b - a) / dx of one case (the particles number N or N + 1): 2^31, so
#: that a count always fits in 32 bits; 2^31 particles need about 240 GB.
MAX_INTERVALS = 2**31
#: Particles of one case in d = 2 or 3, the product of the per-axis counts (each axis is
#: also held to MAX_INTERVALS): the same 2^31, so that a particle index fits in 32 bits
#: as in 1D; 2^31 particles in 3D need 51 GB for their positions alone.
MAX_PARTICLES = 2**31
#: Levels of one ``dx = { start, ratio, levels }`` rule: 100 halvings of a spacing
#: pass every float64 spacing a case can use (:data:`MAX_INTERVALS` stops them first).
MAX_DX_LEVELS = 100
#: ``min_repeats`` and ``max_repeats`` of a scene's timing.
MAX_REPEATS = 1_000_000
#: ``budget_s`` of a scene's timing, and ``--budget``: one hour of timing a case.
MAX_BUDGET_S = 3600.0
#: Degree of a test function: ``p`` of ``power``, ``len(coeffs) - 1`` of ``poly``.
MAX_DEGREE = 1000
#: Worker processes (``jobs``) and Numba threads per worker (``threads_per_worker``).
MAX_WORKERS = 4096
#: Times a failed case is run again (``retries``).
MAX_RETRIES = 100
#: Largest seed: the tables store seeds as 64-bit signed integers (as TOML does).
MAX_SEED = 2**63 - 1
