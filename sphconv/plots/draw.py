"""Figures of a finished run, drawn from its tables only (nothing is computed here).

:func:`plot_results` reads ``manifest.json`` and the ``points`` and ``slopes`` tables
that :func:`sphconv.analysis.slopes.write_slopes` writes (it writes them first when they are
missing or older than ``cases.parquet``), and draws, for every scene, the figures the
scene asks for in its TOML ``figures`` list (default ``["rmse_dx"]``) into
``<results_dir>/figures/<scene>_<name>.<format>``.  What a ``figures`` entry may say,
and its validation, live in :mod:`sphconv.plots.figures` (which does not import
matplotlib); this module registers the drawing of each kind in :data:`FIGURES`.
The entries are validated once where they are read: a study's at its load
(:func:`sphconv.config.load.load_study`), a finished run's when this module reads its manifest
(:func:`sphconv.results.store.read_manifest` with
:func:`sphconv.plots.figures.normalise_scene_figures`); the drawing trusts them.

Every figure is a :class:`matplotlib.figure.Figure` object, never a pyplot figure, and
is saved through ``Figure.savefig``, which renders PNG with the Agg canvas whatever the
backend: importing this module selects no backend (no ``matplotlib.use``), so a
program that imports sphconv keeps its own.

Figure kinds (:data:`FIGURES`)
------------------------------
* ``rmse_dx``   error against dx, log-log, a line per series (colour and marker per
  method, line style per eta and other keys), fitted slope and 95% interval in the
  legend, a slope triangle, filled markers inside the fit window, hollow outside,
  broken cases as red crosses on the bottom axis, fallback cases with a black plus,
  the round-off floor dashed grey for series within 100x of it.
* ``rmse_time`` error against run time (work precision), the Pareto front dashed.
* ``time_n``    run time against N, min-max error bars, a grey O(N) reference.
Unstable timings (``sphconv.timing``) are ringed by grey squares in both.
* ``rmse_classes`` rmse_dx per error class (all, interior, face, edge_corner): one
  panel per method with the classes as line styles, or one panel per class
  (sphconv.plots.classes).
* ``error_map``, ``cond_map``  the particles coloured by log10 of their error or
  condition number, one panel per method, from the per-particle files: sphconv.plots.maps.
rmse_dx, rmse_time and rmse_classes draw one panel or one panel per value of a series
key (the ``panels`` key; default and design in sphconv.plots.figures, "Panels").  The shared
pieces (series styles, legend entries, axes, panel grids, legend sizing, log ticks)
live in sphconv.plots.parts.

Layout: nothing is cut and no legend squashes the axes.  A single panel keeps its
legend beside it, and the figure grows (from 8 x 4.8 in) to the measured size of the
legend; panels get a legend each underneath, the figure sized from those; files are
saved with ``bbox_inches="tight"``.  Log axes label minor ticks only when fewer than
two powers of ten are in view (at mantissas 2 and 5).

Colours and markers come from a fixed map of method names
(:data:`sphconv.plots.figures.METHOD_STYLES`), so a method looks the same in every figure,
except in a panel of one method, where the colour tells its series (eta) apart, from
an ordered palette; red is kept for failures.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from sphconv.analysis.slopes import write_slopes
from sphconv.errors import UserError
from sphconv.plots.figures import (FAIL_COLOUR, FIGURE_KINDS, FORMATS, MAP_KINDS, figure_path,
                                   normalise_scene_figures, validate_figure)
from sphconv.plots.maps import draw_cond_map, draw_error_map
from sphconv.plots.classes import draw_rmse_classes
from sphconv.plots.parts import (_Styler, _broken_entry, _error_series, _finish,
                         _finish_panels, _log_axes, _mark_broken, _mark_unstable,
                         _panel_grid, _panel_groups, _panel_key, _panel_legend,
                         _reference_entry, _series_handle, _slope_text, _title, _triangle,
                         _UNSTABLE_ENTRY)
from sphconv.analysis.series import expand_layout_params
from sphconv.results.schema import SCHEMA_VERSION
from sphconv.statuses import BROKEN_STATUSES
from sphconv.results.fileio import atomic_write, make_dirs
from sphconv.results.store import manifest_version, read_cases, read_manifest, read_table
from sphconv.util import did_you_mean, unknown_name

__all__ = ["FIGURES", "plot_results"]

#: The figures of a scene whose entry names none (a scene of the tables only, or a
#: manifest scene without ``figures``), normalised once here.
DEFAULT_FIGURES = (validate_figure("rmse_dx", "figures[0]"),)

_RC = {"axes.grid": True, "grid.alpha": 0.3, "grid.linewidth": 0.5,
       "svg.hashsalt": "sphconv", "svg.fonttype": "none", "legend.fontsize": 7.5, "axes.titlesize": 10}


def _paneled(fig, data, spec, draw_panel, text):
    """rmse_dx or rmse_time: one axes with the legend beside it, or one panel per value
    of the figure's panels key (sphconv.plots.figures, "Panels"), each with its own legend.

    ``draw_panel(ax, points, style, label)`` draws the series of ``points`` with
    ``style(row)`` and ``label(row)`` and returns (handles, labels, extra entries)."""
    pts, styler = data["points"], data["styler"]
    pts = pts[pts["column"] == spec["y"]]
    key = _panel_key(spec, pts, styler)
    groups = _panel_groups(pts, key)
    if len(groups) == 1:
        ax = _log_axes(fig)
        handles, labels, extra = draw_panel(ax, pts, styler.style, styler.label)
        ax.set_xlabel(text["xlabel"])
        ax.set_ylabel(text["ylabel"])
        _finish(ax, spec, data, text["subtitle"], handles, labels, extra)
        return
    by_variant = "method" not in pts.columns or all(
        g["method"].nunique(dropna=False) <= 1 for _, g in groups)
    axes, ncols = _panel_grid(fig, len(groups))
    legends, shared = [], {}
    for ax, (title, g) in zip(axes, groups):
        handles, labels, extra = draw_panel(
            ax, g, lambda row: styler.style(row, by_variant),
            lambda row: styler.label(row, drop=key))
        ax.set_title(title, fontsize=9)
        legends.append(_panel_legend(ax, handles, labels))
        for h, lab in extra:
            shared.setdefault(lab, h)
    _finish_panels(fig, axes, ncols, legends, [(h, lab) for lab, h in shared.items()],
                   {**text, "title": _title(spec, data),
                    "xlabel": text.get("panel_xlabel", text["xlabel"]),
                    "subtitle": f"{text['subtitle']}; one panel per {key}"})


def _rmse_dx(fig, data, spec):
    y = spec["y"]
    sl = data["slopes"]
    sl = sl[sl["column"] == y].set_index("series_id") if not sl.empty else sl

    def panel(ax, pts, style, label):
        handles, labels, fitted, xs, ys = [], [], [], [], []
        seen = {"hollow": False, "broken": False, "fallback": False, "floor": False}
        for sid, g in data["styler"].series(pts):
            g = g.sort_values("dx")
            row = g.iloc[0]
            st = style(row)
            s = sl.loc[sid] if sid in getattr(sl, "index", []) else None
            shown = _error_series(ax, g, st)
            for k in seen:
                seen[k] |= shown[k]
            xs += shown["xs"]
            ys += shown["ys"]
            handles.append(_series_handle(st))
            labels.append(f"{label(row)}: {_slope_text(s)}")
            if s is not None:
                fitted.append(float(s["slope"]))
        _triangle(ax, fitted, xs, ys)
        return handles, labels, _dx_extra(seen)

    _paneled(fig, data, spec, panel, {"xlabel": "dx", "ylabel": y, "subtitle":
                                      f"{y} against dx; p = fitted slope [95% interval]"})


def _dx_extra(seen: dict) -> list:
    """The legend entries of the marks an rmse_dx panel showed."""
    extra = []
    if seen["hollow"]:
        extra.append((Line2D([], [], linestyle="none", marker="o", markerfacecolor="none",
                             markeredgecolor="0.3"), "hollow: outside fit window"))
    if seen["broken"]:
        extra.append(_broken_entry())
    if seen["fallback"]:
        extra.append((Line2D([], [], linestyle="none", marker="+", color="black",
                             markersize=8), "singular particles given the fallback (counted)"))
    if seen["floor"]:
        extra.append(_reference_entry("round-off floor"))
    return extra


def _rmse_time(fig, data, spec):
    y = spec["y"]
    everything = data["points"][data["points"]["column"] == y]
    front = everything[everything["on_front"].astype(bool) & (everything["value"] > 0)]
    front = front.sort_values("time_s")

    def panel(ax, pts, style, label):
        handles, labels = [], []
        broken_seen = unstable_seen = False
        for _sid, g in data["styler"].series(pts):
            g = g.sort_values("dx", ascending=False)
            row = g.iloc[0]
            st = style(row)
            ok = g[~g["mark"].isin([*BROKEN_STATUSES, "undefined"]) & (g["value"] > 0)]
            ax.plot(ok["time_s"], ok["value"], color=st["color"], linestyle=st["linestyle"],
                    marker=st["marker"], markersize=4.5, linewidth=1.1)
            broken = g[g["mark"].isin(BROKEN_STATUSES)]
            _mark_broken(ax, broken["time_s"])
            broken_seen |= not broken.empty
            unstable_seen |= _mark_unstable(ax, ok, "time_s", "value")
            handles.append(_series_handle(st))
            labels.append(label(row))
        extra = []
        if not front.empty:
            ax.plot(front["time_s"], front["value"], color="black", linestyle="--",
                    linewidth=0.9, drawstyle="steps-post", zorder=4)
            ax.plot(front["time_s"], front["value"], linestyle="none", marker="o",
                    markersize=9, markerfacecolor="none", markeredgecolor="black",
                    markeredgewidth=0.9, zorder=4)
            extra.append((Line2D([], [], color="black", linestyle="--", marker="o",
                                 markerfacecolor="none", linewidth=0.9),
                          "Pareto front" if len(pts) == len(everything)
                          else "Pareto front of the scene (all panels)"))
        if broken_seen:
            extra.append(_broken_entry())
        if unstable_seen:
            extra.append(_UNSTABLE_ENTRY)
        return handles, labels, extra

    _paneled(fig, data, spec, panel, {
        "xlabel": "time of one gradient evaluation [s] (median of calibrated samples)",
        "panel_xlabel": "time of one gradient evaluation [s]",
        "ylabel": y, "subtitle": f"work precision: {y} against run time"})


def _time_n(fig, data, spec):
    ax = _log_axes(fig)
    pts, styler = data["points"], data["styler"]
    y = spec["y"]
    # timings do not depend on the error column: take one column's copy of the points
    pts = pts[pts["column"] == pts["column"].iloc[0]] if not pts.empty else pts
    handles, labels = [], []
    broken_seen = unstable_seen = False
    ns, ts = [], []
    for _sid, g in styler.series(pts):
        g = g.sort_values("n_particles")
        g = g[np.isfinite(g[y]) & (g[y] > 0) & np.isfinite(g["n_particles"])]
        if g.empty:
            continue
        row = g.iloc[0]
        st = styler.style(row)
        kw = {}
        if y == "time_s" and {"time_min_s", "time_max_s"} <= set(g.columns):
            lo = (g["time_s"] - g["time_min_s"]).clip(lower=0).fillna(0)
            hi = (g["time_max_s"] - g["time_s"]).clip(lower=0).fillna(0)
            kw = {"yerr": np.vstack([lo.to_numpy(), hi.to_numpy()])}
        ax.errorbar(g["n_particles"], g[y], color=st["color"], linestyle=st["linestyle"],
                    marker=st["marker"], markersize=4.5, linewidth=1.1, capsize=2,
                    elinewidth=0.7, **kw)
        broken = g[g["mark"].isin(BROKEN_STATUSES)]
        if not broken.empty:
            ax.plot(broken["n_particles"], broken[y], linestyle="none", marker="x",
                    color=FAIL_COLOUR, markersize=7, markeredgewidth=1.6, zorder=5)
            broken_seen = True
        unstable_seen |= _mark_unstable(ax, g, "n_particles", y)
        ns += list(g["n_particles"])
        ts += list(g[y])
        handles.append(_series_handle(st))
        labels.append(styler.label(row))
    extra = []
    if len(ns) >= 2:
        n = np.asarray(ns, dtype=float)
        t = np.asarray(ts, dtype=float)
        n0, t0 = n.max(), float(np.median(t[n == n.max()]))
        nn = np.array([n.min(), n.max()])
        ax.plot(nn, t0 * nn / n0, color="0.55", linestyle="--", linewidth=0.8, zorder=0)
        extra.append(_reference_entry("O(N) reference"))
    if broken_seen:
        extra.append(_broken_entry())
    if unstable_seen:
        extra.append(_UNSTABLE_ENTRY)
    ax.set_xlabel("number of particles N")
    ax.set_ylabel(f"{y} [s]")
    _finish(ax, spec, data, f"run time ({y}) against particle count", handles, labels, extra)


#: figure kind -> the function that draws it, ``draw(fig, data, spec)``; the kinds and
#: their y columns are declared in sphconv.plots.figures.FIGURE_KINDS.
FIGURES = {"rmse_dx": _rmse_dx, "rmse_time": _rmse_time, "time_n": _time_n,
           "rmse_classes": draw_rmse_classes, "error_map": draw_error_map,
           "cond_map": draw_cond_map}
assert set(FIGURES) == set(FIGURE_KINDS), "plots.FIGURES and figures.FIGURE_KINDS disagree"


# ------------------------------------------------------------------ driver


def _read_table(root: Path, stem: str) -> pd.DataFrame:
    return read_table(root, stem, f"run `sphconv plot {root}` to rewrite it")


def _tables_stale(root: Path) -> bool:
    """Whether points/slopes must be rewritten: missing, older than the cases table, or
    written for an older schema (their columns would be the old ones)."""
    if (root / "manifest.json").exists() and \
            manifest_version(read_manifest(root, normalise_scene_figures)) != SCHEMA_VERSION:
        return True
    cases = root / "cases.parquet" if (root / "cases.parquet").exists() else root / "cases.csv"
    for stem in ("points", "slopes"):
        p = root / f"{stem}.parquet"
        if not p.exists() or (cases.exists() and p.stat().st_mtime < cases.stat().st_mtime):
            return True
    return False


def _unique(specs: list[dict]) -> list[dict]:
    """Suffix repeated file names (_2, _3, ...) so no figure overwrites another."""
    seen, out = {}, []
    for spec in specs:
        n = seen[spec["name"]] = seen.get(spec["name"], 0) + 1
        out.append(spec if n == 1 else {**spec, "name": f"{spec['name']}_{n}"})
    return out


def _scenes(root: Path, points: pd.DataFrame, wanted) -> list[dict]:
    """The manifest's scenes, plus any scene of the tables it lacks, restricted to
    ``wanted`` (names; an unknown one is a UserError)."""
    manifest = (read_manifest(root, normalise_scene_figures)
                if (root / "manifest.json").exists() else {})
    scenes = list(manifest.get("scenes") or [])
    known = {s.get("name") for s in scenes}
    if "scene" in points.columns:
        scenes += [{"name": n} for n in points["scene"].drop_duplicates() if n not in known]
    if wanted is None:
        return scenes
    names = [s.get("name") for s in scenes]
    for w in wanted:
        if w not in names:
            raise UserError(f"no scene {w!r} in {root}{did_you_mean(w, names)}; "
                            f"scenes: {', '.join(map(str, names))}")
    return [s for s in scenes if s.get("name") in wanted]


def _draw_scene(root, scene, points, slopes, formats, cases=None) -> list[Path]:
    """Every figure of one scene, in every format; the paths written.  ``cases`` (the
    cases table, read when some scene asks for a map) gives the maps their rows."""
    name = scene.get("name")
    specs = _unique(list(scene.get("figures") or DEFAULT_FIGURES))  # normalised by read_manifest
    sp = points[points["scene"] == name] if "scene" in points.columns else points
    ss = slopes[slopes["scene"] == name] if "scene" in slopes.columns else slopes
    sc = None if cases is None else cases[cases["scene"] == name] if "scene" in cases else cases
    data = {"scene": scene, "points": sp, "slopes": ss, "root": root, "cases": sc,
            "specs": specs, "styler": _Styler(sp) if not sp.empty else None}
    written = []
    for spec in specs:
        fig = Figure(figsize=(8.0, 4.8), layout="constrained")
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")  # limits near the float64 range: drawn anyway
            if sp.empty:
                ax = fig.add_subplot(111)
                ax.text(0.5, 0.5, f"scene {name!r} has no cases", ha="center",
                        transform=ax.transAxes)
            else:
                FIGURES[spec["kind"]](fig, data, spec)
            for fmt in formats:
                path = figure_path(root, name, spec["name"], fmt)
                meta = {"png": {"Software": None}, "pdf": {"CreationDate": None},
                        "svg": {"Date": None}}[fmt]
                atomic_write(path, lambda p, fmt=fmt, meta=meta: fig.savefig(
                    p, format=fmt, dpi=150, metadata=meta, bbox_inches="tight",
                    pad_inches=0.04))
                written.append(path)
    return written


def plot_results(results_dir, formats=("png", "pdf"), scenes=None) -> list[Path]:
    """Draw every figure every scene of a finished run asks for.

    Parameters
    ----------
    results_dir : str or path
        The run: manifest.json and cases.parquet (the points and slopes tables are
        written first when they are missing or older than the cases).
    formats : str or tuple of str, optional
        File formats, from :data:`FORMATS`.
    scenes : iterable of str, optional
        Draw only these scenes (default all: the manifest's, and any other scene of
        the tables, with the default figure).

    Returns
    -------
    list of Path
        The files written, ``<results_dir>/figures/<scene>_<name>.<format>``.

    Raises
    ------
    UserError
        For an unknown format or scene name, a damaged folder or a failed write.
    """
    root = Path(results_dir)
    if isinstance(formats, str):
        formats = (formats,)
    for fmt in formats:
        if fmt not in FORMATS:
            raise UserError(unknown_name("figure format", fmt, FORMATS))
    if _tables_stale(root):
        write_slopes(root)
    points = expand_layout_params(_read_table(root, "points"))
    slopes = _read_table(root, "slopes")
    chosen = _scenes(root, points, scenes)
    maps = any(f["kind"] in MAP_KINDS for s in chosen for f in s.get("figures") or ())
    cases = read_cases(root) if maps else None
    make_dirs(root / "figures")
    written = []
    with matplotlib.rc_context(_RC):
        for scene in chosen:
            written += _draw_scene(root, scene, points, slopes, formats, cases)
    return written
