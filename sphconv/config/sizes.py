"""The sizes a scene of a study file asks for, checked before anything is built.

Contract
--------
The study reader (sphconv.config.load) calls these while it reads a scene.  Each check is
arithmetic on the values of the file (Python ints and floats, ``math.isfinite``),
against the caps of :mod:`sphconv.limits`, and raises
:class:`sphconv.errors.ConfigError` naming the key to change and what is allowed:

* :func:`dx_levels`: every spacing of a scene, from a list or a ``{ start, ratio,
  levels }`` rule (at most ``MAX_DX_LEVELS`` levels), divides the domain into at most
  ``MAX_INTERVALS`` whole intervals, is resolvable in float64 at the domain's ends, and
  suits the layout (e.g. a graded ratio whose ``ratio**N`` would overflow);
* :func:`check_product`: a product of list lengths (the cases of a scene, the swept
  layout parameters) stays within ``MAX_ROWS``, computed before the product is formed;
* :func:`check_support`: ``h = eta dx`` is positive and the support radius
  ``kappa h`` finite for every eta, dx and kernel of the scene;
* :func:`scene_rows`: the number of (scene, case) rows a scene expands to, which the
  reader sums over the scenes against ``MAX_ROWS``.
"""
from __future__ import annotations

import json
import math

from sphconv.limits import MAX_DX_LEVELS, MAX_ROWS
from sphconv.particles import SpacingTooFine, n_intervals
from sphconv.values import check_keys, fail, integer, listed, number

__all__ = ["dx_levels", "check_product", "check_support", "scene_rows", "bytes_per_particle",
           "memory_estimate"]


def dx_levels(key: str, v, domain, layout, layout_params) -> tuple[float, ...]:
    """The spacings of ``v`` (a list, or a ``{ start, ratio, levels }`` rule at ``key``),
    each checked on ``domain`` (``(a, b)``, or ``(lo, hi)`` tuples per axis in 2D and 3D)
    by :func:`sphconv.particles.n_intervals` (per axis) and by the
    ``layout`` entry's ``check_size`` for every JSON text of ``layout_params``.

    A failing list item is named ``key[i]``.  A rule blames ``key.start`` for its first
    level; for a later level, ``key.levels`` when the spacing is too fine (or too many
    intervals for the layout), saying how many levels fit, and ``key.ratio`` when it
    does not divide the domain.
    """
    if not isinstance(v, dict):
        values = [number(d, f"{key}[{i}]", positive=True)
                  for i, d in enumerate(listed(v, key, what="spacings"))]
        for i, d in enumerate(values):
            try:
                _check_level(domain, d, layout, layout_params)
            except ValueError as e:
                fail(f"{key}[{i}]", str(e))
        return tuple(values)
    check_keys(v, key, ("start", "ratio", "levels"), what="dx rule key")
    for req in ("start", "levels"):
        if req not in v:
            fail(key, f"a dx refinement rule needs '{req}' (keys: start, ratio, levels)")
    start = number(v["start"], f"{key}.start", positive=True)
    ratio = number(v.get("ratio", 0.5), f"{key}.ratio", positive=True, hi=1.0, hi_open=True)
    levels = integer(v["levels"], f"{key}.levels", lo=1, hi=MAX_DX_LEVELS,
                     why=" (sphconv.limits.MAX_DX_LEVELS)")
    values = [start * ratio ** k for k in range(levels)]
    for k, d in enumerate(values):
        try:
            _check_level(domain, d, layout, layout_params)
        except _TooMany as e:
            if k == 0:
                fail(f"{key}.start", str(e))
            fail(f"{key}.levels", f"level {k} of the rule: {e}; use levels = {k} or fewer")
        except ValueError as e:
            fail(f"{key}.start" if k == 0 else f"{key}.ratio", f"level {k} of the rule: {e}")
    return tuple(values)


class _TooMany(ValueError):
    """A spacing too fine for the domain, or too many intervals for the layout."""


def _check_level(domain, d, layout, layout_params) -> None:
    """``domain``: ``(a, b)`` in 1D, ``(lo, hi)`` tuples per axis in 2D and 3D."""
    a, b = domain
    try:
        n = n_intervals(a, b, d, len(a) if isinstance(a, tuple) else 1)
    except SpacingTooFine as e:
        raise _TooMany(str(e)) from None
    for text in layout_params:
        try:
            layout.check_size(n, json.loads(text))
        except ValueError as e:
            raise _TooMany(str(e)) from None


def check_product(key: str, factors: dict, what: str = "cases") -> int:
    """The product of ``factors`` (name -> count), or a ConfigError at ``key`` when it
    exceeds :data:`sphconv.limits.MAX_ROWS`, the factors spelled out."""
    total = math.prod(factors.values())
    if total > MAX_ROWS:
        parts = " x ".join(f"{n:,} {name}" for name, n in factors.items())
        fail(key, f"asks for {total:,} {what} ({parts}), more than the {MAX_ROWS:,} a study "
                  "may have (sphconv.limits.MAX_ROWS); list fewer values")
    return total


def check_support(eta_key: str, eta_raw, eta: dict, dx, kappas) -> None:
    """``h = eta dx > 0`` and ``kappa h`` finite for every eta of ``eta`` (method ->
    values, read from ``eta_raw`` at ``eta_key``), every dx and every kappa; the error
    names the eta item."""
    lo, hi = min(dx), max(dx)
    for m, values in eta.items():
        for i, e in enumerate(values):
            item = f"{eta_key}.{m}[{i}]" if isinstance(eta_raw, dict) else f"{eta_key}[{i}]"
            if not e * lo > 0:
                fail(item, f"h = eta * dx = {e!r} * {lo!r} underflows to 0; need a larger eta "
                           "or dx")
            for kappa in kappas:
                if not math.isfinite(kappa * (e * hi)):
                    fail(item, f"the support radius kappa * eta * dx = {kappa!r} * {e!r} * "
                               f"{hi!r} overflows float64; need a smaller eta or kappa")


def scene_rows(scene) -> dict:
    """The factors of the number of (scene, case) rows of ``scene`` (a parsed Scene,
    whose ``seeds`` are ``(0,)`` for a layout without seeds), name -> count, as
    :func:`sphconv.run.study.expand` multiplies them."""
    return {"functions": len(scene.functions),
            "(method, eta)": sum(len(scene.eta[m]) for m in scene.methods),
            "dx": len(scene.dx), "kernels": len(scene.kernels),
            "layout parameter sets": len(scene.layout_params), "seeds": len(scene.seeds)}


#: Bytes per particle a 1D case holds at its peak (positions, volumes, field, exact
#: gradient, gradient, cond, flag, neighbour windows and counts, timing copies).
BYTES_PER_PARTICLE_1D = 112


def bytes_per_particle(dim: int) -> int:
    """What a case holds per particle at its peak, in bytes.  1D:
    :data:`BYTES_PER_PARTICLE_1D`.  2D and 3D (the cells engine, ``sphconv.api``):
    positions twice (the caller's and the cell-ordered copy, 16 d), volumes twice (16),
    the field twice (16), exact gradient, gradient and the engine's cell-ordered
    gradient (24 d), cond (8), flag (1), neighbour counts (8) and the cell list's order
    and cell index (16): ``40 d + 65``, 145 in 2D and 185 in 3D; results/bench measured
    a peak of 122 bytes per particle for rk2 in 3D without the caller's arrays."""
    return BYTES_PER_PARTICLE_1D if dim == 1 else 40 * dim + 65


def memory_estimate(n_particles: int, dim: int, basis: int = 1, threads: int = 1,
                    support: float = 0.0) -> int:
    """Estimated peak bytes of one case: ``n_particles * bytes_per_particle(dim)`` plus,
    in 2D and 3D, each thread's gather scratch (``sphconv.methods.cells.engine``): one slot per
    candidate of a cell's stencil of 3^d cells of edge R, about ``(3 support)^d`` on a
    lattice for a support radius of ``support`` spacings (``kappa eta``), each slot
    holding the offsets, weights and the method's ``basis`` values, ``8 (2 d + 2 +
    basis)`` bytes."""
    total = int(n_particles) * bytes_per_particle(dim)
    if dim > 1:
        side = 3.0 * float(support)
        slots = math.ceil(side * side if dim == 2 else side * side * side)  # no libm pow
        total += int(threads) * slots * 8 * (2 * dim + 2 + int(basis))
    return total
