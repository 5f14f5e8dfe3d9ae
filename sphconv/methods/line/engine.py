"""The line engine: the 1D pair sweep of sorted windows, the fast path in 1D.

Contract (what a method module gets from here)
----------------------------------------------
Positions are sorted and every particle's neighbours form the window
``lo[i] <= j < hi[i]`` (``sphconv.neighbours.windows``).  For neighbour j of particle i
the engine produces, with ``s = (x_i - x_j) / h`` the scaled offset::

    a = V_j W_j  (= V_j / h * norm * w(|s| qscale))        only if ``with_w``
    b = h V_j dW_j/dx_i  (= sign(s) V_j / h * norm * qscale * dw(|s| qscale))

and calls a method's accumulator ``accumulate(acc, p, s, a, b, f_j, f_i)`` once per
slot, where ``p`` is the particle's position in its chunk (``_accumulate`` returns the
rows of a chunk after the sweep; the method's finish loop turns them into grad, cond
and flag).  Each particle receives its neighbours' terms in ascending j, with the same
floating-point operations as the per-pair formula above, so the sums are bit-identical
to a plain double loop over the window.  Slots outside a particle's window call it with
a = b = f_j = +0.0 (an exact zero: accumulators start at +0.0 and so never become
-0.0).  Accumulators are rows of ``_ROW`` doubles, row r of a chunk starting at
``_R[r]``.

How it runs (performance, not part of the contract)
---------------------------------------------------
Particles are processed in chunks of ``_CHUNK`` (512, ``_LIGHT``, for the
one-accumulator sph and sph_diff), one ``prange`` iteration each (the loop of
``_run_chunks``, which calls the method's chunk function through its address, so that
the parallel loop's own compiled levels do not compile it again: ``sphconv._jit``),
split into blocks whose windows have similar extents (``_block_end``).  For a block,
``pair_table`` (``sphconv.kernels.index``) evaluates s, w and dw once per unordered pair, and the
pairs are then swept by offset ``d = j - i``: for each d one loop over the block's
particles, which LLVM vectorises, adding into per-particle accumulator rows.  After
each offset an optional ``flush(acc, poff, cnt, aux)`` runs over the ``cnt`` slots just
written from chunk position ``poff``: the rk_p family stages the slot values there and
then adds all their powers of s in vectorised loops.  The per-particle finish of every
method is branch-free (``first_flag``) so that it vectorises
too.  Scratch is per chunk and
O(chunk x window): no pair list, nothing of size N beyond the arguments.
"""
from __future__ import annotations

import numpy as np
from numba import int64, prange, uint64

from sphconv._jit import address_of, call_native, jit
from sphconv.kernels.index import pair_table
from sphconv.statuses import FLAG_FEW, FLAG_ILLCOND, FLAG_SINGULAR

_CHUNK = 256
_LIGHT = 512  # chunk of the one-accumulator methods (sph, sph_diff): less overhead per pair
# Accumulator row r of a chunk starts at r * _ROW.  The padding keeps rows from being a
# multiple of 4 KiB apart (a load then waits on an unrelated store to the row 4 KiB
# below: 4K aliasing, about 20% of the sweep time of rk2).  Unsigned offsets keep Numba
# from emitting negative-index wraparound, which would stop LLVM from vectorising.
_ROW = _CHUNK + 8
_ROWU = np.uint64(_ROW)
_R = tuple(np.uint64(r * _ROW) for r in range(16))


@jit(inline=True)
def _few(lo, hi, i, need):
    """Whether particle i has fewer than ``need`` neighbours (itself included)."""
    return hi[i] - lo[i] < need


@jit(wrappers=False)
def _hull(lo, hi, i0, i1):
    """``(K, j0, j1, pairs)`` of the block [i0, i1): the largest |j - i| over its windows,
    the hull [j0, j1) of the non-empty windows and their number of pairs; ``K = -1`` if
    every window is empty.  Branch-free, so that it vectorises."""
    big = np.iinfo(np.int64).max  # not a module constant: that measured 15% slower sph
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


@jit(wrappers=False)
def _worth(kmax, pairs, count):
    """Whether sweeping the 2K + 1 offsets of ``count`` particles costs < 3x their pairs."""
    return (2 * kmax + 1) * count <= 3 * pairs + 64


@jit(wrappers=False)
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


@jit(wrappers=False)
def _block_tables(x, vol, h, kid, qscale, norm, i0, i1, kmax, j0, j1, with_w):
    """Pair table of the block [i0, i1) with hull ``(kmax >= 0, j0, j1)`` (``_hull``).

    Returns ``(c0, ncol, S, Wt, Dt, vn, vq)``: ``vn[j - j0] = V_j / h * norm`` and
    ``vq = vn * qscale`` (the per-pair factors of a and b in the module docstring), and
    the table documented in ``pair_table`` for the bases [c0, i1), ``c0 = min(i0, j0)``.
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


@jit(inline=True)
def _no_flush(acc, poff, cnt, aux):
    """The ``flush`` of methods that add everything in ``accumulate``."""


@jit(inline=True)
def _sweep(x, vol, f, h, kid, qscale, norm, lo, hi, i0, i1, kmax, j0, j1, pbase, acc,
           accumulate, flush, aux, with_w):
    """Call ``accumulate(acc, p, s, a, b, f_j, f_i)`` for every slot (i, j = i + d) of the
    block [i0, i1) with hull ``(kmax, j0, j1)``, d ascending, p = pbase + i - i0; a, b
    and f_j are zero where j is outside the window of i; ``a`` is computed only if
    ``with_w``.  After each d, ``flush(acc, p_first, count, aux)`` over its slots.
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
        flush(acc, poff, uint64(ib - ia), aux)


@jit(inline=True)
def _sweep_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, acc, accumulate, flush,
                 aux, with_w):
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
               acc, accumulate, flush, aux, with_w)
        i0 = i1


@jit(inline=True)
def _accumulate(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, size, accumulate, with_w):
    """The accumulator array (``size`` doubles, from +0.0) of the chunk [c0, c1) after
    ``_sweep_chunk`` with ``accumulate`` and no flush: what a finish loop reads."""
    acc = np.zeros(size)
    _sweep_chunk(x, vol, f, h, kid, qscale, norm, lo, hi, c0, c1, acc, accumulate, _no_flush,
                 0, with_w)
    return acc


@jit(inline=True)
def first_flag(few, singular, illcond):
    """The first of FEW, SINGULAR, ILLCOND that holds, else OK; branch-free so that the
    finish loops vectorise (an if/elif chain there makes LLVM predicate the stores)."""
    fl = illcond * FLAG_ILLCOND
    fl += singular * (FLAG_SINGULAR - fl)
    fl += few * (FLAG_FEW - fl)
    return fl


@jit(wrappers=False)
def _chunk(n, c, length):
    """``(c0, c1)``: the particles of chunk c of ``length`` particles (the last shorter)."""
    i0 = c * length
    return i0, min(n, i0 + length)


@jit(inline=True)
def _run_chunks(chunk, length, x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit,
                grad, cond, flag):
    """The body of every line routine: ``chunk(<the routine's arguments>, c0, c1)`` for
    each chunk of ``length`` particles, one ``prange`` iteration each (inlined into a
    ``parallel=True`` routine, which owns the parallel loop).  ``chunk`` is called
    through its address (``sphconv._jit.address_of``): the same code, compiled twice
    (itself and in the routine) instead of five times, 1 to 3 s of a cold compile."""
    n = x.size
    # called through its address (sphconv._jit): compiled once, not again in each of
    # the parallel loop's own compiled levels
    at = address_of(chunk, x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit,
                    grad, cond, flag, int64(0), int64(0))
    for c in prange((n + length - 1) // length):
        c0, c1 = _chunk(n, c, length)
        call_native(at, x, vol, f, h, kid, qscale, norm, lo, hi, order, cond_limit, grad,
                    cond, flag, c0, c1)
