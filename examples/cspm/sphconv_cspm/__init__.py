"""The corrective smoothed particle method (CSPM) first derivative, as a sphconv plugin.

Chen, Beraun and Carney (1999), "A corrective smoothed particle method for boundary value
problems in heat conduction", Int. J. Numer. Meth. Engng 46, 231-252, normalise each
component of the SPH gradient by its own first moment (the diagonal of kgc's matrix):

    (df/dx_k)_i = sum_j V_j (f_j - f_i) dW_ij/dx_k  /  sum_j V_j (x_j - x_i)_k dW_ij/dx_k

In sphconv's pair quantities (``sphconv.plugin.Pairs``: ``s = (x_i - x_j) / h``,
``gw = h V_j grad_i W_ij``) the numerator is ``sum (f_j - f_i) gw_k / h`` and the
denominator ``-sum s_k gw_k``, which is 1 inside a lattice and 1/2 at a flat face, so
``cond = max_k 1 / den_k`` (kgc's 1D measure).  It reproduces constants everywhere
(degree 0); linear fields only where the support's off-diagonal moments
``sum V_j (x_j - x_i)_l dW_ij/dx_k`` (l != k) vanish: in 1D always (there it is kgc), in
2D and 3D inside a lattice and at its faces but not at its edges and corners, nor on
irregular particles.  A particle needs d + 1 neighbours (``needs="linear"``) like kgc.

``cspm`` is written in Numba with the building blocks of ``sphconv.plugin``; ``cspm_numpy``
is the same formula in NumPy, to show that plain NumPy methods run and are timed the same
way (and what Numba buys).
"""
from __future__ import annotations

import numpy as np
from numba import prange

import sphconv.plugin as sp

__all__ = ["cspm", "cspm_numpy"]

_REF = "Chen, Beraun and Carney (1999), IJNME 46:231, diagonal first-moment normalisation"


@sp.jit(parallel=True)
def _cspm(start, s, gw, j, f, h, cond_limit, need, grad, cond, flag):
    n = start.size - 1
    d = s.shape[1]
    m = f.shape[1]
    for i in prange(n):
        a, b = start[i], start[i + 1]
        if b - a < need:
            flag[i] = sp.FLAG_FEW
            continue
        worst = 0.0
        singular = False
        for k in range(d):
            den = 0.0
            for p in range(a, b):
                den -= s[p, k] * gw[p, k]
            if not den > 0.0:
                singular = True
                break
            worst = max(worst, 1.0 / den)
            for c in range(m):
                num = 0.0
                for p in range(a, b):
                    num += (f[j[p], c] - f[i, c]) * gw[p, k]
                grad[i, c, k] = num / h / den
        if singular:
            cond[i] = np.inf
            flag[i] = sp.FLAG_SINGULAR
            continue
        cond[i] = worst
        if worst > cond_limit:
            flag[i] = sp.FLAG_ILLCOND


@sp.method(degree=0, needs="linear", reference=_REF,
           description="CSPM: each gradient component normalised by its own first moment")
def cspm(ctx):
    p = ctx.pairs
    _cspm(p.start, p.s, p.gw, p.j, ctx.f, ctx.h, ctx.cond_limit, ctx.dim + 1, ctx.grad,
          ctx.cond, ctx.flag)


@sp.method(degree=0, needs="linear", reference=_REF,
           description="CSPM in plain NumPy (the same formula as cspm)")
def cspm_numpy(ctx):
    p = ctx.pairs
    counts = p.counts
    i = np.repeat(np.arange(ctx.n), counts)
    seg = p.start[:-1]
    few = counts < ctx.dim + 1
    den = -np.add.reduceat(p.s * p.gw, seg, axis=0)          # (n, d)
    df = ctx.f[p.j] - ctx.f[i]                               # (P, m)
    for k in range(ctx.dim):
        num = np.add.reduceat(df * p.gw[:, k:k + 1], seg, axis=0)   # (n, m)
        with np.errstate(divide="ignore", invalid="ignore"):
            ctx.grad[:, :, k] = num / ctx.h / den[:, k:k + 1]
    singular = ~(den > 0.0).all(axis=1) & ~few
    with np.errstate(divide="ignore"):
        cond = np.max(1.0 / den, axis=1)
    ctx.cond[~few] = np.where(singular, np.inf, cond)[~few]
    ctx.flag[few] = sp.FLAG_FEW
    ctx.flag[singular] = sp.FLAG_SINGULAR
    ctx.flag[~few & ~singular & (ctx.cond > ctx.cond_limit)] = sp.FLAG_ILLCOND
