"""sph, sph_diff, kgc and cgck on the line engine: no matrix, at most a 1x1 correction.

Each routine has the shared signature of ``sphconv.methods.registry`` and follows its
rules.  Notation of ``sphconv.methods.line.engine``: ``s = (x_i - x_j) / h``,
``a = V_j W_j``, ``b = h V_j dW_j/dx_i``; sums run over the window of particle i.

* ``sph``       eq. 3b: ``h grad = sum f_j b``; reproduces nothing, needs 1 neighbour;
* ``sph_diff``  eq. 6 with L = 1: ``h grad = sum (f_j - f_i) b``; constants;
* ``kgc``       eqs 4-6: ``grad = sum (f_j - f_i) b / (A h)`` with ``A = -sum s b``
                (``sum V (x_j - x_i) dW/dx_i``, continuum value 1 inside, 1/2 at an
                end); degree 1, needs 2 neighbours;
* ``cgck``      eqs 7-12: the L-corrected gradient of the Shepard kernel, summing f_j
                (eq. 12); degree 1, needs 2 neighbours.

``cond`` is NaN for sph and sph_diff (they invert nothing), ``1 / |A|`` for kgc (the
amplification the correction applies) and ``max(1 / |A|, 1 / M_0)`` for cgck, whose
Shepard denominator ``M_0 = sum a`` is a second division.  A zero ``A`` (or a
non-positive ``M_0``) is flagged singular.

Why the routines look alike: each is a module-level jitted function with the shared
signature, a chunk function and an accumulator, because Numba caches only functions
defined at module level (a factory or closure making them could not be cached); what
they share is in ``line`` (``_run_chunks``, ``_accumulate``, ``first_flag``).
"""
from __future__ import annotations

import numpy as np
from numba import uint64

from sphconv._jit import jit
from sphconv.statuses import FLAG_OK
from sphconv.methods.line.engine import _CHUNK, _LIGHT, _R, _ROW, _accumulate, _few, first_flag, _run_chunks

__all__ = ["sph_routine", "sph_diff_routine", "kgc_routine", "cgck_routine"]


@jit(inline=True)
def _acc_sph(acc, p, s, a, b, fj, fi):
    acc[p] += fj * b


@jit(inline=True)
def _acc_sph_diff(acc, p, s, a, b, fj, fi):
    acc[p] += (fj - fi) * b


@jit(wrappers=False)
def _finish_plain(acc, c0, c1, h, grad, cond, flag):
    for q in range(uint64(c1 - c0)):
        i = uint64(c0) + q
        grad[i] = acc[q] / h
        cond[i] = np.nan
        flag[i] = FLAG_OK


@jit(wrappers=False)
def _sph_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
               c0, c1):
    acc = _accumulate(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, _LIGHT, _acc_sph,
                      False)
    _finish_plain(acc, c0, c1, h, grad, cond, flag)


@jit(parallel=True)
def sph_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eq. 3b: grad = sum V f_j dW/dx_i."""
    _run_chunks(_sph_chunk, _LIGHT, x, vol, f, h, kid, qscale, norm, lo, hi, order,
                cond_limit, grad, cond, flag)


@jit(wrappers=False)
def _sph_diff_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
                    c0, c1):
    acc = _accumulate(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, _LIGHT, _acc_sph_diff,
                      False)
    _finish_plain(acc, c0, c1, h, grad, cond, flag)


@jit(parallel=True)
def sph_diff_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eq. 6 with L = 1: grad = sum V (f_j - f_i) dW/dx_i."""
    _run_chunks(_sph_diff_chunk, _LIGHT, x, vol, f, h, kid, qscale, norm, lo, hi, order,
                cond_limit, grad, cond, flag)


@jit(inline=True)
def _acc_kgc(acc, p, s, a, b, fj, fi):
    acc[p] += s * b
    acc[p + _R[1]] += (fj - fi) * b


@jit(wrappers=False)
def _kgc_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
               c0, c1):
    acc = _accumulate(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, 2 * _ROW, _acc_kgc,
                      False)
    for q in range(uint64(c1 - c0)):
        i = uint64(c0) + q
        # this method's own accumulator rows, in the order its _acc_ function writes them
        d1 = acc[q]
        g0 = acc[q + _R[1]]
        big_a = -d1  # sum V (x_j - x_i) dW/dx_i, continuum value 1
        ci = 1.0 / abs(big_a) if big_a != 0.0 else np.inf
        fl = first_flag(_few(lo, hi, i, 2), big_a == 0.0, ci > cond_limit)
        cond[i] = ci
        flag[i] = fl
        grad[i] = g0 / (big_a * h) if fl == FLAG_OK else np.nan


@jit(parallel=True)
def kgc_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eqs 4-6: L_i = (sum V (x_j - x_i) dW)^-1, grad = L sum V (f_j - f_i) dW."""
    _run_chunks(_kgc_chunk, _CHUNK, x, vol, f, h, kid, qscale, norm, lo, hi, order,
                cond_limit, grad, cond, flag)


@jit(inline=True)
def _acc_cgck(acc, p, s, a, b, fj, fi):
    acc[p] += a
    acc[p + _R[1]] += a * s
    acc[p + _R[2]] += b
    acc[p + _R[3]] += b * s
    acc[p + _R[4]] += fj * a
    acc[p + _R[5]] += fj * b


@jit(wrappers=False)
def _cgck_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
                c0, c1):
    acc = _accumulate(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, 6 * _ROW, _acc_cgck,
                      True)
    for q in range(uint64(c1 - c0)):
        i = uint64(c0) + q
        # this method's own accumulator rows, in the order its _acc_ function writes them
        m0 = acc[q]
        m1 = acc[q + _R[1]]
        d0 = acc[q + _R[2]]
        d1 = acc[q + _R[3]]
        f0 = acc[q + _R[4]]
        g0 = acc[q + _R[5]]
        # h V_j grad W0_j = (b_j - a_j gamma) / m0 with gamma = d0 / m0 (eqs 8-9)
        gam = d0 / m0
        big_a = (-d1 + m1 * gam) / m0  # eq. 11, sum V (x_j - x_i) grad W0_j
        ci = 1.0 / abs(big_a) if big_a != 0.0 else np.inf
        ci = max(ci, 1.0 / m0)
        fl = first_flag(_few(lo, hi, i, 2), (big_a == 0.0) | (not m0 > 0.0), ci > cond_limit)
        cond[i] = ci
        flag[i] = fl
        grad[i] = (g0 - f0 * gam) / (m0 * big_a * h) if fl == FLAG_OK else np.nan


@jit(parallel=True)
def cgck_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eqs 7-12: L-corrected gradient of the Shepard kernel, summing f_j (eq. 12)."""
    _run_chunks(_cgck_chunk, _CHUNK, x, vol, f, h, kid, qscale, norm, lo, hi, order,
                cond_limit, grad, cond, flag)
