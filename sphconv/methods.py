"""Gradient methods: one jitted kernel each behind one shared signature, and a registry.

Shared signature (all arguments plain arrays, numbers or jitted functions)::

    kernel(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit,
           grad, cond, flag)

* ``x, vol, f``   float64 positions (sorted), volumes and field values;
* ``h``           smoothing length; ``kid, qscale, norm`` the kernel's registry index
                  and the two numbers of ``Kernel.scaled`` (kernels.py);
* ``lo, hi``      the neighbour window of each particle (neighbours.py);
* ``order``       the polynomial order p of the reproducing-kernel family (others ignore it);
* ``cond_limit``  a particle whose scaled condition number exceeds it is flagged;
* outputs ``grad`` (float64), ``cond`` (float64) and ``flag`` (int8), one per particle.

Notation: for neighbour j of particle i, ``s = (x_i - x_j) / h`` (the scaled offset),
``a_j = V_j W_j`` and ``b_j = h V_j dW_j/dx_i``.  Every method accumulates, in one
pass over the window, the moments ``M_k = sum a s^k``, ``D_k = sum b s^k`` and the
field sums ``F_k = sum f a s^k``, ``G_k = sum f b s^k`` it needs, then assembles
the gradient from them.  All moment matrices are built in s, so they are O(1)
whatever dx and eta are.

Flags: 0 ok, 1 fewer neighbours than the method needs, 2 singular (zero or
non-positive pivot), 3 ill-conditioned (``cond > cond_limit``).  A flagged
particle's gradient is NaN, never a silent finite value.

``cond`` is the 1-norm condition number of the moment matrix in s for the
reproducing kernels; for kgc and cgck, whose "matrix" is the 1x1 normalisation
A_i (continuum value 1 inside, 1/2 at an end), it is ``1 / |A_i|``, the
amplification the correction applies.  Methods that invert nothing report NaN.

How the kernels run (performance, not part of the contract)
-----------------------------------------------------------
Particles are processed in chunks of ``_CHUNK`` (one ``prange`` iteration each),
split into blocks whose windows have similar extents.  For a block, ``pair_table``
(kernels.py) evaluates s, w and dw once per unordered pair, and the pairs are then
swept by offset ``d = j - i``: for each d one loop over the block's particles, which
LLVM vectorises, adding into per-particle accumulator rows.  Each particle still
receives its terms in ascending j, with the same floating-point operations as the
per-pair formula ``_pair``, so the results are bit-identical to a plain double loop
over the window; slots outside a particle's window add an exact zero (accumulators
start at +0.0 and so never become -0.0).  The per-particle finish is written
branch-free so that it vectorises too; for the rk_p family ``_rkp_finish`` runs the
small Cholesky solves of ``_cholesky_inverse`` and ``_chol_solve`` (kept as the
per-particle reference) for a whole chunk at once.  Chunks are 256 particles (512 for
the one-accumulator sph and sph_diff).  Scratch is per chunk and O(chunk x window):
no pair list, nothing of size N beyond the arguments.

To add a method: write its jitted kernel with the shared signature (usually an
``_acc_*`` function for ``_sweep`` and a finish loop) and add one ``Method`` entry
to ``METHODS``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import int64, njit, prange, uint64

from .kernels import pair_table, shape_dw, shape_w

__all__ = ["Method", "METHODS", "get_method", "FLAG_NAMES", "MAX_ORDER"]

FLAG_OK, FLAG_FEW, FLAG_SINGULAR, FLAG_ILLCOND = 0, 1, 2, 3
FLAG_NAMES = {0: "ok", 1: "too_few_neighbours", 2: "singular", 3: "ill_conditioned"}
MAX_ORDER = 6
_CHUNK = 256
_LIGHT = 512  # chunk of the one-accumulator methods (sph, sph_diff): less overhead per pair
# Accumulator row r of a chunk starts at r * _ROW.  The padding keeps rows from being a
# multiple of 4 KiB apart (a load then waits on an unrelated store to the row 4 KiB
# below: 4K aliasing, about 20% of the sweep time of rk2).  Unsigned offsets keep Numba
# from emitting negative-index wraparound, which would stop LLVM from vectorising.
_ROW = _CHUNK + 8
_ROWU = np.uint64(_ROW)
_R = tuple(np.uint64(r * _ROW) for r in range(16))


@njit
def _pair(x, vol, h, kid, qscale, norm, i, j):
    """Scaled offset s and the weights a = V W, b = h V dW/dx_i of the pair (i, j).

    The reference arithmetic: the sweeps below reproduce it bit for bit.
    """
    s = (x[i] - x[j]) / h
    q = abs(s) * qscale
    vh = vol[j] / h * norm
    a = vh * shape_w(kid, q)
    d = vh * qscale * shape_dw(kid, q)
    b = d if s > 0.0 else -d
    return s, a, b


@njit(inline="always")
def _few(lo, hi, i, need):
    return hi[i] - lo[i] < need


# ------------------------------------------------------------- the pair sweep


@njit(cache=True, error_model="numpy")
def _hull(lo, hi, i0, i1):
    """``(K, j0, j1, pairs)`` of the block [i0, i1): the largest |j - i| over its windows,
    the hull [j0, j1) of the non-empty windows and their number of pairs; ``K = -1`` if
    every window is empty.  Branch-free, so that it vectorises."""
    big = np.iinfo(np.int64).max
    kmax = -1
    j0 = big
    j1 = -1
    pairs = 0
    for i in range(uint64(i0), uint64(i1)):
        w = hi[i] - lo[i]
        some = w > 0
        # explicit compare-and-select: the forms LLVM recognises as min/max reductions
        left = int64(i) - lo[i]
        right = hi[i] - 1 - int64(i)
        k = left if left > right else right  # >= 0 for a non-empty window
        k = k if some else -1
        kmax = k if k > kmax else kmax
        a = lo[i] if some else big
        j0 = a if a < j0 else j0
        b = hi[i] if some else -1
        j1 = b if b > j1 else j1
        pairs += w if some else 0
    if kmax < 0:
        j0 = i0
    return kmax, j0, j1, pairs


@njit(cache=True, error_model="numpy")
def _worth(kmax, pairs, count):
    """Whether sweeping the 2K + 1 offsets of ``count`` particles costs < 3x their pairs."""
    return (2 * kmax + 1) * count <= 3 * pairs + 64


@njit(cache=True, error_model="numpy")
def _block_end(lo, hi, i0, c1):
    """End of the block that starts at i0: grow it while ``_worth`` holds."""
    kmax = 0
    pairs = 0
    i = i0
    while i < c1:
        w = max(hi[i] - lo[i], 0)
        k = max(kmax, i - lo[i], hi[i] - 1 - i, 0) if w > 0 else kmax
        if i > i0 and not _worth(k, pairs + w, i - i0 + 1):
            break
        kmax = k
        pairs += w
        i += 1
    return i


@njit(cache=True, error_model="numpy")
def _block_tables(x, vol, h, kid, qscale, norm, i0, i1, kmax, j0, j1, with_w):
    """Pair table of the block [i0, i1) with hull ``(kmax >= 0, j0, j1)`` (``_hull``).

    Returns ``(c0, ncol, S, Wt, Dt, vn, vq)``: ``vn[j - j0] = V_j / h * norm`` and
    ``vq = vn * qscale`` (the per-pair factors of ``_pair``), and the table documented
    in ``pair_table`` for the bases [c0, i1), ``c0 = min(i0, j0)``.
    """
    c0 = min(i0, j0)
    ncol = i1 - c0
    nt = (kmax + 1) * ncol
    m = j1 - j0
    ntab = 3 if with_w else 2
    buf = np.empty(ntab * nt + 2 * m)
    S = buf[:nt]
    Dt = buf[nt:2 * nt]
    Wt = buf[2 * nt:ntab * nt]
    vn = buf[ntab * nt:ntab * nt + m]
    vq = buf[ntab * nt + m:]
    uj0 = uint64(j0)
    for jj in range(uint64(m)):
        v = vol[uj0 + jj] / h * norm
        vn[jj] = v
        vq[jj] = v * qscale
    pair_table(kid, x, h, qscale, c0, i1, kmax, S, Wt, Dt, with_w)
    return c0, ncol, S, Wt, Dt, vn, vq


@njit(inline="always")
def _sweep(x, vol, f, h, kid, qscale, norm, lo, hi, i0, i1, kmax, j0, j1, pbase, acc,
           accumulate, with_w):
    """Call ``accumulate(acc, p, s, a, b, f_j, f_i)`` for every slot (i, j = i + d) of the
    block [i0, i1) with hull ``(kmax, j0, j1)``, d ascending, p = pbase + i - i0; a, b
    and f_j are zero where j is outside the window of i; ``a`` is computed only if
    ``with_w``.
    """
    if kmax < 0:
        return
    c0, ncol, S, Wt, Dt, vn, vq = _block_tables(
        x, vol, h, kid, qscale, norm, i0, i1, kmax, j0, j1, with_w)
    for d in range(-kmax, kmax + 1):
        ia = max(i0, j0 - d)
        ib = min(i1, j1 - d)
        if ib <= ia:
            continue
        sg = 1.0 if d >= 0 else -1.0  # s_ij = S for j >= i, -S for j < i (exact)
        toff = uint64(abs(d) * ncol + min(d, 0) + ia - c0)
        voff = uint64(ia + d - j0)
        poff = uint64(pbase + ia - i0)
        ui = uint64(ia)
        uj = uint64(ia + d)
        for t in range(uint64(ib - ia)):
            i = ui + t
            j = uj + t
            inside = (lo[i] <= int64(j)) & (int64(j) < hi[i])
            s = S[toff + t] * sg
            dd = vq[voff + t] * Dt[toff + t]
            if with_w:
                a = vn[voff + t] * Wt[toff + t]
            else:
                a = 0.0
            fv = f[j]  # loaded unconditionally: a masked load is slow
            b = dd if s > 0.0 else -dd
            a = a if inside else 0.0
            b = b if inside else 0.0
            fj = fv if inside else 0.0
            accumulate(acc, poff + t, s, a, b, fj, f[i])


@njit(inline="always")
def _sweep_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, acc, accumulate, with_w):
    """Sweep the chunk [c0, c1): as one block, or in blocks where window extents vary."""
    kmax, j0, j1, pairs = _hull(lo, hi, c0, c1)
    whole = _worth(kmax, pairs, c1 - c0)
    i0 = c0
    while i0 < c1:
        if whole:
            i1 = c1
        else:
            i1 = _block_end(lo, hi, i0, c1)
            kmax, j0, j1, pairs = _hull(lo, hi, i0, i1)
        _sweep(x, vol, f, h, kid, qscale, norm, lo, hi, i0, i1, kmax, j0, j1, i0 - c0,
               acc, accumulate, with_w)
        i0 = i1


@njit(inline="always")
def _flag(few, singular, illcond):
    """The first of FEW, SINGULAR, ILLCOND that holds, else OK; branch-free so that the
    finish loops vectorise (an if/elif chain there makes LLVM predicate the stores)."""
    fl = illcond * FLAG_ILLCOND
    fl += singular * (FLAG_SINGULAR - fl)
    fl += few * (FLAG_FEW - fl)
    return fl


@njit(cache=True, error_model="numpy")
def _chunk(n, c, length):
    i0 = c * length
    return i0, min(n, i0 + length)


# ---------------------------------------------------------------- baselines


@njit(inline="always")
def _acc_sph(acc, p, s, a, b, fj, fi):
    acc[p] += fj * b


@njit(inline="always")
def _acc_sph_diff(acc, p, s, a, b, fj, fi):
    acc[p] += (fj - fi) * b


@njit(cache=True, error_model="numpy")
def _finish_plain(acc, c0, c1, h, grad, cond, flag):
    for q in range(uint64(c1 - c0)):
        i = uint64(c0) + q
        grad[i] = acc[q] / h
        cond[i] = np.nan
        flag[i] = FLAG_OK


@njit(cache=True, error_model="numpy")
def _sph_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
               c0, c1):
    acc = np.zeros(_LIGHT)
    _sweep_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, acc, _acc_sph, False)
    _finish_plain(acc, c0, c1, h, grad, cond, flag)


@njit(parallel=True, cache=True, error_model="numpy")
def sph_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    n = x.size
    for c in prange((n + _LIGHT - 1) // _LIGHT):
        c0, c1 = _chunk(n, c, _LIGHT)
        _sph_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
                   c0, c1)


@njit(cache=True, error_model="numpy")
def _sph_diff_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
                    c0, c1):
    acc = np.zeros(_LIGHT)
    _sweep_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, acc, _acc_sph_diff,
                 False)
    _finish_plain(acc, c0, c1, h, grad, cond, flag)


@njit(parallel=True, cache=True, error_model="numpy")
def sph_diff_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    n = x.size
    for c in prange((n + _LIGHT - 1) // _LIGHT):
        c0, c1 = _chunk(n, c, _LIGHT)
        _sph_diff_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
                        c0, c1)


# ---------------------------------------------------- scalar first-order fixes


@njit(inline="always")
def _acc_kgc(acc, p, s, a, b, fj, fi):
    acc[p] += s * b
    acc[p + _R[1]] += (fj - fi) * b


@njit(cache=True, error_model="numpy")
def _kgc_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
               c0, c1):
    acc = np.zeros(2 * _ROW)
    _sweep_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, acc, _acc_kgc, False)
    for q in range(uint64(c1 - c0)):
        i = uint64(c0) + q
        d1 = acc[q]
        g0 = acc[q + _R[1]]
        big_a = -d1  # sum V (x_j - x_i) dW/dx_i, continuum value 1
        ci = 1.0 / abs(big_a) if big_a != 0.0 else np.inf
        fl = _flag(_few(lo, hi, i, 2), big_a == 0.0, ci > cond_limit)
        cond[i] = ci
        flag[i] = fl
        grad[i] = g0 / (big_a * h) if fl == FLAG_OK else np.nan


@njit(parallel=True, cache=True, error_model="numpy")
def kgc_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eqs 4-6: L_i = (sum V (x_j - x_i) dW)^-1, grad = L sum V (f_j - f_i) dW."""
    n = x.size
    for c in prange((n + _CHUNK - 1) // _CHUNK):
        c0, c1 = _chunk(n, c, _CHUNK)
        _kgc_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
                   c0, c1)


@njit(inline="always")
def _acc_cgck(acc, p, s, a, b, fj, fi):
    acc[p] += a
    acc[p + _R[1]] += a * s
    acc[p + _R[2]] += b
    acc[p + _R[3]] += b * s
    acc[p + _R[4]] += fj * a
    acc[p + _R[5]] += fj * b


@njit(cache=True, error_model="numpy")
def _cgck_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
                c0, c1):
    acc = np.zeros(6 * _ROW)
    _sweep_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, acc, _acc_cgck, True)
    for q in range(uint64(c1 - c0)):
        i = uint64(c0) + q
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
        fl = _flag(_few(lo, hi, i, 2), (big_a == 0.0) | (not m0 > 0.0), ci > cond_limit)
        cond[i] = ci
        flag[i] = fl
        grad[i] = (g0 - f0 * gam) / (m0 * big_a * h) if fl == FLAG_OK else np.nan


@njit(parallel=True, cache=True, error_model="numpy")
def cgck_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eqs 7-12: L-corrected gradient of the Shepard kernel, summing f_j (eq. 12)."""
    n = x.size
    for c in prange((n + _CHUNK - 1) // _CHUNK):
        c0, c1 = _chunk(n, c, _CHUNK)
        _cgck_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
                    c0, c1)


# ------------------------------------------- reproducing kernels, closed forms


@njit(inline="always")
def _acc_rk1(acc, p, s, a, b, fj, fi):
    as_ = a * s
    bs = b * s
    acc[p] += a
    acc[p + _R[1]] += as_
    acc[p + _R[2]] += as_ * s
    acc[p + _R[3]] += b
    acc[p + _R[4]] += bs
    acc[p + _R[5]] += bs * s
    acc[p + _R[6]] += fj * a
    acc[p + _R[7]] += fj * as_
    acc[p + _R[8]] += fj * b
    acc[p + _R[9]] += fj * bs


@njit(cache=True, error_model="numpy")
def _rk1_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
               c0, c1):
    acc = np.zeros(10 * _ROW)
    _sweep_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, acc, _acc_rk1, True)
    for q in range(uint64(c1 - c0)):
        i = uint64(c0) + q
        m0 = acc[q]
        m1 = acc[q + _R[1]]
        m2 = acc[q + _R[2]]
        d0 = acc[q + _R[3]]
        d1 = acc[q + _R[4]]
        d2 = acc[q + _R[5]]
        f0 = acc[q + _R[6]]
        f1 = acc[q + _R[7]]
        g0 = acc[q + _R[8]]
        g1 = acc[q + _R[9]]
        det = m0 * m2 - m1 * m1
        nrm = max(abs(m0) + abs(m1), abs(m1) + abs(m2))
        ci = nrm * nrm / det if det > 0.0 else np.inf
        fl = _flag(_few(lo, hi, i, 2), not det > 0.0, ci > cond_limit)
        # T_k = h dM_k/dx = k M_{k-1} + D_k
        t0 = d0
        t1 = m0 + d1
        t2 = 2.0 * m1 + d2
        beta = -m1 / m2                      # eq. 14a in s
        alpha = 1.0 / (m0 + beta * m1)       # eq. 14b
        dbeta = -(t1 + beta * t2) / m2
        dalpha = -alpha * alpha * (t0 + dbeta * m1 + beta * t1)
        hg = (alpha * (g0 + beta * g1) + dalpha * (f0 + beta * f1)
              + alpha * dbeta * f1 + alpha * beta * f0)
        cond[i] = ci
        flag[i] = fl
        grad[i] = hg / h if fl == FLAG_OK else np.nan


@njit(parallel=True, cache=True, error_model="numpy")
def rk1_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eqs 13-15, W1 = alpha (1 + beta s) W, differentiated with the full chain rule."""
    n = x.size
    for c in prange((n + _CHUNK - 1) // _CHUNK):
        c0, c1 = _chunk(n, c, _CHUNK)
        _rk1_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
                   c0, c1)


@njit(inline="always")
def _cond1_sym3(m0, m1, m2, m3, m4):
    """1-norm condition number of the Hankel matrix [[m0,m1,m2],[m1,m2,m3],[m2,m3,m4]].

    Returns ``(cond, det)``, cond = inf unless det > 0 (computed branch-free).
    """
    c00 = m2 * m4 - m3 * m3
    c01 = -(m1 * m4 - m3 * m2)
    c02 = m1 * m3 - m2 * m2
    c11 = m0 * m4 - m2 * m2
    c12 = -(m0 * m3 - m1 * m2)
    c22 = m0 * m2 - m1 * m1
    det = m0 * c00 + m1 * c01 + m2 * c02
    n_m = max(abs(m0) + abs(m1) + abs(m2), abs(m1) + abs(m2) + abs(m3),
              abs(m2) + abs(m3) + abs(m4))
    n_inv = max(abs(c00) + abs(c01) + abs(c02), abs(c01) + abs(c11) + abs(c12),
                abs(c02) + abs(c12) + abs(c22)) / det
    return (n_m * n_inv if det > 0.0 else np.inf), det


@njit(inline="always")
def _acc_rk2(acc, p, s, a, b, fj, fi):
    s2 = s * s
    a1 = a * s
    a2 = a * s2
    b1 = b * s
    b2 = b * s2
    acc[p] += a
    acc[p + _R[1]] += a1
    acc[p + _R[2]] += a2
    acc[p + _R[3]] += a2 * s
    acc[p + _R[4]] += a2 * s2
    acc[p + _R[5]] += b
    acc[p + _R[6]] += b1
    acc[p + _R[7]] += b2
    acc[p + _R[8]] += b2 * s
    acc[p + _R[9]] += b2 * s2
    acc[p + _R[10]] += fj * a
    acc[p + _R[11]] += fj * a1
    acc[p + _R[12]] += fj * a2
    acc[p + _R[13]] += fj * b
    acc[p + _R[14]] += fj * b1
    acc[p + _R[15]] += fj * b2


@njit(cache=True, error_model="numpy")
def _rk2_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
               c0, c1):
    acc = np.zeros(16 * _ROW)
    _sweep_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, acc, _acc_rk2, True)
    for q in range(uint64(c1 - c0)):
        i = uint64(c0) + q
        m0 = acc[q]
        m1 = acc[q + _R[1]]
        m2 = acc[q + _R[2]]
        m3 = acc[q + _R[3]]
        m4 = acc[q + _R[4]]
        d0 = acc[q + _R[5]]
        d1 = acc[q + _R[6]]
        d2 = acc[q + _R[7]]
        d3 = acc[q + _R[8]]
        d4 = acc[q + _R[9]]
        f0 = acc[q + _R[10]]
        f1 = acc[q + _R[11]]
        f2 = acc[q + _R[12]]
        g0 = acc[q + _R[13]]
        g1 = acc[q + _R[14]]
        g2 = acc[q + _R[15]]
        ci, det = _cond1_sym3(m0, m1, m2, m3, m4)
        fl = _flag(_few(lo, hi, i, 3), not det > 0.0, ci > cond_limit)
        t0 = d0
        t1 = m0 + d1
        t2 = 2.0 * m1 + d2
        t3 = 3.0 * m2 + d3
        t4 = 4.0 * m3 + d4
        # eq. 17a multiplied through by M2/M2: gamma' = (M2^2 - M1 M3) / (M3^2 - M2 M4)
        num = m2 * m2 - m1 * m3
        den = m3 * m3 - m2 * m4
        gam = num / den
        dnum = 2.0 * m2 * t2 - t1 * m3 - m1 * t3
        dden = 2.0 * m3 * t3 - t2 * m4 - m2 * t4
        dgam = (dnum * den - num * dden) / (den * den)
        beta = -(m1 + gam * m3) / m2                        # eq. 17b
        dbeta = -(t1 + dgam * m3 + gam * t3 + beta * t2) / m2
        alpha = 1.0 / (m0 + beta * m1 + gam * m2)           # eq. 17c with beta'
        dalpha = -alpha * alpha * (t0 + dbeta * m1 + beta * t1 + dgam * m2 + gam * t2)
        hg = (alpha * (g0 + beta * g1 + gam * g2)
              + dalpha * (f0 + beta * f1 + gam * f2)
              + alpha * (dbeta * f1 + dgam * f2)
              + alpha * (beta * f0 + 2.0 * gam * f1))
        cond[i] = ci
        flag[i] = fl
        grad[i] = hg / h if fl == FLAG_OK else np.nan


@njit(parallel=True, cache=True, error_model="numpy")
def rk2_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Eqs 16-19 with the errata of NOTES.md: W2 = alpha' (1 + beta' s + gamma' s^2) W."""
    n = x.size
    for c in prange((n + _CHUNK - 1) // _CHUNK):
        c0, c1 = _chunk(n, c, _CHUNK)
        _rk2_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
                   c0, c1)


# ------------------------------------- reproducing kernels of any order p, solved


@njit
def _cholesky_inverse(mat, lower, inv, n):
    """Invert the SPD n x n ``mat`` into ``inv`` via Cholesky; False if a pivot <= 0.

    The per-particle reference of ``_rkp_finish``, which runs these steps for a chunk.
    """
    for k in range(n):
        acc = mat[k, k]
        for m in range(k):
            acc -= lower[k, m] * lower[k, m]
        if not acc > 0.0:
            return False
        lkk = np.sqrt(acc)
        lower[k, k] = lkk
        for r in range(k + 1, n):
            acc2 = mat[r, k]
            for m in range(k):
                acc2 -= lower[r, m] * lower[k, m]
            lower[r, k] = acc2 / lkk
    # inv = L^-T L^-1, column by column: solve L y = e_c, then L^T z = y.
    for col in range(n):
        for r in range(n):
            acc = 1.0 if r == col else 0.0
            for m in range(r):
                acc -= lower[r, m] * inv[m, col]
            inv[r, col] = acc / lower[r, r]
        for r in range(n - 1, -1, -1):
            acc = inv[r, col]
            for m in range(r + 1, n):
                acc -= lower[m, r] * inv[m, col]
            inv[r, col] = acc / lower[r, r]
    return True


@njit(cache=True, error_model="numpy")
def _chol_solve(lower, rhs, out, n):
    """Solve (L L^T) out = rhs with the lower Cholesky factor L (reference of
    ``_rkp_finish``, like ``_cholesky_inverse``)."""
    for r in range(n):
        acc = rhs[r]
        for m in range(r):
            acc -= lower[r, m] * out[m]
        out[r] = acc / lower[r, r]
    for r in range(n - 1, -1, -1):
        acc = out[r]
        for m in range(r + 1, n):
            acc -= lower[m, r] * out[m]
        out[r] = acc / lower[r, r]


@njit(cache=True, error_model="numpy")
def _rkp_finish(acc, nm, nb, c0, c1, lo, hi, h, cond_limit, grad, cond, flag):
    """Solve the moment systems of the chunk [c0, c1) from its accumulator rows.

    The per-particle algorithm of ``_cholesky_inverse`` and ``_chol_solve`` (same
    operations in the same order, so the same numbers), run for all particles of the
    chunk at once: every loop over the particle index q is innermost, so it vectorises
    and the dependent divisions of the triangular solves of different particles
    overlap.  A particle whose factorisation meets a non-positive pivot is carried
    along with NaNs and flagged singular, as in the scalar version.
    Rows (stride _ROW): M_k at k, D_k at nm + k, F_k at 2 nm + k, G_k at 2 nm + nb + k.
    """
    cnt = uint64(c1 - c0)
    L = np.zeros(nb * nb * _ROW)  # Cholesky factor, entry (r, c) in row r nb + c
    V = np.empty(nb * nb * _ROW)  # inverse (for the condition number)
    cv = np.empty(nb * _ROW)      # c = M^-1 e0
    dv = np.empty(nb * _ROW)      # d = M^-1 F
    w = np.empty(6 * _ROW)
    t1 = w[:_ROW]
    nrm = w[_ROW:2 * _ROW]
    ninv = w[2 * _ROW:3 * _ROW]
    hg = w[3 * _ROW:4 * _ROW]
    t2 = w[4 * _ROW:5 * _ROW]
    ok = np.ones(_ROW, dtype=np.bool_)
    unb = uint64(nb)
    rm = uint64(0)           # M_k row k
    rd = uint64(nm)          # D_k
    rf = uint64(2 * nm)      # F_k
    rg = uint64(2 * nm + nb)  # G_k
    for q in range(cnt):
        nrm[q] = 0.0
    for r in range(unb):
        for q in range(cnt):
            t1[q] = 0.0
        for c in range(unb):
            for q in range(cnt):
                t1[q] += abs(acc[(rm + r + c) * _ROWU + q])
        for q in range(cnt):
            nrm[q] = max(nrm[q], t1[q])
    # Cholesky: L L^T = M with M_rc = M_{r+c}
    for k in range(unb):
        for q in range(cnt):
            t1[q] = acc[(rm + k + k) * _ROWU + q]
        for m in range(k):
            lkm = (k * unb + m) * _ROWU
            for q in range(cnt):
                t1[q] -= L[lkm + q] * L[lkm + q]
        lkk = (k * unb + k) * _ROWU
        for q in range(cnt):
            ok[q] = ok[q] & (t1[q] > 0.0)
            L[lkk + q] = np.sqrt(t1[q])
        for r in range(k + 1, unb):
            for q in range(cnt):
                t2[q] = acc[(rm + r + k) * _ROWU + q]
            for m in range(k):
                lrm = (r * unb + m) * _ROWU
                lkm = (k * unb + m) * _ROWU
                for q in range(cnt):
                    t2[q] -= L[lrm + q] * L[lkm + q]
            lrk = (r * unb + k) * _ROWU
            for q in range(cnt):
                L[lrk + q] = t2[q] / L[lkk + q]
    # inverse, column by column: solve L y = e_col, then L^T z = y
    for col in range(unb):
        for r in range(unb):
            e = 1.0 if r == col else 0.0
            for q in range(cnt):
                t1[q] = e
            for m in range(r):
                lrm = (r * unb + m) * _ROWU
                vmc = (m * unb + col) * _ROWU
                for q in range(cnt):
                    t1[q] -= L[lrm + q] * V[vmc + q]
            lrr = (r * unb + r) * _ROWU
            vrc = (r * unb + col) * _ROWU
            for q in range(cnt):
                V[vrc + q] = t1[q] / L[lrr + q]
        for r in range(unb - 1, -1, -1):
            vrc = (r * unb + col) * _ROWU
            for q in range(cnt):
                t1[q] = V[vrc + q]
            for m in range(r + 1, unb):
                lmr = (m * unb + r) * _ROWU
                vmc = (m * unb + col) * _ROWU
                for q in range(cnt):
                    t1[q] -= L[lmr + q] * V[vmc + q]
            lrr = (r * unb + r) * _ROWU
            for q in range(cnt):
                V[vrc + q] = t1[q] / L[lrr + q]
    for q in range(cnt):
        ninv[q] = 0.0
    for r in range(unb):
        for q in range(cnt):
            t1[q] = 0.0
        for c in range(unb):
            vrc = (r * unb + c) * _ROWU
            for q in range(cnt):
                t1[q] += abs(V[vrc + q])
        for q in range(cnt):
            ninv[q] = max(ninv[q], t1[q])
    # c = M^-1 e0 and d = M^-1 F (as _chol_solve), then the gradient
    for out, first, rhs_row in ((cv, True, rf), (dv, False, rf)):
        for r in range(unb):
            if first:
                e = 1.0 if r == 0 else 0.0
                for q in range(cnt):
                    t1[q] = e
            else:
                for q in range(cnt):
                    t1[q] = acc[(rhs_row + r) * _ROWU + q]
            for m in range(r):
                lrm = (r * unb + m) * _ROWU
                om = m * _ROWU
                for q in range(cnt):
                    t1[q] -= L[lrm + q] * out[om + q]
            lrr = (r * unb + r) * _ROWU
            orr = r * _ROWU
            for q in range(cnt):
                out[orr + q] = t1[q] / L[lrr + q]
        for r in range(unb - 1, -1, -1):
            orr = r * _ROWU
            for q in range(cnt):
                t1[q] = out[orr + q]
            for m in range(r + 1, unb):
                lmr = (m * unb + r) * _ROWU
                om = m * _ROWU
                for q in range(cnt):
                    t1[q] -= L[lmr + q] * out[om + q]
            lrr = (r * unb + r) * _ROWU
            for q in range(cnt):
                out[orr + q] = t1[q] / L[lrr + q]
    # h grad = c.(G + k F_{k-1}) - c.(T d), T_rc = (r+c) M_{r+c-1} + D_{r+c}
    for q in range(cnt):
        hg[q] = 0.0
    for r in range(unb):
        for q in range(cnt):
            t1[q] = 0.0
        for c in range(unb):
            k = r + c
            rk = (rd + k) * _ROWU
            dc = c * _ROWU
            if k > 0:
                fk = float(k)
                rk1 = (rm + k - uint64(1)) * _ROWU
                for q in range(cnt):
                    t = acc[rk + q] + fk * acc[rk1 + q]
                    t1[q] += t * dv[dc + q]
            else:
                for q in range(cnt):
                    t = acc[rk + q] + 0.0
                    t1[q] += t * dv[dc + q]
        cr = r * _ROWU
        gr = (rg + r) * _ROWU
        for q in range(cnt):
            hg[q] += cv[cr + q] * (acc[gr + q] - t1[q])
        if r > 0:
            fr = float(r)
            f1 = (rf + r - uint64(1)) * _ROWU
            for q in range(cnt):
                hg[q] += cv[cr + q] * fr * acc[f1 + q]
    for q in range(cnt):
        i = uint64(c0) + q
        ci = nrm[q] * ninv[q] if ok[q] else np.inf
        fl = _flag(_few(lo, hi, i, nb), not ok[q], ci > cond_limit)
        cond[i] = ci
        flag[i] = fl
        grad[i] = hg[q] / h if fl == FLAG_OK else np.nan


@njit(cache=True, error_model="numpy")
def _rkp_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
               c0, c1):
    p = order
    nb = p + 1
    nm = 2 * p + 1
    # accumulator rows (stride _ROW): M_k at k, D_k at nm + k, F_k at 2 nm + k, G_k at 2 nm + nb + k
    nrow = 2 * nm + 2 * nb
    acc = np.zeros(nrow * _ROW)
    tmp = np.empty(6 * _ROW)  # one row of slot values each, padded like acc
    ts = tmp[:_CHUNK]
    ta = tmp[_ROW:_ROW + _CHUNK]
    tb = tmp[2 * _ROW:2 * _ROW + _CHUNK]
    tfa = tmp[3 * _ROW:3 * _ROW + _CHUNK]
    tfb = tmp[4 * _ROW:4 * _ROW + _CHUNK]
    pw = tmp[5 * _ROW:5 * _ROW + _CHUNK]
    kmax, j0, j1, pairs = _hull(lo, hi, c0, c1)
    whole = _worth(kmax, pairs, c1 - c0)
    i0 = c0
    while i0 < c1:
        i1 = c1 if whole else _block_end(lo, hi, i0, c1)
        if not whole:
            kmax, j0, j1, pairs = _hull(lo, hi, i0, i1)
        if kmax < 0:
            i0 = i1
            continue
        t0, ncol, S, Wt, Dt, vn, vq = _block_tables(
            x, vol, h, kid, qscale, norm, i0, i1, kmax, j0, j1, True)
        for d in range(-kmax, kmax + 1):
            ia = max(i0, j0 - d)
            ib = min(i1, j1 - d)
            if ib <= ia:
                continue
            sg = 1.0 if d >= 0 else -1.0
            toff = uint64(abs(d) * ncol + min(d, 0) + ia - t0)
            voff = uint64(ia + d - j0)
            ui = uint64(ia)
            uj = uint64(ia + d)
            cnt = uint64(ib - ia)
            for t in range(cnt):
                i = ui + t
                j = uj + t
                inside = (lo[i] <= int64(j)) & (int64(j) < hi[i])
                sv = S[toff + t] * sg
                dd = vq[voff + t] * Dt[toff + t]
                a = vn[voff + t] * Wt[toff + t]
                fv = f[j]
                b = dd if sv > 0.0 else -dd
                a = a if inside else 0.0
                b = b if inside else 0.0
                fj = fv if inside else 0.0
                ts[t] = sv
                ta[t] = a
                tb[t] = b
                tfa[t] = fj * a
                tfb[t] = fj * b
                pw[t] = 1.0
            poff = uint64(ia - c0)
            for k in range(nm):
                rm = uint64(k) * _ROWU + poff
                rd = uint64(nm + k) * _ROWU + poff
                for t in range(cnt):
                    acc[rm + t] += ta[t] * pw[t]
                    acc[rd + t] += tb[t] * pw[t]
                if k < nb:
                    rf = uint64(2 * nm + k) * _ROWU + poff
                    rg = uint64(2 * nm + nb + k) * _ROWU + poff
                    for t in range(cnt):
                        acc[rf + t] += tfa[t] * pw[t]
                        acc[rg + t] += tfb[t] * pw[t]
                for t in range(cnt):
                    pw[t] *= ts[t]
        i0 = i1
    _rkp_finish(acc, nm, nb, c0, c1, lo, hi, h, cond_limit, grad, cond, flag)


@njit(parallel=True, cache=True, error_model="numpy")
def rkp_routine(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag):
    """Reproducing kernel of order p: W~ = W sum_k c_k s^k with sum V s^m W~ = delta_m0.

    c = M^-1 e0 and h dc/dx = -M^-1 T c, with M_mk = M_{m+k}, T_mk = (m+k) M_{m+k-1}
    + D_{m+k}; then h grad = sum_k c_k (G_k + k F_{k-1}) + (h dc_k) F_k, assembled as
    c.(G + k F_{k-1}) - c.(T M^-1 F) with Cholesky solves (T and M are symmetric).
    """
    n = x.size
    for c in prange((n + _CHUNK - 1) // _CHUNK):
        c0, c1 = _chunk(n, c, _CHUNK)
        _rkp_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad, cond, flag,
                   c0, c1)


# ------------------------------------------------------------------ registry


@dataclass(frozen=True)
class Method:
    """A registered gradient method.

    ``degree`` is the highest polynomial degree whose gradient it reproduces exactly
    at every particle (-1: not even constants); ``min_neighbours`` the fewest
    neighbours (self included) for which its system can be non-singular.
    """

    name: str
    routine: object
    equation: str
    degree: int
    min_neighbours: int
    order: int
    description: str
    form: str  # "plain", "closed" (paper's formulas) or "solve" (moment system)


def _rk_solved(p: int) -> Method:
    return Method(
        f"rk{p}" if p not in (1, 2) else f"rk{p}_solve", rkp_routine,
        "NOTES.md: sum_j V_j r^k W~_j = delta_k0, k <= p", p, p + 1, p,
        f"reproducing kernel of order {p}, from the (p+1)x(p+1) moment system", "solve")


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("sph", sph_routine, "eq. 3b", -1, 1, 0, "plain SPH gradient, no correction", "plain"),
        Method("sph_diff", sph_diff_routine, "eq. 6 with L = 1", 0, 1, 0,
               "difference form sum V (f_j - f_i) grad W", "plain"),
        Method("kgc", kgc_routine, "eqs. 4-6", 1, 2, 0,
               "corrected kernel gradient L grad W, difference form", "closed"),
        Method("cgck", cgck_routine, "eqs. 7-12", 1, 2, 0,
               "corrected gradient of the Shepard-corrected kernel (Bonet and Lok)", "closed"),
        Method("rk1", rk1_routine, "eqs. 13-15", 1, 2, 1,
               "gradient of the first-order corrected kernel W1 (paper's closed form)", "closed"),
        Method("rk2", rk2_routine, "eqs. 16-19 (errata applied)", 2, 3, 2,
               "gradient of the second-order corrected kernel W2 (paper's closed form)", "closed"),
        *(_rk_solved(p) for p in range(MAX_ORDER + 1)),
    )
}


def get_method(name: str) -> Method:
    """Look a method up by name; ValueError names the allowed ones."""
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        from .util import did_you_mean

        raise ValueError(
            f"unknown method {name!r}{did_you_mean(name, METHODS)}; "
            f"allowed: {', '.join(METHODS)}"
        ) from None
