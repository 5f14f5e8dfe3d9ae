"""The minimum-norm reproducing-kernel gradient at one particle: the ``lstsq`` policy.

A particle whose moment system is singular or ill-conditioned (flagged by an ``rk_p``
routine) can take, by the scene's ``singular = "lstsq"`` policy, the gradient built from
the pseudo-inverse of its moment matrix instead of NaN (docs/conventions.md, section 6).
This module computes it in jitted code with plain loops, so that the numbers depend on
IEEE arithmetic only, never on the BLAS or LAPACK build or on which CPU kernels those
pick (``OPENBLAS_CORETYPE``): the same bits on every x86-64 machine, like every other
routine of sphconv.

``lstsq_gradient(s, a, b, fj, p, rcond)`` takes, for the neighbours j of particle i,
the scaled offsets ``s_j = (x_i - x_j) / h``, the kernel weights ``a_j = V_j W_ij``
and ``b_j = V_j dW_ij/dx_i`` (both with the ``1/h`` and the normalisation applied, as
the caller builds them), the field values ``f_j``, the order ``p`` and ``rcond =
1 / cond_limit``, and returns ``h * df/dx`` at particle i:

* moments ``M_k = sum_j s_j^k a_j`` and ``D_k = sum_j s_j^k b_j`` (k < 2p + 1), the
  Hankel matrix ``A_rc = M_{r+c}`` and its field-point derivative
  ``T_rc = D_{r+c} + (r + c) M_{r+c-1}``;
* ``A+``: the pseudo-inverse of the symmetric ``A`` from its eigen-decomposition by the
  cyclic Jacobi method; eigenvalues of magnitude at most ``rcond`` times the largest
  are dropped (the singular values of a symmetric matrix are its eigenvalues'
  magnitudes, so this is the rule of ``numpy.linalg.pinv(A, rcond)``);
* ``c = A+ e_0``, ``dc = -A+ T c``, and the gradient
  ``c . G + dc . F + sum_k k c_k F_(k-1)`` with ``F_k = sum_j s_j^k f_j a_j``,
  ``G_k = sum_j s_j^k f_j b_j``.

Powers are built by repeated multiplication and every sum runs over j in order.
tests/test_policy.py holds it against the NumPy formula it replaces.
"""
from __future__ import annotations

import numpy as np

from sphconv._jit import jit

__all__ = ["lstsq_gradient", "symmetric_pinv"]

#: Sweeps of the cyclic Jacobi method at most; a 7 x 7 system converges in under ten.
MAX_SWEEPS = 60
#: Stop when the squared off-diagonal norm is below this fraction of the squared
#: diagonal norm: the rotations then change no entry by more than round-off.
OFF_TOL = 1e-34


@jit
def symmetric_pinv(mat, rcond):
    """Pseudo-inverse of the symmetric ``mat`` (n x n, unchanged): eigenvalues ``lam_k``
    and vectors by cyclic Jacobi rotations, then ``sum_k v_k v_k^T / lam_k`` over the
    ``|lam_k| > rcond * max |lam|``."""
    n = mat.shape[0]
    a = mat.copy()
    v = np.eye(n)
    for _ in range(MAX_SWEEPS):
        off = 0.0
        diag = 0.0
        for r in range(n):
            diag += a[r, r] * a[r, r]
            for c in range(r + 1, n):
                off += a[r, c] * a[r, c]
        if off <= OFF_TOL * diag:  # off-diagonal norm below 1e-17 of the diagonal's
            break
        for r in range(n - 1):
            for c in range(r + 1, n):
                if a[r, c] == 0.0:
                    continue
                theta = (a[c, c] - a[r, r]) / (2.0 * a[r, c])
                t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                cs = 1.0 / np.sqrt(t * t + 1.0)
                sn = t * cs
                for k in range(n):  # columns r and c
                    akr, akc = a[k, r], a[k, c]
                    a[k, r] = cs * akr - sn * akc
                    a[k, c] = sn * akr + cs * akc
                for k in range(n):  # rows r and c
                    ark, ack = a[r, k], a[c, k]
                    a[r, k] = cs * ark - sn * ack
                    a[c, k] = sn * ark + cs * ack
                a[r, c] = 0.0
                a[c, r] = 0.0
                for k in range(n):
                    vkr, vkc = v[k, r], v[k, c]
                    v[k, r] = cs * vkr - sn * vkc
                    v[k, c] = sn * vkr + cs * vkc
    top = 0.0
    for k in range(n):
        top = max(top, abs(a[k, k]))
    out = np.zeros((n, n))
    for k in range(n):
        lam = a[k, k]
        if abs(lam) > rcond * top:
            for r in range(n):
                for c in range(n):
                    out[r, c] += v[r, k] * v[c, k] / lam
    return out


@jit
def lstsq_gradient(s, a, b, fj, p, rcond):
    """``h`` times the minimum-norm rk_p gradient at one particle (module docstring)."""
    n = p + 1
    m = len(s)
    mom = np.zeros(2 * n - 1)
    dmom = np.zeros(2 * n - 1)
    fm = np.zeros(n)
    gm = np.zeros(n)
    for j in range(m):
        pw = 1.0
        for k in range(2 * n - 1):
            mom[k] += pw * a[j]
            dmom[k] += pw * b[j]
            if k < n:
                fm[k] += pw * (fj[j] * a[j])
                gm[k] += pw * (fj[j] * b[j])
            pw *= s[j]
    mat = np.empty((n, n))
    tmat = np.empty((n, n))
    for r in range(n):
        for c in range(n):
            k = r + c
            mat[r, c] = mom[k]
            tmat[r, c] = dmom[k] + (k * mom[k - 1] if k > 0 else 0.0)
    pinv = symmetric_pinv(mat, rcond)
    c0 = np.empty(n)
    for r in range(n):
        c0[r] = pinv[r, 0]
    tc = np.zeros(n)
    for r in range(n):
        for k in range(n):
            tc[r] += tmat[r, k] * c0[k]
    hg = 0.0
    for r in range(n):
        dc = 0.0
        for k in range(n):
            dc -= pinv[r, k] * tc[k]
        hg += c0[r] * gm[r] + dc * fm[r]
        if r > 0:
            hg += (c0[r] * r) * fm[r - 1]
    return hg
