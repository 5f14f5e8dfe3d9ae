"""The settings of a scene that depend on its dimension (``dim = 1, 2, 3``), each
``check(value, key, dim, ...)`` returning the value normalised or raising
:class:`sphconv.errors.ConfigError` naming ``key``.

In 1D every check here gives what sphconv.config.scene gave before 2D and 3D existed
(the same values, the same messages), so every 1D study file reads as it did.

* :func:`dim`      1, 2 or 3 (default 1);
* :func:`box`      ``domain = [a, b]`` (every axis) or ``[[a_0, b_0], [a_1, b_1], ...]``
                   (one interval per axis, 2D and 3D only): returns ``(lo, hi)`` tuples;
* :func:`layout`   the registry entry of the layout in this dimension
                   (:func:`sphconv.particles.box.layout_for`);
* :func:`volumes`  uniform or voronoi in 1D, uniform or shepard in 2D and 3D;
* :func:`methods_in` every method of the scene runs in ``dim`` (``Method.dims``);
* :func:`singular_in` the singular policy applies in ``dim``: 2D and 3D have only
                   ``nan`` (the fallback and lstsq policies are built on the 1D engine).
"""
from __future__ import annotations

from sphconv.config import scene as setting
from sphconv.plugin.run import get_method
from sphconv.particles.box import DIMS, LAYOUTS_ND, layout_for
from sphconv.config.validate import choice, fail, integer

__all__ = ["dim", "box", "layout", "volumes", "methods_in", "singular_in"]


def dim(v, key) -> int:
    """The scene's dimension: 1, 2 or 3."""
    return integer(v, key, lo=min(DIMS), hi=max(DIMS), why=" (sphconv runs in 1, 2 and 3 "
                   "dimensions)")


def box(v, key, d: int):
    """``(lo, hi)``, two tuples of ``d`` floats.  ``[a, b]`` is the same interval on every
    axis; in 2D and 3D a list of ``d`` intervals gives one per axis (``key[k]`` is named
    for a bad one).  Each interval as :func:`sphconv.config.scene.domain` checks it."""
    if isinstance(v, (list, tuple)) and v and all(isinstance(i, (list, tuple)) for i in v):
        if d == 1:
            fail(key, f"one interval per axis is for dim 2 and 3; in 1D give domain = "
                      f"[a, b]; got {v!r:.80}")
        if len(v) != d:
            fail(key, f"dim = {d} needs {d} intervals [[a_0, b_0], ...] (one per axis) or "
                      f"one [a, b] for every axis; got {len(v)}")
        ends = [setting.domain(iv, f"{key}[{k}]") for k, iv in enumerate(v)]
    else:
        ends = [setting.domain(v, key)] * d
    return tuple(float(a) for a, _ in ends), tuple(float(b) for _, b in ends)


def layout(v, key, d: int):
    """The registry entry of layout ``v`` in dimension ``d``."""
    if not isinstance(v, str):
        fail(key, f"expected a layout name; got {v!r:.80}")
    try:
        return layout_for(v, d)
    except ValueError as e:
        fail(key, str(e))


def volumes(v, key, d: int):
    """A volume rule, or None (the layout's default): uniform or voronoi in 1D, uniform
    or shepard (1 / sum_j W_ij with the scene's kernel and h) in 2D and 3D."""
    if d == 1:
        return setting.volumes(v, key)
    if v == "voronoi":
        fail(key, f"volumes = \"voronoi\" is 1D only (sphconv has no Voronoi volumes in "
                  f"dim {d}); use \"uniform\" or \"shepard\"")
    return None if v is None else choice(v, key, ("uniform", "shepard"), "volume rule")


def methods_in(methods, key, d: int) -> None:
    """Every method runs in dimension ``d``."""
    for j, m in enumerate(methods):
        dims = get_method(m).dims
        if d not in dims:
            fail(f"{key}[{j}]", f"method {m!r} runs in dim {', '.join(map(str, dims))}"
                                f", not in dim {d}")


def singular_in(policy, key, d: int) -> None:
    """The policy applies in dimension ``d`` (2D and 3D: ``nan`` only)."""
    if d > 1 and policy != "nan":
        fail(key, f"singular = {policy!r} is 1D only (its fallback and least-squares "
                  f"solves are built on the 1D engine); in dim {d} use singular = \"nan\": "
                  "flagged particles are NaN and counted")
