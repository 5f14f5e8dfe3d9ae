"""Measurements that need a fresh interpreter; each prints one JSON line.

    python -m benchmarks.worker compile METHOD   # run with NUMBA_CACHE_DIR set
    python -m benchmarks.worker gradient METHOD  # likewise
    python -m benchmarks.worker memory METHOD N ETA

``compile``: times ``import sphconv``, the neighbour search's first call and the
method's first call on a 1000-particle case (jitting or loading from the cache in
NUMBA_CACHE_DIR), wall clock and this process's CPU time (``*_cpu_s``: what other work
on the machine does not inflate), and reports the cache hits and misses of the routine
and of the kernel's pair table (``sphconv.kernels.index.kernel_code``, compiled apart from the
routines), so that a second run with the same directory shows whether anything was
recompiled.

``gradient``: the same for one whole ``sphconv.gradient`` call (validation, windows,
routine) in a fresh interpreter: what a new user's first call costs.

``memory``: peak resident set size above the interpreter's baseline.  The baseline
is taken after importing sphconv and running the method once on a tiny case (code
loaded from the cache), then the kernel's peak RSS is reset (``/proc/self/clear_refs``)
and the whole public pipeline runs at N particles: ``make_particles``, the field,
``sphconv.gradient``.  Peak minus baseline, over N, is ``bytes_per_particle``.  A
second measurement, ``kernel_bytes_per_particle``, resets the peak again once the
inputs, windows and outputs exist and times only the jitted call: the evaluation's
own extra memory (its per-chunk scratch), which would be ~100 bytes per pair with a
pair list.  RSS sees Numba's allocations, which tracemalloc does not.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path


def _status(field: str) -> int:
    """A ``kB`` line of /proc/self/status, in bytes."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) * 1024
    raise KeyError(field)


def _reset_peak() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def _clocks():
    return time.perf_counter(), time.process_time()


def _since(start) -> tuple[float, float]:
    t, c = _clocks()
    return t - start[0], c - start[1]


def _cache_counts(meth) -> dict:
    from sphconv.kernels.index import kernel_code

    def total(disp, what):
        return int(sum(getattr(disp.stats, what).values()))

    return {"cache_hits": total(meth.routine, "cache_hits"),
            "cache_misses": total(meth.routine, "cache_misses"),
            "table_cache_hits": total(kernel_code, "cache_hits"),
            "table_cache_misses": total(kernel_code, "cache_misses")}


def compile_times(method: str) -> dict:
    t0 = _clocks()
    import numpy as np

    import sphconv
    from sphconv.api import evaluate_into
    from sphconv.methods import METHODS

    imp = _since(t0)
    t1 = _clocks()
    x, vol = sphconv.make_particles("cells", 0.0, 1.0, 1e-3)
    prep = sphconv.prepare(x, vol, 3e-3)
    win = _since(t1)
    meth = METHODS[method]
    t2 = _clocks()
    evaluate_into(prep, meth, np.sin(prep.x), 1e12, prep.new_result())
    first = _since(t2)
    return {"import_s": imp[0], "windows_first_call_s": win[0], "first_call_s": first[0],
            "windows_first_call_cpu_s": win[1], "first_call_cpu_s": first[1],
            **_cache_counts(meth)}


def gradient_times(method: str) -> dict:
    t0 = _clocks()
    import numpy as np

    import sphconv
    from sphconv.methods import METHODS

    imp = _since(t0)
    x, vol = sphconv.make_particles("cells", 0.0, 1.0, 1e-3)
    t1 = _clocks()
    sphconv.gradient(method, x, vol, np.sin(x), 3e-3)
    first = _since(t1)
    return {"import_s": imp[0], "gradient_first_call_s": first[0],
            "gradient_first_call_cpu_s": first[1], **_cache_counts(METHODS[method])}


def memory(method: str, n: int, eta: float) -> dict:
    import numpy as np

    import sphconv
    from sphconv.api import evaluate_into
    from sphconv.methods import METHODS

    from .core import field

    meth = METHODS[method]
    x, vol = sphconv.make_particles("cells", 0.0, 1.0, 1.0 / 64)
    sphconv.gradient(method, x, vol, np.sin(x), eta / 64)  # load the code, warm up
    reset_ok = _reset_peak()
    base = _status("VmRSS")
    peak_before = _status("VmHWM")

    x, vol = sphconv.make_particles("cells", 0.0, 1.0, 1.0 / n)
    f = field(x)
    res = sphconv.gradient(method, x, vol, f, eta / n)
    peak = _status("VmHWM")
    n_part = int(x.size)
    n_pairs = int(res.n_neighbours.sum())
    del res

    # the jitted evaluation alone, everything it reads and writes already allocated
    prep = sphconv.prepare(x, vol, eta / n)
    out = prep.new_result()
    for a in (out.grad, out.cond, out.flag):
        a[:] = 0  # touch the pages, so that the peak below is the call's own memory
    reset_ok = _reset_peak() and reset_ok
    base2 = _status("VmRSS")
    evaluate_into(prep, meth, f, 1e12, out)
    peak2 = _status("VmHWM")
    return {
        "n": n_part, "n_pairs": n_pairs, "rss_baseline_bytes": base,
        "peak_rss_bytes": peak, "peak_delta_bytes": peak - base,
        "bytes_per_particle": (peak - base) / n_part,
        "kernel_peak_delta_bytes": peak2 - base2,
        "kernel_bytes_per_particle": (peak2 - base2) / n_part,
        "peak_reset": reset_ok, "peak_before_reset_bytes": peak_before,
    }


def main(argv) -> None:
    what = argv[0]
    if what == "compile":
        out = compile_times(argv[1])
    elif what == "gradient":
        out = gradient_times(argv[1])
    elif what == "memory":
        out = memory(argv[1], int(argv[2]), float(argv[3]))
    else:
        raise SystemExit(f"unknown worker task {what!r}; use compile, gradient or memory")
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])
