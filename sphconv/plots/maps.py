"""The maps: where on the particle set the error and the ill-conditioning sit.

``error_map`` and ``cond_map`` (entries checked by :mod:`sphconv.plots.figures`, registered in
``sphconv.plots.draw.FIGURES``) draw one case per panel, the cases that
:func:`sphconv.plots.figures.map_rows` picks from the scene's rows of the cases table (one per
method, at one function, dx and eta), each read from ``particles/<case_id>.parquet``
(the runner writes those files for the cases :func:`sphconv.plots.figures.map_cases` marks).

What a panel shows, by the dimension of the particle file (``x``; ``y``; ``z``):

* 2D: every particle at its position (equal aspect), coloured by log10 of its error
  (the Euclidean norm of the vector error) or of its scaled condition number.
* 3D: two panels per case, the (x, y) positions of a slice through the middle (the
  particles of the lattice plane nearest the box centre along z, or within dx/2 of it
  for an unstructured set: :func:`plane_mask`) and of the face z = a_2 (the plane of
  particles on or nearest it, by the same rule).
* 1D: the value against x, log scale, in the method's colour (no colour bar).

One colour scale (and one colour bar) serves every panel of a figure: from the
smallest to the largest finite positive value shown.  A value of exactly 0 is drawn
at the bottom of the scale.  Particles whose value is not finite (flagged particles
have a NaN error; a method that inverts nothing has a NaN condition number) are red
crosses, counted in the panel's legend; flagged particles with a finite value (an
error the singular policy's fallback gave, or the condition number that flagged them)
are coloured and ringed in black, counted too.  A case without its particle file gets
an empty panel that says so.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
from matplotlib.colors import Normalize
from matplotlib.lines import Line2D

from sphconv.plots.figures import FAIL_COLOUR, map_rows, method_style
from sphconv.analysis.series import expand_layout_params, reader_keys
from sphconv.util import fmt_value

__all__ = ["plane_mask", "draw_error_map", "draw_cond_map", "MAP_WHAT"]

#: map column -> what its colour bar and title say
MAP_WHAT = {"error": ("log10 error", "log10 of the per-particle error |grad - exact|"),
            "cond": ("log10 cond", "log10 of the scaled condition number")}
#: what the ring round a flagged particle with a finite value means, per map column
_RINGED = {"error": "fallback value", "cond": "cond shown"}
_PANEL_IN = 3.2  # width of one panel, inches
_CMAP = "viridis"


def plane_mask(z, z0: float, dx: float) -> np.ndarray:
    """The particles of one plane z ~ z0 of a 3D set.

    Parameters
    ----------
    z : array of float
        The particles' z coordinates.
    z0 : float
        The plane sought (the box centre, or the face a_2).
    dx : float
        The particle spacing of the case.

    Returns
    -------
    numpy.ndarray of bool
        For a lattice-like set (at most sqrt(N) distinct z levels, to 1e-6 dx): the
        particles of the level nearest z0 (of two equally near, the lower).  Otherwise
        (jittered, random): the particles within dx/2 of z0.
    """
    z = np.asarray(z, dtype=float)
    if z.size == 0:
        return np.zeros(0, dtype=bool)
    tol = 1e-6 * dx
    levels = np.unique(np.round(z / tol))
    if levels.size ** 2 <= z.size:
        d = np.abs(z - z0)
        near = d <= d.min() + tol
        return np.abs(z - z[near].min()) <= tol
    return np.abs(z - z0) <= 0.5 * dx


def _box(row, parts: pd.DataFrame, dim: int) -> list[list[float]]:
    """[[lo, hi], ...] per axis: the case's ``box`` column, else the particles' extent."""
    text = row.get("box", "")
    if isinstance(text, str) and text:
        return [[float(a), float(b)] for a, b in json.loads(text)]
    axes = ("x", "y", "z")[:dim]
    return [[float(parts[c].min()), float(parts[c].max())] for c in axes]


def _dim(parts: pd.DataFrame) -> int:
    return 3 if "z" in parts else 2 if "y" in parts else 1


def _labels(rows: pd.DataFrame) -> list[str]:
    """Per row: method, eta and the other series keys that differ between the panels."""
    r = expand_layout_params(rows)
    keys = [k for k in reader_keys(drop=("scene", "method", "eta", "function", "layout_params"))
            if k in r and r[k].nunique(dropna=False) > 1]
    out = []
    for _, row in r.iterrows():
        parts = [str(row.get("method", "")), f"\u03b7={fmt_value(row.get('eta', ''))}"]
        parts += [f"{k}={fmt_value(row[k])}" for k in keys]
        out.append(", ".join(parts))
    return out


def _panels(data: dict, spec: dict, column: str) -> list[dict]:
    """What each panel draws: label, (x, y) positions, values, flags, or a note."""
    scene = data["scene"].get("name", "")
    if data.get("cases") is None:
        return []
    rows = map_rows(spec, data["cases"], f"scene {scene!r}, figure {spec['name']!r}")
    out = []
    for label, (_, row) in zip(_labels(rows), rows.iterrows()):
        path = data["root"] / "particles" / f"{row['case_id']}.parquet"
        if not path.exists():
            out.append({"label": label, "row": row, "dim": 0,
                        "note": f"no per-particle file\nparticles/{path.name}"})
            continue
        parts = pd.read_parquet(path)
        dim = _dim(parts)
        v = parts[column].to_numpy(dtype=float)
        v = np.abs(v) if column == "error" else v  # 1D files hold the signed error
        flag = parts["flag"].to_numpy() if "flag" in parts else np.zeros(v.size, dtype=int)
        base = {"row": row, "dim": dim, "method": str(row.get("method", ""))}
        if dim < 3:
            y = parts["y"].to_numpy(dtype=float) if dim == 2 else None
            out.append({**base, "label": label, "x": parts["x"].to_numpy(dtype=float),
                        "y": y, "v": v, "flag": flag, "box": _box(row, parts, dim)})
            continue
        box = _box(row, parts, 3)
        z = parts["z"].to_numpy(dtype=float)
        for where, z0 in (("slice", 0.5 * (box[2][0] + box[2][1])), ("face", box[2][0])):
            m = plane_mask(z, z0, float(row["dx"]))
            zs = fmt_value(float(z[m].min())) if m.any() else fmt_value(z0)
            out.append({**base, "label": f"{label}\n{where} z={zs}",
                        "x": parts["x"].to_numpy(dtype=float)[m],
                        "y": parts["y"].to_numpy(dtype=float)[m], "v": v[m], "flag": flag[m],
                        "box": box})
    return out


def _norm(panels: list[dict]) -> Normalize:
    """One colour scale over the finite positive values of every panel (log10)."""
    vals = [p["v"][np.isfinite(p["v"]) & (p["v"] > 0)] for p in panels if "v" in p]
    vals = np.concatenate(vals) if vals else np.zeros(0)
    if vals.size == 0:
        return Normalize(-1.0, 0.0)
    lo, hi = math.log10(vals.min()), math.log10(vals.max())
    return Normalize(lo - 0.5, hi + 0.5) if hi - lo < 1e-9 else Normalize(lo, hi)


def _counts(v, flag) -> tuple[np.ndarray, np.ndarray]:
    """(not finite, flagged but finite) masks of a panel."""
    bad = ~np.isfinite(v)
    return bad, ~bad & (np.asarray(flag) != 0)


def _legend(ax, bad, ringed, column, below=0.08):
    """The panel's legend: the counts of NaN / flagged particles (nothing when none)."""
    entries = []
    if bad.any():
        entries.append((Line2D([], [], linestyle="none", marker="x", color=FAIL_COLOUR),
                        f"flagged / NaN: {int(bad.sum())}"))
    if ringed.any():
        entries.append((Line2D([], [], linestyle="none", marker="o", markerfacecolor="none",
                               markeredgecolor="black"),
                        f"flagged, {_RINGED[column]}: {int(ringed.sum())}"))
    if entries:
        ax.legend(*zip(*entries), loc="upper center", bbox_to_anchor=(0.5, -below),
                  frameon=False, fontsize=7, handletextpad=0.3)


def _draw_plane(ax, p, norm, column):
    """A 2D panel (or a 3D slice or face): the particles coloured by log10 value."""
    (x0, x1), (y0, y1) = p["box"][0], p["box"][1]
    n = max(p["v"].size, 1)
    pitch = 72.0 * _PANEL_IN * math.sqrt(max(y1 - y0, 1e-300) / (max(x1 - x0, 1e-300) * n))
    size = float(np.clip((0.9 * pitch) ** 2, 0.2, 60.0))
    bad, ringed = _counts(p["v"], p["flag"])
    good = ~bad
    with np.errstate(divide="ignore"):
        lv = np.where(p["v"] > 0, np.log10(np.where(p["v"] > 0, p["v"], 1.0)), norm.vmin)
    sc = ax.scatter(p["x"][good], p["y"][good], c=lv[good], s=size, cmap=_CMAP, norm=norm,
                    linewidths=0, rasterized=n > 5000)
    ax.scatter(p["x"][ringed], p["y"][ringed], s=3 * size, facecolors="none",
               edgecolors="black", linewidths=0.6)
    ax.scatter(p["x"][bad], p["y"][bad], s=max(2 * size, 9.0), marker="x", c=FAIL_COLOUR,
               linewidths=0.8)
    ax.set_aspect("equal")
    pad = 0.02 * max(x1 - x0, y1 - y0)
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.grid(False)
    _legend(ax, bad, ringed, column)
    return sc


def _draw_line(ax, p, column):
    """A 1D panel: the value against x, log scale; NaN particles as red crosses below."""
    colour, marker = method_style(p["method"])
    bad, ringed = _counts(p["v"], p["flag"])
    ok = ~bad & (p["v"] > 0)
    ax.plot(p["x"][ok], p["v"][ok], linestyle="none", marker=marker, color=colour,
            markersize=3)
    ax.plot(p["x"][ringed], p["v"][ringed], linestyle="none", marker="o", markersize=6,
            markerfacecolor="none", markeredgecolor="black")
    ax.plot(p["x"][bad], np.full(int(bad.sum()), 0.03), linestyle="none", marker="x",
            color=FAIL_COLOUR, transform=ax.get_xaxis_transform(), clip_on=False)
    ax.set_yscale("log")
    ax.set_xlabel("x")
    ax.set_ylabel(column)
    _legend(ax, bad, ringed, column, below=0.16)  # under the x label


def _layout(panels: list[dict]) -> tuple[int, int, float]:
    """(rows, columns, panel height in inches) of the grid of panels."""
    dim = max((p["dim"] for p in panels), default=2)
    ncols = min(len(panels), 4 if dim == 3 else 3)
    nrows = -(-len(panels) // ncols)
    boxes = [p["box"] for p in panels if p.get("box") and len(p["box"]) >= 2]
    aspect = max(((b[1][1] - b[1][0]) / max(b[0][1] - b[0][0], 1e-300) for b in boxes),
                 default=1.0) if dim >= 2 else 0.75
    return nrows, ncols, float(np.clip(_PANEL_IN * aspect, 1.2, 4.5))


def _draw_map(fig, data, spec, column: str):
    """A map of ``column`` (error or cond): every panel, one colour bar, the titles."""
    panels = _panels(data, spec, column)
    title = spec.get("title") or data["scene"].get("title") or data["scene"].get("name", "")
    if not panels:
        ax = fig.add_subplot(111)
        ax.text(0.5, 0.5, "no case to draw", ha="center", transform=ax.transAxes)
        return
    nrows, ncols, height = _layout(panels)
    fig.set_size_inches(_PANEL_IN * ncols + 1.4, (height + 0.9) * nrows + 0.7)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    norm, mappable, row = _norm(panels), None, panels[0]["row"]
    for ax, p in zip(axes, panels):
        ax.set_title(p["label"], fontsize=8)
        if "note" in p:
            ax.text(0.5, 0.5, p["note"], ha="center", va="center", transform=ax.transAxes,
                    color="0.4", fontsize=8)
            ax.set_axis_off()
        elif p["dim"] == 1:
            _draw_line(ax, p, column)
        else:
            mappable = _draw_plane(ax, p, norm, column)
    for ax in axes[len(panels):]:
        ax.set_axis_off()
    if mappable is not None:
        fig.colorbar(mappable, ax=list(axes), label=MAP_WHAT[column][0], shrink=0.9)
    what = MAP_WHAT[column][1] if mappable is not None else f"per-particle {column} against x"
    fig.suptitle(f"{title}\n{what} at dx={fmt_value(float(row['dx']))}, "
                 f"{row.get('function', '')}", fontsize=10)


def draw_error_map(fig, data, spec):
    """The ``error_map`` figure: see the module docstring."""
    _draw_map(fig, data, spec, "error")


def draw_cond_map(fig, data, spec):
    """The ``cond_map`` figure: see the module docstring."""
    _draw_map(fig, data, spec, "cond")
