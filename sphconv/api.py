"""The public Python API: validate in Python, then call the jitted kernel with plain arrays.

    >>> import numpy as np, sphconv
    >>> x, vol = sphconv.make_particles("nodes", 0.0, 2.0, 0.1)
    >>> res = sphconv.gradient("rk2", x, vol, (x - 1) ** 2, h=0.3)
    >>> float(np.max(np.abs(res.grad - 2 * (x - 1)))) < 1e-10
    True
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kernels import get_kernel
from .methods import FLAG_NAMES, get_method
from .neighbours import windows

__all__ = ["gradient", "GradientResult", "DEFAULT_COND_LIMIT", "prepare", "bind", "run_prepared"]

#: Default bound on the scaled condition number.  Round-off in the corrected
#: gradient grows like cond * eps; 1e12 keeps that below about 1e-4 relative,
#: and every healthy case of the paper's study stays orders of magnitude below
#: it (see README, stability matrix).
DEFAULT_COND_LIMIT = 1e12


@dataclass(frozen=True)
class GradientResult:
    """Per-particle gradient and diagnostics of one evaluation.

    ``grad`` is NaN where ``flag != 0``; ``cond`` is the scaled condition number
    (NaN for methods that invert nothing); ``n_neighbours`` counts the particle itself.
    """

    grad: np.ndarray
    cond: np.ndarray
    flag: np.ndarray
    n_neighbours: np.ndarray

    @property
    def n_singular(self) -> int:
        return int(np.count_nonzero(self.flag))

    def flag_counts(self) -> dict[str, int]:
        return {name: int(np.count_nonzero(self.flag == code))
                for code, name in FLAG_NAMES.items() if code}


def _array(name, a, n=None):
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1D array; got shape {arr.shape}")
    if n is not None and arr.size != n:
        raise ValueError(f"{name} has {arr.size} values but x has {n}; they must match")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f"{name} must be finite; {name}[{bad}] = {arr[bad]!r}")
    return arr


def prepare(x, volume, h, kernel="cubic_spline", kappa=None):
    """Validate positions, volumes and h, and return what the jitted kernels need.

    Returns ``(x, volume, kern, qscale, norm, lo, hi)``; shared by every method and
    field on the same particles, so a study builds it once.
    """
    x = _array("x", x)
    if x.size == 0:
        raise ValueError("x is empty; give at least one particle")
    volume = _array("volume", volume, x.size)
    if np.any(volume <= 0):
        raise ValueError("volume must be positive at every particle")
    if x.size > 1 and np.any(np.diff(x) <= 0):
        bad = int(np.flatnonzero(np.diff(x) <= 0)[0])
        raise ValueError(
            f"x must be strictly increasing; x[{bad}] = {x[bad]!r} >= x[{bad + 1}] = {x[bad + 1]!r}"
            " (sort the particles and merge coincident ones)")
    if isinstance(h, bool) or not (isinstance(h, (int, float, np.integer, np.floating))
                                   and math.isfinite(h) and h > 0):
        raise ValueError(f"h must be a positive finite number; got {h!r}")
    kern = get_kernel(kernel)
    if kappa is not None and not (math.isfinite(kappa) and kappa > 0):
        raise ValueError(f"kappa must be a positive finite number; got {kappa!r}")
    qscale, norm = kern.scaled(kappa)
    radius = (kern.kappa if kappa is None else float(kappa)) * float(h)
    lo, hi = windows(x, radius)
    return x, volume, kern, qscale, norm, lo, hi


def bind(method, prepared, f, h, cond_limit=DEFAULT_COND_LIMIT):
    """Return ``(call, result)``: ``call()`` re-runs the jitted kernel into ``result``.

    ``call`` does nothing but the jitted gradient evaluation (outputs preallocated),
    which is what a study times.
    """
    meth = get_method(method)
    x, volume, kern, qscale, norm, lo, hi = prepared
    f = _array("f", f, x.size)
    n = x.size
    res = GradientResult(np.empty(n), np.empty(n), np.empty(n, dtype=np.int8), hi - lo)
    args = (x, volume, f, float(h), kern.kid, qscale, norm, lo, hi, meth.order,
            float(cond_limit), res.grad, res.cond, res.flag)
    routine = meth.routine

    def call():
        routine(*args)

    return call, res


def run_prepared(method, prepared, f, h, cond_limit=DEFAULT_COND_LIMIT):
    """Run one method on prepared particles (see ``prepare``); no validation of x."""
    call, res = bind(method, prepared, f, h, cond_limit)
    call()
    return res


def gradient(method, x, volume, f, h, kernel="cubic_spline", kappa=None,
             cond_limit=DEFAULT_COND_LIMIT) -> GradientResult:
    """Gradient of the field ``f`` sampled at ``x`` by ``method`` (see ``sphconv list``).

    Raises ValueError, naming the problem and what is allowed, for unknown names,
    mismatched lengths, non-finite values, unsorted or coincident positions,
    non-positive volumes, h, kappa or cond_limit.
    """
    get_method(method)
    if isinstance(cond_limit, bool) or not (
            isinstance(cond_limit, (int, float, np.integer, np.floating)) and cond_limit > 0):
        raise ValueError(f"cond_limit must be a positive number; got {cond_limit!r}")
    prepared = prepare(x, volume, h, kernel, kappa)
    return run_prepared(method, prepared, f, h, cond_limit)
