"""Figures of a finished run, drawn from its tables only (nothing is computed here).

:func:`plot_results` reads ``manifest.json`` and the ``points`` and ``slopes`` tables
that :func:`sphconv.analysis.write_slopes` writes (it writes them first when they are
missing or older than ``cases.parquet``), and draws, for every scene, the figures the
scene asks for in its TOML ``figures`` list (default ``["rmse_dx"]``) into
``<results_dir>/figures/<scene>_<name>.<format>``.  What a ``figures`` entry may say,
and its validation, live in :mod:`sphconv.figures` (which does not import
matplotlib); this module registers the drawing of each kind in :data:`FIGURES`.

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

Colours and markers come from a fixed map of method names
(:data:`sphconv.figures.METHOD_STYLES`), so a method looks the same in every figure;
red is kept for failures.
"""
from __future__ import annotations

import math
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from .analysis import write_slopes  # noqa: E402
from .errors import UserError  # noqa: E402
from .figures import (FAIL_COLOUR, FIGURE_KINDS, FORMATS, METHOD_STYLES,  # noqa: E402
                      figure_path, method_style, validate_figure, validate_figures)
from .series import expand_layout_params, reader_keys  # noqa: E402
from .schema import SCHEMA_VERSION  # noqa: E402
from .statuses import BROKEN_STATUSES  # noqa: E402
from .fileio import atomic_write, make_dirs  # noqa: E402
from .store import manifest_version, read_manifest, read_table  # noqa: E402
from .util import did_you_mean, fmt_value, unknown_name  # noqa: E402

__all__ = ["FIGURES", "METHOD_STYLES", "FORMATS", "method_style", "validate_figure",
           "validate_figures", "figure_path", "plot_results"]

_LINESTYLES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 3)), (0, (8, 2)),
               (0, (3, 1, 1, 1)))
_FLOOR_NEAR = 100.0  # draw a series' round-off floor when its error comes this close to it
_RC = {"axes.grid": True, "grid.alpha": 0.3, "grid.linewidth": 0.5,
       "svg.hashsalt": "sphconv", "svg.fonttype": "none", "legend.fontsize": 7.5, "axes.titlesize": 10}


# ------------------------------------------------------------------ series styles


def _sort_key(v):
    if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
        return (0, float(v), "")
    return (1, 0.0, str(v))


class _Styler:
    """Labels and styles of the series of one scene (same in all its figures)."""

    def __init__(self, points: pd.DataFrame):
        keys = [k for k in reader_keys(drop=("scene", "method")) if k in points.columns]
        first = points.drop_duplicates("series_id")
        self.varying = [k for k in keys if first[k].nunique(dropna=False) > 1]
        self._raw = {r["series_id"]: tuple(r[k] for k in self.varying) for _, r in first.iterrows()}
        variants = sorted({self._variant(r) for _, r in first.iterrows()},
                          key=lambda v: [_sort_key(x) for _, x in v])
        self._ls = {v: _LINESTYLES[i % len(_LINESTYLES)] for i, v in enumerate(variants)}
        order = list(METHOD_STYLES)
        self.order = {
            sid: (order.index(m) if m in order else len(order), str(m),
                  [_sort_key(x) for x in self._raw[sid]])
            for sid, m in zip(first["series_id"], first.get("method", [""] * len(first)))}

    def series(self, points: pd.DataFrame):
        """(series_id, rows) pairs in a fixed order: method as in METHOD_STYLES, then eta..."""
        groups = dict(tuple(points.groupby("series_id", sort=False)))
        for sid in sorted(groups, key=lambda s: self.order.get(s, (99, "", []))):
            yield sid, groups[sid]

    def _variant(self, row) -> tuple:
        return tuple((k, fmt_value(row[k])) for k in self.varying)

    def label(self, row) -> str:
        parts = [str(row.get("method", ""))]
        for k, v in self._variant(row):
            parts.append(f"\u03b7={v}" if k == "eta" else f"{k}={v}")
        return ", ".join(parts)

    def style(self, row) -> dict:
        colour, marker = method_style(str(row.get("method", "")))
        return {"color": colour, "marker": marker, "linestyle": self._ls[self._variant(row)]}


# ------------------------------------------------------------------ legend entries


def _series_handle(st: dict) -> Line2D:
    """The legend line of a series: its colour, line style and marker."""
    return Line2D([], [], color=st["color"], linestyle=st["linestyle"], marker=st["marker"],
                  markersize=5)


def _broken_entry() -> tuple:
    """The legend entry of the red crosses (singular, non-finite or failed cases)."""
    return (Line2D([], [], linestyle="none", marker="x", color=FAIL_COLOUR,
                   markeredgewidth=1.6), "singular / non-finite / failed")


def _mark_unstable(ax, g, x, y) -> bool:
    """Grey squares round the points of ``g`` whose timing is unstable; whether any."""
    bad = g[g["time_unstable"].astype(bool)] if "time_unstable" in g.columns else g.iloc[:0]
    ax.plot(bad[x], bad[y], linestyle="none", marker="s", markersize=9, markerfacecolor="none",
            markeredgecolor="0.45", markeredgewidth=0.9, zorder=5)
    return not bad.empty


_UNSTABLE_ENTRY = (Line2D([], [], linestyle="none", marker="s", markerfacecolor="none",
                          markeredgecolor="0.45"), "unstable timing (IQR > 20% of median)")


def _reference_entry(label: str) -> tuple:
    """The legend entry of a dashed grey reference line (round-off floor, O(N))."""
    return Line2D([], [], color="0.55", linestyle="--", linewidth=0.8), label


def _slope_text(s) -> str:
    """The legend text of a slopes row: 'p=2.00 [1.98, 2.02]', 'exact (round-off)' or
    'no slope (why)'.  claims/select.py has its own (longer) text for a verdict."""
    if s is None:
        return ""
    reason = str(s.get("reason", "") or "")
    if reason == "round-off":
        return "exact (round-off)"
    if reason:
        return f"no slope ({reason.split(' at ')[0].split(';')[0]})"
    slope = s["slope"]
    if not math.isfinite(slope):
        return "no slope"
    if math.isfinite(s.get("ci_low", math.nan)):
        return f"p={slope:.2f} [{s['ci_low']:.2f}, {s['ci_high']:.2f}]"
    return f"p={slope:.2f}"


# ------------------------------------------------------------------ shared drawing


def _log_axes(fig):
    ax = fig.add_subplot(111)
    ax.set_xscale("log")
    ax.set_yscale("log")
    return ax


def _mark_broken(ax, x):
    """Red crosses on the bottom axis at the given x (data) positions."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x) & (x > 0)]
    if x.size:
        ax.plot(x, np.full(x.size, 0.03), linestyle="none", marker="x", color=FAIL_COLOUR,
                markersize=7, markeredgewidth=1.6, transform=ax.get_xaxis_transform(),
                clip_on=False, zorder=5)


def _finish(ax, spec, data, subtitle, handles, labels, extra):
    """Title, axis-side legend (series, then ``extra`` entries), and a note on empty axes."""
    title = spec.get("title") or data["scene"].get("title") or data["scene"].get("name", "")
    ax.set_title(f"{title}\n{subtitle}")
    handles = list(handles) + [h for h, _ in extra]
    labels = list(labels) + [lab for _, lab in extra]
    if handles:
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  frameon=False, borderaxespad=0.0)
    if not ax.has_data():
        ax.text(0.5, 0.5, "no finite data", transform=ax.transAxes, ha="center", va="center",
                color="0.4")
        ax.set_ylim(1e-16, 1.0)


def _triangle(ax, slope_values, xs, ys):
    """A reference slope triangle in the lower right of the data, slope = a rounded fit."""
    sl = [s for s in slope_values if math.isfinite(s) and s > 0.3]
    xs = np.asarray([x for x in xs if math.isfinite(x) and x > 0])
    ys = np.asarray([y for y in ys if math.isfinite(y) and y > 0])
    if not sl or xs.size < 2 or ys.size < 2:
        return
    p = max(0.5, round(2.0 * float(np.median(sl))) / 2.0)
    xmin, xmax, ymin, ymax = xs.min(), xs.max(), ys.min(), ys.max()
    if xmax <= xmin or ymax <= ymin:
        return
    span = min((xmax / xmin) ** 0.25, (ymax / ymin) ** (0.3 / p))
    if span <= 1.05:
        return
    x2 = xmax / (xmax / xmin) ** 0.05
    x1 = x2 / span
    y1 = ymin * (ymax / ymin) ** 0.05
    y2 = y1 * span ** p
    ax.plot([x1, x2, x2, x1], [y1, y1, y2, y1], color="0.35", linewidth=0.9, zorder=1)
    ax.text(x2 * span ** 0.08, math.sqrt(y1 * y2), f"{p:g}", color="0.25", fontsize=8,
            va="center", ha="left")
    ax.text(math.sqrt(x1 * x2), y1 / span ** (0.12 * p), "1", color="0.25", fontsize=8,
            va="top", ha="center")


# ------------------------------------------------------------------ figure kinds


def _error_series(ax, g, st) -> dict:
    """Draw one series of rmse_dx; return what it showed (for the legend and triangle)."""
    ok = g[(g["mark"].isin(["used", "roundoff", "preasymptotic", "no_fit"])) & (g["value"] > 0)]
    ax.plot(ok["dx"], ok["value"], color=st["color"], linestyle=st["linestyle"],
            linewidth=1.2, marker="none")
    used = ok[ok["mark"] == "used"]
    out = ok[ok["mark"] != "used"]
    ax.plot(used["dx"], used["value"], linestyle="none", marker=st["marker"],
            color=st["color"], markersize=5)
    ax.plot(out["dx"], out["value"], linestyle="none", marker=st["marker"],
            markerfacecolor="none", markeredgecolor=st["color"], markersize=5)
    fb = ok[ok["status"] == "fallback"]
    ax.plot(fb["dx"], fb["value"], linestyle="none", marker="+", color="black",
            markersize=8, markeredgewidth=1.0, zorder=4)
    broken = g[g["mark"].isin(BROKEN_STATUSES)]
    _mark_broken(ax, broken["dx"])
    with np.errstate(divide="ignore", invalid="ignore"):
        near = (ok["value"] / ok["roundoff_floor"]).min() if not ok.empty else math.inf
    floor = math.isfinite(near) and near < _FLOOR_NEAR
    if floor:
        ax.plot(g["dx"], g["roundoff_floor"], color="0.55", linestyle="--", linewidth=0.8,
                label=None, zorder=0)
    return {"hollow": not out.empty, "broken": not broken.empty, "fallback": not fb.empty,
            "floor": floor, "xs": list(used["dx"]), "ys": list(used["value"])}


def _rmse_dx(fig, data, spec):
    ax = _log_axes(fig)
    pts, sl, styler = data["points"], data["slopes"], data["styler"]
    y = spec["y"]
    pts = pts[pts["column"] == y]
    sl = sl[sl["column"] == y].set_index("series_id") if not sl.empty else sl
    handles, labels, fitted, xs, ys = [], [], [], [], []
    seen = {"hollow": False, "broken": False, "fallback": False, "floor": False}
    for sid, g in styler.series(pts):
        g = g.sort_values("dx")
        row = g.iloc[0]
        st = styler.style(row)
        s = sl.loc[sid] if sid in getattr(sl, "index", []) else None
        shown = _error_series(ax, g, st)
        for k in seen:
            seen[k] |= shown[k]
        xs += shown["xs"]
        ys += shown["ys"]
        handles.append(_series_handle(st))
        labels.append(f"{styler.label(row)}: {_slope_text(s)}")
        if s is not None:
            fitted.append(float(s["slope"]))
    _triangle(ax, fitted, xs, ys)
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
    ax.set_xlabel("dx")
    ax.set_ylabel(y)
    _finish(ax, spec, data, f"{y} against dx; p = fitted slope [95% interval]",
            handles, labels, extra)


def _rmse_time(fig, data, spec):
    ax = _log_axes(fig)
    pts, styler = data["points"], data["styler"]
    y = spec["y"]
    pts = pts[pts["column"] == y]
    handles, labels = [], []
    broken_seen = unstable_seen = False
    for sid, g in styler.series(pts):
        g = g.sort_values("dx", ascending=False)
        row = g.iloc[0]
        st = styler.style(row)
        ok = g[~g["mark"].isin([*BROKEN_STATUSES, "undefined"]) & (g["value"] > 0)]
        ax.plot(ok["time_s"], ok["value"], color=st["color"], linestyle=st["linestyle"],
                marker=st["marker"], markersize=4.5, linewidth=1.1)
        broken = g[g["mark"].isin(BROKEN_STATUSES)]
        _mark_broken(ax, broken["time_s"])
        broken_seen |= not broken.empty
        unstable_seen |= _mark_unstable(ax, ok, "time_s", "value")
        handles.append(_series_handle(st))
        labels.append(styler.label(row))
    front = pts[pts["on_front"].astype(bool) & (pts["value"] > 0)].sort_values("time_s")
    extra = []
    if not front.empty:
        ax.plot(front["time_s"], front["value"], color="black", linestyle="--", linewidth=0.9,
                drawstyle="steps-post", zorder=4)
        ax.plot(front["time_s"], front["value"], linestyle="none", marker="o", markersize=9,
                markerfacecolor="none", markeredgecolor="black", markeredgewidth=0.9, zorder=4)
        extra.append((Line2D([], [], color="black", linestyle="--", marker="o",
                             markerfacecolor="none", linewidth=0.9), "Pareto front"))
    if broken_seen:
        extra.append(_broken_entry())
    if unstable_seen:
        extra.append(_UNSTABLE_ENTRY)
    ax.set_xlabel("time of one gradient evaluation [s] (median of calibrated samples)")
    ax.set_ylabel(y)
    _finish(ax, spec, data, f"work precision: {y} against run time", handles, labels, extra)


def _time_n(fig, data, spec):
    ax = _log_axes(fig)
    pts, styler = data["points"], data["styler"]
    y = spec["y"]
    # timings do not depend on the error column: take one column's copy of the points
    pts = pts[pts["column"] == pts["column"].iloc[0]] if not pts.empty else pts
    handles, labels = [], []
    broken_seen = unstable_seen = False
    ns, ts = [], []
    for sid, g in styler.series(pts):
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
#: their y columns are declared in sphconv.figures.FIGURE_KINDS.
FIGURES = {"rmse_dx": _rmse_dx, "rmse_time": _rmse_time, "time_n": _time_n}
assert set(FIGURES) == set(FIGURE_KINDS), "plots.FIGURES and figures.FIGURE_KINDS disagree"


# ------------------------------------------------------------------ driver


def _read_table(root: Path, stem: str) -> pd.DataFrame:
    return read_table(root, stem, f"run `sphconv plot {root}` to rewrite it")


def _tables_stale(root: Path) -> bool:
    """Whether points/slopes must be rewritten: missing, older than the cases table, or
    written for an older schema (their columns would be the old ones)."""
    if (root / "manifest.json").exists() and \
            manifest_version(read_manifest(root)) != SCHEMA_VERSION:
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
    manifest = read_manifest(root) if (root / "manifest.json").exists() else {}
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


def _draw_scene(root, i, scene, points, slopes, formats) -> list[Path]:
    """Every figure of one scene, in every format; the paths written."""
    name = scene.get("name")
    specs = _unique([validate_figure(f, f"scenes[{i}].figures[{j}]")
                     for j, f in enumerate(scene.get("figures") or ["rmse_dx"])])
    sp = points[points["scene"] == name] if "scene" in points.columns else points
    ss = slopes[slopes["scene"] == name] if "scene" in slopes.columns else slopes
    data = {"scene": scene, "points": sp, "slopes": ss,
            "styler": _Styler(sp) if not sp.empty else None}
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
                    p, format=fmt, dpi=150, metadata=meta))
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
    make_dirs(root / "figures")
    written = []
    with matplotlib.rc_context(_RC):
        for i, scene in enumerate(chosen):
            written += _draw_scene(root, i, scene, points, slopes, formats)
    return written
