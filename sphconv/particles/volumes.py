"""Particle volumes: the rules ``uniform``, ``voronoi`` (1D) and ``shepard``.

Contract
--------
* :func:`check_volumes`: the rule a caller asked for, checked for its dimension, with
  the arguments only ``shepard`` takes.
* :func:`voronoi_volumes`: half-gap volumes of sorted positions on [a, b] (1D), summing
  to ``b - a``; :func:`voronoi` the same without the checks (for positions a layout
  has just built).
* :func:`shepard_volumes`: ``1 / sum_j W_ij``, the inverse SPH number density.

``uniform`` needs no function: the layout's lattice volume (``dx`` in 1D,
``Layout.uniform_volume`` in 2D and 3D), filled in by ``make_particles``.
"""
from __future__ import annotations


import numpy as np

from sphconv.particles.spacing import finite_real
from sphconv.util import did_you_mean
from sphconv.values import is_finite_real

__all__ = ["check_volumes", "voronoi_volumes", "voronoi", "shepard_volumes"]


def _positive(name, v) -> float:
    if not (is_finite_real(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number; got {v!r}")
    return float(v)


def check_volumes(volumes, dim: int, default: str, h=None, kernel="cubic_spline",
                  kappa=None) -> str:
    """The volume rule (``default`` for None), checked for ``dim``: one of uniform,
    voronoi (1D only), shepard.  Shepard needs ``h`` (positive, finite) and takes a
    kernel name and ``kappa`` (None or positive, finite); the other rules take none of
    them (a non-default one is refused, not ignored).  ValueError naming the argument
    and the allowed values."""
    rules = ("uniform", "voronoi", "shepard") if dim == 1 else ("uniform", "shepard")
    allowed = f"{', '.join(map(repr, rules))} (or None: the layout's default, {default!r})"
    if volumes is None:
        volumes = default
    if volumes == "voronoi" and dim > 1:
        raise ValueError(f"volumes='voronoi' is not available in dim {dim} (sphconv has "
                         f"Voronoi volumes in 1D only); volumes must be one of {allowed}")
    if not isinstance(volumes, str) or volumes not in rules:
        raise ValueError(f"volumes must be one of {allowed}; got {volumes!r}"
                         f"{did_you_mean(volumes, rules)}")
    if volumes != "shepard":
        if h is not None or kappa is not None or kernel != "cubic_spline":
            raise ValueError(f"h, kernel and kappa are used only by volumes='shepard'; got "
                             f"volumes={volumes!r} with h={h!r}, kernel={kernel!r}, "
                             f"kappa={kappa!r}")
        return volumes
    if h is None:
        raise ValueError("volumes='shepard' needs h, the smoothing length of the number "
                         "density sum_j W_ij (e.g. h = 1.3 * dx); got h=None")
    _positive("h", h)
    if kappa is not None:
        _positive("kappa", kappa)
    # imported here to keep `import sphconv.particles` light (no cycle: kernels imports
    # nothing of particles)
    from sphconv.kernels import get_kernel
    get_kernel(kernel)
    return volumes


def voronoi_volumes(x, a: float, b: float) -> np.ndarray:
    """Half-gap (Voronoi) volumes of sorted positions, the end cells clipped to [a, b].

    Parameters
    ----------
    x : array_like of real numbers, shape (n,)
        Positions, finite, non-decreasing and inside [a, b], n >= 1.
    a, b : float
        The domain, finite, ``a < b``.

    Returns
    -------
    ndarray of float64, shape (n,)
        The volumes; they sum to ``b - a``.

    Raises
    ------
    ValueError
        Naming the argument and what is allowed.
    """
    a, b = finite_real("a", a), finite_real("b", b)
    if not b > a:
        raise ValueError(f"the domain [{a!r}, {b!r}] is empty or reversed; need a < b")
    arr = np.asarray(x)
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"x must be an array of real numbers; got dtype {arr.dtype}")
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"x must be a non-empty 1D array; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("x must be finite")
    if np.any(np.diff(arr) < 0) or arr[0] < a or arr[-1] > b:
        raise ValueError(f"x must be sorted and inside [a, b] = [{a!r}, {b!r}]")
    return voronoi(arr, a, b)


def voronoi(x, a, b) -> np.ndarray:
    """:func:`voronoi_volumes` of float64 ``x`` already known sorted inside [a, b]."""
    mid = 0.5 * (x[1:] + x[:-1])
    edges = np.concatenate(([a], mid, [b]))
    return np.diff(edges)


def shepard_volumes(x, h, kernel="cubic_spline", kappa=None) -> np.ndarray:
    """``V_i = 1 / sum_j W_ij``, the inverse SPH number density (self included), with the
    kernel of x's dimension (x (N,) or (N, d)), through
    :func:`sphconv.api.kernel_sums` (which validates x, h, kernel and kappa).

    Returns float64 (N,), every value positive and finite; ValueError when ``h`` is so
    small that a sum overflows (``W(0) = sigma_d / h^d``)."""
    # imported here to keep `import sphconv.particles` light (no cycle: api imports
    # nothing of particles)
    from sphconv.api import kernel_sums

    sums = np.asarray(kernel_sums(x, h, kernel=kernel, kappa=kappa), dtype=np.float64)
    with np.errstate(divide="ignore", over="ignore"):
        vol = 1.0 / sums
    if not (np.all(np.isfinite(sums)) and np.all(vol > 0) and np.all(np.isfinite(vol))):
        raise ValueError(f"h = {h!r} gives a kernel sum sum_j W_ij that is not a positive "
                         "finite number (sigma_d / h^d overflows?); choose a larger h")
    return vol
