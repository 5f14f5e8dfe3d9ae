"""The error norms of one case, per class of particle, and its round-off floor.

Contract
--------
``error_norms(err, classes, x)`` takes the error ``grad - exact`` of every particle
(shape (N,) in 1D, (N, d) in 2D and 3D), the class of each particle (0 interior, 1
face, 2 edge_corner: the faces its support crosses, ``Layout.classify``) and the
positions, and returns the error and class columns of the cases table
(``sphconv.results.schema``): ``rmse``, ``rmse_finite``, ``rmse_interior``, ``rmse_face``,
``rmse_edge_corner``, ``max_error``, ``l1`` and the counts and the place of the largest
error.  The error of a particle is ``|e_i|``, the Euclidean norm of its vector error
(docs/conventions.md, 11.7); in 1D the absolute value, so every 1D number is what sphconv
computed before 2D and 3D existed, bit for bit (tests/test_study_nd.py).

``roundoff_floor(prepared, f, h, cond)`` estimates the round-off level of the error.
"""
from __future__ import annotations

import functools
import math

import numpy as np

__all__ = ["CLASSES", "error_norms", "particle_errors", "roundoff_floor", "rms"]

#: The class names, by class number.
CLASSES = ("interior", "face", "edge_corner")
_EPS = np.finfo(np.float64).eps


def rms(e):
    """Root mean square of ``e``; NaN if empty.  Where the squares overflow although every
    value is finite (errors above ~1e154), the same mean is taken of ``e / max|e|`` and
    scaled back, so a finite error never has an infinite RMS."""
    if not e.size:
        return math.nan
    with np.errstate(over="ignore"):
        r = float(np.sqrt(np.mean(e * e)))
    if math.isinf(r) and np.isfinite(e).all():
        m = float(np.max(np.abs(e)))
        r = m * float(np.sqrt(np.mean((e / m) ** 2)))
    return r


def particle_errors(err) -> np.ndarray:
    """``|e_i|`` per particle: ``err`` itself in 1D (signed: the norms square it or take
    its absolute value), the Euclidean norm of each row in 2D and 3D: the squares summed
    axis by axis from axis 0 (IEEE operations only, the same bits on every machine),
    and for a row whose sum overflows although it is finite, ``m sqrt(sum (e_k/m)^2)``
    with ``m = max_k |e_k|``.  NaN where a component is NaN."""
    if err.ndim == 1:
        return err
    with np.errstate(over="ignore", invalid="ignore"):
        s = err[:, 0] * err[:, 0]
        for k in range(1, err.shape[1]):
            s = s + err[:, k] * err[:, k]
        e = np.sqrt(s)
        big = np.isinf(e) & np.isfinite(err).all(axis=1)
        if big.any():
            m = np.max(np.abs(err[big]), axis=1)
            q = err[big] / m[:, None]
            e[big] = m * np.sqrt(np.sum(q * q, axis=1))
    return e


def error_norms(err, classes, x, finite=None) -> dict:
    """The error and class columns of one case (module docstring).  ``err``: (N,) or (N,
    d) float64 (NaN and inf allowed); ``classes``: int array (N,) of 0, 1, 2; ``x``: the
    positions, (N,) or (N, d); ``finite``: bool (N,), the particles whose gradient is
    finite (default: whose error is), over which ``rmse_finite`` is taken, as sphconv
    always did (a finite gradient whose error overflows keeps rmse_finite infinite).
    The place of the largest error is that of the largest finite error among them (its
    class "" and position NaN when there is none)."""
    e = particle_errors(err)
    with np.errstate(all="ignore"):
        if finite is None:
            finite = np.isfinite(e)
        a = np.abs(e)
        out = dict(rmse=rms(e), rmse_finite=rms(e[finite]),
                   rmse_interior=rms(e[classes == 0]), rmse_face=rms(e[classes == 1]),
                   rmse_edge_corner=rms(e[classes >= 2]),
                   max_error=float(np.max(a)) if a.size else math.nan,
                   l1=float(np.mean(a)) if a.size else math.nan)
    out.update(n_interior=int(np.count_nonzero(classes == 0)),
               n_face=int(np.count_nonzero(classes == 1)),
               n_edge_corner=int(np.count_nonzero(classes >= 2)))
    where = [math.nan] * 3
    cls = ""
    usable = finite & np.isfinite(a)
    if usable.any():
        i = int(np.argmax(np.where(usable, a, -1.0)))
        pos = np.atleast_1d(x[i])
        where[:pos.size] = [float(v) for v in pos]
        cls = CLASSES[min(int(classes[i]), 2)]
    out.update(max_error_class=cls, max_error_x=where[0], max_error_y=where[1],
               max_error_z=where[2])
    return out


@functools.cache
def _gradient_integral(kernel_name: str, dim: int) -> float:
    """``S_(d-1) int_0^kappa |w'(q)| q^(d-1) dq`` of the kernel's d-dimensional shape,
    by composite Simpson on 4096 intervals (an estimate's constant: 1e-6 is plenty).
    Python floats, products and ``math.fsum`` (correctly rounded): the same bits on
    every machine for the polynomial kernels (the row's ``roundoff_floor`` is compared
    bit for bit); the Gaussian's ``w'`` calls the C library's ``exp``, as its gradients
    do (sphconv.results.machine records the library)."""
    from sphconv.kernels import get_kernel

    k = get_kernel(kernel_name).for_dim(dim)
    n = 4096
    step = k.kappa / n
    terms = []
    for i in range(n + 1):
        q = i * step
        g = abs(float(k.dw(q))) * (q if dim == 2 else q * q)
        terms.append(g * (1.0 if i in (0, n) else 4.0 if i % 2 else 2.0))
    sphere = 2.0 * math.pi if dim == 2 else 4.0 * math.pi
    return sphere * math.fsum(terms) * step / 3.0


def roundoff_floor(prepared, f, h, cond) -> float:
    """Estimated round-off level of the error: each particle's sums carry about eps *
    max|f| * sum_j V_j |grad W_ij|, amplified by the RMS condition number ``cond`` (the
    finite values of the particles'; 1 if none).  In 1D ``sum_j V_j |W'_ij| ~ 2 norm w(0)
    / h`` for any kernel (the formula sphconv always used); in d dimensions the same
    integral ``int |grad W| dV = norm s^(1-d) S_(d-1) int_0^kappa |w'(q)| q^(d-1) dq / h``
    (``s`` the q scale of a kappa override, ``S_(d-1)`` the sphere's area: 2 pi, 4 pi),
    computed per kernel and dimension.  NaN where it is not finite (a field near the
    largest double: then no error is "at round-off")."""
    fin = cond[np.isfinite(cond)]
    amp = float(np.sqrt(np.mean(fin * fin))) if fin.size else 1.0
    dim = getattr(prepared, "dim", 1)
    fmax = float(np.max(np.abs(f)))
    if dim == 1:  # this order of operations is the one of every committed 1D result
        floor = (_EPS * fmax * 2.0 * prepared.norm
                 * float(prepared.kernel.w(0.0)) / h * max(1.0, amp))
    else:
        s = prepared.qscale  # s^(1-d) as a division, not libm's pow: the same bits anywhere
        weight = (prepared.norm / (s if dim == 2 else s * s)
                  * _gradient_integral(prepared.kernel.name, dim))
        floor = _EPS * fmax * weight / h * max(1.0, amp)
    return floor if math.isfinite(floor) else math.nan
