"""Where a method's cold compile goes: one JSON line per run, for a fresh interpreter.

    NUMBA_CACHE_DIR=$(mktemp -d) python -m benchmarks.compile_profile METHOD [KERNEL]

Runs the method's first call on a 1000-particle case (as ``benchmarks.worker compile``)
with Numba's event listeners installed and reports:

* ``first_call_s``, ``first_call_cpu_s``: the wall and CPU time of the call (on a
  shared machine only the CPU time is comparable between runs; every other number here
  is CPU time too);
* ``compiles``: every dispatcher compiled during it (``numba:compile`` events), with
  its inclusive time and its time net of the nested compiles it triggered;
* ``passes`` and ``function_passes``: the compiler passes (``numba:run_pass`` events),
  net of nested passes, summed by pass name, and by pass and function;
* ``llvm``, ``llvm_total_s``: LLVM's three stages per code library (function passes,
  module passes after the callees are linked in, machine code): a function linked into
  a caller is optimised and turned into machine code again in the caller's library,
  which is where most of a cold compile went before ``sphconv._jit.address_of``;
* ``llvm_lock_s``, ``compiler_lock_s``: Numba's own timers of the top-level compile.

Measurement only; nothing here is part of sphconv.
"""
from __future__ import annotations

import json
import sys
import time
from collections import defaultdict


def _cpu_recorder():
    """A ``numba.core.event.RecordingListener`` stamped with this process's CPU time
    (``time.process_time``), which other processes on the machine do not inflate."""
    from numba.core import event

    class CpuRecorder(event.RecordingListener):
        def notify(self, ev):
            self.buffer.append((time.process_time(), ev))

    return CpuRecorder()


def _nested(buffer, key):
    """``[(key, inclusive, exclusive)]`` of START/END event pairs, nesting by a stack."""
    stack, out = [], []
    for ts, ev in buffer:
        if ev.is_start:
            stack.append([key(ev), ts, 0.0])
        else:
            name, t0, child = stack.pop()
            dur = ts - t0
            out.append((name, dur, dur - child))
            if stack:
                stack[-1][2] += dur
    return out


def _llvm_timers():
    """Wrap the three LLVM stages of Numba's CPU code libraries to time them per
    library: function passes, module passes (after linking the callees in) and machine
    code (``finalize_object``)."""
    from numba.core import codegen

    times = defaultdict(float)
    lib = codegen.CPUCodeLibrary
    for attr, label in (("_optimize_functions", "function_passes"),
                        ("_optimize_final_module", "module_passes"),
                        ("_finalize_specific", "machine_code")):
        orig = getattr(codegen.JITCodeLibrary if attr == "_finalize_specific" else lib, attr)

        def wrapped(self, *a, _orig=orig, _label=label):
            t = time.process_time()
            try:
                return _orig(self, *a)
            finally:
                name = self.name.split("$")[0].rsplit(".", 1)[-1]
                times[(_label, name)] += time.process_time() - t

        setattr(codegen.JITCodeLibrary if attr == "_finalize_specific" else lib, attr, wrapped)
    return times


def profile(method: str, kernel: str = "cubic_spline") -> dict:
    import numpy as np
    llvm = _llvm_timers()
    from numba.core import event

    import sphconv
    from sphconv.api import evaluate_into
    from sphconv.methods import METHODS

    x, vol = sphconv.make_particles("cells", 0.0, 1.0, 1e-3)
    prep = sphconv.prepare(x, vol, 3e-3, kernel)
    meth = METHODS[method]
    f = np.sin(prep.x)
    comp, passes = _cpu_recorder(), _cpu_recorder()
    with event.install_listener("numba:compile", comp), \
            event.install_listener("numba:run_pass", passes):
        t0, c0 = time.perf_counter(), time.process_time()
        evaluate_into(prep, meth, f, 1e12, prep.new_result())
        t1, c1 = time.perf_counter(), time.process_time()

    compiles = _nested(comp.buffer, lambda ev: (
        f"{ev.data['dispatcher'].py_func.__module__}.{ev.data['dispatcher'].__name__}"
        f"{tuple(str(a) for a in ev.data['args'])}"))
    by_pass = defaultdict(float)
    by_fn_pass = defaultdict(float)
    for (name, qual), _inc, exc in _nested(passes.buffer, lambda ev: (
            ev.data["name"].split(" [")[0], ev.data["qualname"])):
        by_pass[name] += exc
        by_fn_pass[f"{name} {qual}"] += exc
    timers = {}
    for _sig, cres in meth.routine.overloads.items():
        timers = dict(cres.metadata.get("timers", {}))
    return {
        "method": method, "kernel": kernel, "first_call_s": t1 - t0, "first_call_cpu_s": c1 - c0,
        "compiles": [{"what": n, "inclusive_s": round(i, 3), "own_s": round(e, 3)}
                     for n, i, e in sorted(compiles, key=lambda c: -c[1])],
        "passes": {k: round(v, 3) for k, v in
                   sorted(by_pass.items(), key=lambda kv: -kv[1]) if v >= 0.01},
        "llvm": {f"{k[0]} {k[1]}": round(v, 3) for k, v in
                 sorted(llvm.items(), key=lambda kv: -kv[1]) if v >= 0.02},
        "llvm_total_s": {lab: round(sum(v for k, v in llvm.items() if k[0] == lab), 3)
                         for lab in ("function_passes", "module_passes", "machine_code")},
        "function_passes": {k: round(v, 3) for k, v in
                            sorted(by_fn_pass.items(), key=lambda kv: -kv[1]) if v >= 0.05},
        "llvm_lock_s": timers.get("llvm_lock"), "compiler_lock_s": timers.get("compiler_lock"),
    }


if __name__ == "__main__":
    print(json.dumps(profile(*sys.argv[1:]), indent=1))
