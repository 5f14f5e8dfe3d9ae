"""Where the cells engine's gather spends its time: the profile behind the missed nD rate
targets (results/bench/nd_gather_profile.txt).

    python -m benchmarks.nd_gather_profile [D] [SIDE] [ETA]     # default 2 1000 1.3

The gather of ``sphconv.methods.cells.engine`` (``gather``), rebuilt stage by stage from the
same jitted pieces on the nodes lattice of [0, 1]^d, one thread, process CPU time (best
of 3 after a warm-up): (1) the candidate scan of the stencil runs with the r^2
pre-filter and the exact sqrt test; (2) plus the batched shape evaluation through the
kernel's address (``sphconv.kernels.shape_eval``); (3) plus the scaled values (V W, h V grad
W, s).  The difference between consecutive stages is that stage's cost.  A profiler
cannot name jitted frames here (perf sees anonymous addresses), hence the stages.
"""
from __future__ import annotations

import math
import sys
import time

import numba
import numpy as np
from numba import int64, njit, uint64

from sphconv.api import prepare
from sphconv.kernels.index import shape_eval
from sphconv.neighbours.cells import stencil_runs


@njit(error_model="numpy")
def _stages(x, vol, h, sid, qscale, norm, radius, start, shape, stage):
    lo = np.empty(9, np.int64)
    hi = np.empty(9, np.int64)
    cap = 8192
    d = len(shape)
    J = np.empty(cap, np.int64)
    R = np.empty(cap)
    Q = np.empty(cap)
    S = np.empty(d * cap)
    B = np.empty(d * cap)
    A = np.empty(cap)
    W = np.empty(cap)
    D = np.empty(cap)
    r2hi = radius * radius * (1 + 1e-14)
    hd = h ** d
    ih, ihd, nq, qh = 1 / h, 1 / hd, norm * qscale, qscale / h
    tot = 0
    for c in range(start.size - 1):
        if start[c + 1] == start[c]:
            continue
        nr = stencil_runs(start, shape, c, lo, hi)
        for i in range(start[c], start[c + 1]):
            cnt = 0
            for r in range(nr):
                for j in range(lo[r], hi[r]):
                    r2 = 0.0
                    for k in range(d):
                        t = x[i, k] - x[j, k]
                        S[k * cap + cnt] = t
                        r2 += t * t
                    J[cnt] = j
                    R[cnt] = r2
                    cnt += 1 if r2 < r2hi else 0
            for t in range(uint64(cnt)):
                dist = math.sqrt(R[t])
                R[t] = dist
                Q[t] = dist * qh if dist < radius else np.inf
            if stage >= 2:
                shape_eval(sid, Q, int64(cnt), W, D, True)
            if stage >= 3:
                for t in range(uint64(cnt)):
                    j = uint64(J[t])
                    vj = vol[j] * ihd
                    rs = R[t] * ih
                    g = vj * nq * D[t] / (rs if rs > 0.0 else np.inf)
                    for k in range(d):
                        e = uint64(k) * uint64(cap) + t
                        sk = S[e] * ih
                        S[e] = sk
                        B[e] = g * sk
                    A[t] = vj * norm * W[t]
            tot += cnt
    return tot


def main(argv) -> None:
    d = int(argv[0]) if argv else 2
    side = int(argv[1]) if len(argv) > 1 else 1000
    eta = float(argv[2]) if len(argv) > 2 else 1.3
    numba.set_num_threads(1)
    dx = 1.0 / side
    axes = [np.linspace(0.0, 1.0, side + 1)] * d
    x = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, d)
    prep = prepare(x, np.full(len(x), dx ** d), eta * dx)
    cl = prep.neighbours
    pairs = cl.n_pairs
    args = (cl.x, prep.volume, prep.h, prep.kernel.index, prep.qscale, prep.norm, prep.radius,
            cl.start, cl.shape)
    names = {1: "candidate scan + exact test", 2: "+ shape evaluation", 3: "+ scaled values"}
    print(f"d={d} N={len(x)} eta={eta}: {pairs / len(x):.1f} pairs and "
          f"{cl.n_pairs_estimate / len(x):.1f} candidates per particle, one thread")
    prev = 0.0
    for stage in (1, 2, 3):
        _stages(*args, stage)
        best = min(_timed(args, stage) for _ in range(3))
        print(f"  stage {stage} {names[stage]:<30} {best:7.3f} s  {best / pairs * 1e9:6.2f} "
              f"ns/pair (this stage {(best - prev) / pairs * 1e9:5.2f})")
        prev = best


def _timed(args, stage) -> float:
    t = time.process_time()
    _stages(*args, stage)
    return time.process_time() - t


if __name__ == "__main__":
    main(sys.argv[1:])
