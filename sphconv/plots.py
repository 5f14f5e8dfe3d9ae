"""Figures of a finished run, drawn from its tables only (nothing is computed here).

:func:`plot_results` reads ``manifest.json`` and the ``points`` and ``slopes`` tables
that :func:`sphconv.analysis.write_slopes` writes (it writes them first when they are
missing or older than ``cases.parquet``), and draws, for every scene, the figures the
scene asks for in its TOML ``figures`` list (default ``["rmse_dx"]``) into
``<results_dir>/figures/<scene>_<name>.<format>``.

Figure kinds (:data:`FIGURES`)
------------------------------
* ``rmse_dx``   error against dx, log-log; a line per series (colour and marker per
  method, line style per eta and other varying keys), the fitted slope and its 95%
  interval in the legend, a reference slope triangle, filled markers inside the fit
  window and hollow ones outside it (pre-asymptotic or round-off), singular,
  non-finite and failed cases as red crosses on the bottom axis, cases whose
  singular particles took the fallback policy with a black plus, and the round-off
  floor as a dashed grey line for series that come within 100x of it.
* ``rmse_time`` error against run time (work precision); the Pareto front as a black
  dashed staircase with ringed points.
* ``time_n``    run time against particle count, log-log, with the min-max spread of
  the repeats as error bars and a grey O(N) reference.

Figure entries
--------------
A ``figures`` entry is a kind name or a table::

    figures = ["rmse_dx", {kind = "rmse_time"},
               {kind = "rmse_dx", y = "rmse_interior", title = "Interior only"}]

Keys: ``kind`` (required), ``y`` (the column on the y axis: an error column for
rmse_dx and rmse_time, default "rmse"; a time column for time_n, default "time_s"),
``title`` (replaces the scene title) and ``name`` (the file name part; default the
kind, or ``<kind>_<y>`` when y is not the default).  :func:`validate_figure` checks an
entry and returns it normalised with every key filled in.

Colours and markers come from a fixed map of method names (:data:`METHOD_STYLES`), so
a method looks the same in every figure; red is kept for failures.
"""
from __future__ import annotations

import json
import math
import re
import zlib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from .analysis import BROKEN_STATUSES, ERROR_COLUMNS, SERIES_KEYS, write_slopes  # noqa: E402
from .errors import ConfigError, UserError  # noqa: E402
from .util import did_you_mean  # noqa: E402

__all__ = ["FIGURES", "METHOD_STYLES", "FORMATS", "method_style", "validate_figure",
           "validate_figures", "figure_path", "plot_results"]

FORMATS = ("png", "pdf", "svg")
TIME_COLUMNS = ("time_s", "time_min_s", "time_max_s")

#: method -> (colour, marker); red is reserved for singular and failed cases.
METHOD_STYLES = {
    "sph": ("#7f7f7f", "v"),
    "sph_diff": ("#8c564b", "^"),
    "kgc": ("#1f77b4", "o"),
    "cgck": ("#ff7f0e", "s"),
    "rk1": ("#2ca02c", "D"),
    "rk2": ("#9467bd", "*"),
    "rk1_solve": ("#bcbd22", "d"),
    "rk2_solve": ("#e377c2", "P"),
    "rk0": ("#555555", "<"),
    "rk3": ("#17becf", "X"),
    "rk4": ("#1a3a8a", "h"),
    "rk5": ("#006d5b", "p"),
    "rk6": ("#b8860b", ">"),
}
_FALLBACK_COLOURS = ("#393b79", "#637939", "#8c6d31", "#7b4173", "#3182bd", "#31a354",
                     "#756bb1", "#636363")
_FALLBACK_MARKERS = ("o", "s", "D", "^", "v", "P", "X", "h")
_LINESTYLES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 3)), (0, (8, 2)),
               (0, (3, 1, 1, 1)))
_FAIL_COLOUR = "#d62728"
_FLOOR_NEAR = 100.0  # draw a series' round-off floor when its error comes this close to it
_RC = {"axes.grid": True, "grid.alpha": 0.3, "grid.linewidth": 0.5,
       "svg.hashsalt": "sphconv", "svg.fonttype": "none", "legend.fontsize": 7.5, "axes.titlesize": 10}


def method_style(method: str) -> tuple[str, str]:
    """(colour, marker) of a method; unknown names get a stable pick from a fallback palette."""
    if method in METHOD_STYLES:
        return METHOD_STYLES[method]
    k = zlib.crc32(str(method).encode())
    return _FALLBACK_COLOURS[k % len(_FALLBACK_COLOURS)], _FALLBACK_MARKERS[k % 7]


# ------------------------------------------------------------------ registry

FIGURES: dict = {}
_Y = {}  # kind -> (default y, allowed y)


def _figure(name, y_default, y_allowed):
    def register(fn):
        FIGURES[name] = fn
        _Y[name] = (y_default, tuple(y_allowed))
        return fn
    return register


_FIGURE_KEYS = ("kind", "y", "title", "name")


def validate_figure(entry, key: str) -> dict:
    """Check one ``figures`` entry; return ``{kind, y, title, name}`` with defaults filled.

    Raises ConfigError(message, key=...) naming the key for an unknown kind or key or
    a value of the wrong type.  Idempotent: a normalised entry validates to itself.
    """
    if isinstance(entry, str):
        entry = {"kind": entry}
    if not isinstance(entry, dict):
        raise ConfigError(f"expected a figure kind or a table like {{kind = \"rmse_dx\"}}; "
                          f"got {entry!r}", key=key)
    for k in entry:
        if k not in _FIGURE_KEYS:
            raise ConfigError(f"unknown figure key {k!r}{did_you_mean(k, _FIGURE_KEYS)}; "
                              f"allowed: {', '.join(_FIGURE_KEYS)}", key=f"{key}.{k}")
    kind = entry.get("kind")
    if kind is None:
        raise ConfigError(f"a figure table needs kind = one of {', '.join(FIGURES)}", key=key)
    if kind not in FIGURES:
        raise ConfigError(f"unknown figure kind {kind!r}{did_you_mean(kind, FIGURES)}; "
                          f"allowed: {', '.join(FIGURES)}", key=f"{key}.kind")
    y_default, y_allowed = _Y[kind]
    y = entry.get("y", y_default)
    if y not in y_allowed:
        raise ConfigError(f"y = {y!r} is not a column figure {kind!r} can draw"
                          f"{did_you_mean(y, y_allowed)}; allowed: {', '.join(y_allowed)}",
                          key=f"{key}.y")
    title = entry.get("title")
    if title is not None and not isinstance(title, str):
        raise ConfigError(f"title must be a string; got {title!r}", key=f"{key}.title")
    name = entry.get("name") or (kind if y == y_default else f"{kind}_{y}")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise ConfigError(f"name must be letters, digits, '_', '.' or '-' (it names the file); "
                          f"got {name!r}", key=f"{key}.name")
    return {"kind": kind, "y": y, "title": title, "name": name}


def validate_figures(entries, key: str) -> list[dict]:
    """Validate a whole ``figures`` list; two entries may not write the same file."""
    if not isinstance(entries, (list, tuple)):
        raise ConfigError(f"expected a list of figures; got {entries!r}", key=key)
    out, seen = [], {}
    for j, e in enumerate(entries):
        spec = validate_figure(e, f"{key}[{j}]")
        if spec["name"] in seen:
            raise ConfigError(f"figure name {spec['name']!r} is already used by {key}"
                              f"[{seen[spec['name']]}]; give one of them name = \"...\"",
                              key=f"{key}[{j}]")
        seen[spec["name"]] = j
        out.append(spec)
    return out


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name))


def figure_path(results_dir, scene: str, name: str, fmt: str = "png") -> Path:
    """Where the figure ``name`` of ``scene`` goes: <results_dir>/figures/<scene>_<name>.<fmt>."""
    return Path(results_dir) / "figures" / f"{_safe(scene)}_{name}.{fmt}"


# ------------------------------------------------------------------ shared drawing


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return f"{float(v):g}"
    return str(v)


class _Styler:
    """Labels and styles of the series of one scene (same in all its figures)."""

    def __init__(self, points: pd.DataFrame):
        keys = [k for k in SERIES_KEYS if k in points.columns and k not in ("scene", "method")]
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
        return tuple((k, _fmt(row[k])) for k in self.varying)

    def label(self, row) -> str:
        parts = [str(row.get("method", ""))]
        for k, v in self._variant(row):
            parts.append(f"\u03b7={v}" if k == "eta" else f"{k}={v}")
        return ", ".join(parts)

    def style(self, row) -> dict:
        colour, marker = method_style(str(row.get("method", "")))
        return {"color": colour, "marker": marker, "linestyle": self._ls[self._variant(row)]}


def _sort_key(v):
    if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
        return (0, float(v), "")
    return (1, 0.0, str(v))


def _slope_text(s) -> str:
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


def _mark_broken(ax, x):
    """Red crosses on the bottom axis at the given x (data) positions."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x) & (x > 0)]
    if x.size:
        ax.plot(x, np.full(x.size, 0.03), linestyle="none", marker="x", color=_FAIL_COLOUR,
                markersize=7, markeredgewidth=1.6, transform=ax.get_xaxis_transform(),
                clip_on=False, zorder=5)


def _finish(ax, fig, handles, labels, extra):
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


def _title(ax, spec, scene, subtitle):
    title = spec.get("title") or scene.get("title") or scene.get("name", "")
    ax.set_title(f"{title}\n{subtitle}")


# ------------------------------------------------------------------ figure kinds


@_figure("rmse_dx", "rmse", ERROR_COLUMNS)
def _rmse_dx(fig, data, spec):
    ax = fig.add_subplot(111)
    ax.set_xscale("log")
    ax.set_yscale("log")
    pts, sl, styler = data["points"], data["slopes"], data["styler"]
    y = spec["y"]
    pts = pts[pts["column"] == y]
    sl = sl[sl["column"] == y].set_index("series_id") if not sl.empty else sl
    handles, labels, fitted, xs, ys = [], [], [], [], []
    floor_drawn = hollow_seen = broken_seen = fallback_seen = False
    for sid, g in styler.series(pts):
        g = g.sort_values("dx")
        row = g.iloc[0]
        st = styler.style(row)
        s = sl.loc[sid] if sid in getattr(sl, "index", []) else None
        ok = g[(g["mark"].isin(["used", "roundoff", "preasymptotic", "no_fit"]))
               & (g["value"] > 0)]
        ax.plot(ok["dx"], ok["value"], color=st["color"], linestyle=st["linestyle"],
                linewidth=1.2, marker="none")
        used = ok[ok["mark"] == "used"]
        out = ok[ok["mark"] != "used"]
        ax.plot(used["dx"], used["value"], linestyle="none", marker=st["marker"],
                color=st["color"], markersize=5)
        ax.plot(out["dx"], out["value"], linestyle="none", marker=st["marker"],
                markerfacecolor="none", markeredgecolor=st["color"], markersize=5)
        hollow_seen |= not out.empty
        fb = ok[ok["status"] == "fallback"]
        ax.plot(fb["dx"], fb["value"], linestyle="none", marker="+", color="black",
                markersize=8, markeredgewidth=1.0, zorder=4)
        fallback_seen |= not fb.empty
        broken = g[g["mark"].isin(BROKEN_STATUSES)]
        _mark_broken(ax, broken["dx"])
        broken_seen |= not broken.empty
        xs += list(used["dx"])
        ys += list(used["value"])
        with np.errstate(divide="ignore", invalid="ignore"):
            near = (ok["value"] / ok["roundoff_floor"]).min() if not ok.empty else math.inf
        if math.isfinite(near) and near < _FLOOR_NEAR:
            ax.plot(g["dx"], g["roundoff_floor"], color="0.55", linestyle="--", linewidth=0.8,
                    label=None, zorder=0)
            floor_drawn = True
        handle = Line2D([], [], color=st["color"], linestyle=st["linestyle"],
                        marker=st["marker"], markersize=5)
        handles.append(handle)
        labels.append(f"{styler.label(row)}: {_slope_text(s)}")
        if s is not None:
            fitted.append(float(s["slope"]))
    _triangle(ax, fitted, xs, ys)
    extra = []
    if hollow_seen:
        extra.append((Line2D([], [], linestyle="none", marker="o", markerfacecolor="none",
                             markeredgecolor="0.3"), "hollow: outside fit window"))
    if broken_seen:
        extra.append((Line2D([], [], linestyle="none", marker="x", color=_FAIL_COLOUR,
                             markeredgewidth=1.6), "singular / non-finite / failed"))
    if fallback_seen:
        extra.append((Line2D([], [], linestyle="none", marker="+", color="black",
                             markersize=8), "singular particles given the fallback (counted)"))
    if floor_drawn:
        extra.append((Line2D([], [], color="0.55", linestyle="--", linewidth=0.8),
                      "round-off floor"))
    ax.set_xlabel("dx")
    ax.set_ylabel(y)
    _title(ax, spec, data["scene"], f"{y} against dx; p = fitted slope [95% interval]")
    _finish(ax, fig, handles, labels, extra)


@_figure("rmse_time", "rmse", ERROR_COLUMNS)
def _rmse_time(fig, data, spec):
    ax = fig.add_subplot(111)
    ax.set_xscale("log")
    ax.set_yscale("log")
    pts, styler = data["points"], data["styler"]
    y = spec["y"]
    pts = pts[pts["column"] == y]
    handles, labels = [], []
    broken_seen = False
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
        handles.append(Line2D([], [], color=st["color"], linestyle=st["linestyle"],
                              marker=st["marker"], markersize=5))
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
        extra.append((Line2D([], [], linestyle="none", marker="x", color=_FAIL_COLOUR,
                             markeredgewidth=1.6), "singular / non-finite / failed"))
    ax.set_xlabel("time of one gradient evaluation [s] (median of repeats)")
    ax.set_ylabel(y)
    _title(ax, spec, data["scene"], f"work precision: {y} against run time")
    _finish(ax, fig, handles, labels, extra)


@_figure("time_n", "time_s", TIME_COLUMNS)
def _time_n(fig, data, spec):
    ax = fig.add_subplot(111)
    ax.set_xscale("log")
    ax.set_yscale("log")
    pts, styler = data["points"], data["styler"]
    y = spec["y"]
    # timings do not depend on the error column: take one column's copy of the points
    pts = pts[pts["column"] == pts["column"].iloc[0]] if not pts.empty else pts
    handles, labels = [], []
    broken_seen = False
    ns, ts = [], []
    for sid, g in styler.series(pts):
        g = g.sort_values("n_particles")
        g = g[np.isfinite(g[y]) & (g[y] > 0) & np.isfinite(g["n_particles"])]
        row = g.iloc[0] if not g.empty else None
        if row is None:
            continue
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
                    color=_FAIL_COLOUR, markersize=7, markeredgewidth=1.6, zorder=5)
            broken_seen = True
        ns += list(g["n_particles"])
        ts += list(g[y])
        handles.append(Line2D([], [], color=st["color"], linestyle=st["linestyle"],
                              marker=st["marker"], markersize=5))
        labels.append(styler.label(row))
    extra = []
    if len(ns) >= 2:
        n = np.asarray(ns, dtype=float)
        t = np.asarray(ts, dtype=float)
        n0, t0 = n.max(), float(np.median(t[n == n.max()]))
        nn = np.array([n.min(), n.max()])
        ax.plot(nn, t0 * nn / n0, color="0.55", linestyle="--", linewidth=0.8, zorder=0)
        extra.append((Line2D([], [], color="0.55", linestyle="--", linewidth=0.8),
                      "O(N) reference"))
    if broken_seen:
        extra.append((Line2D([], [], linestyle="none", marker="x", color=_FAIL_COLOUR,
                             markeredgewidth=1.6), "singular / non-finite / failed"))
    ax.set_xlabel("number of particles N")
    ax.set_ylabel(f"{y} [s]")
    _title(ax, spec, data["scene"], f"run time ({y}) against particle count")
    _finish(ax, fig, handles, labels, extra)


# ------------------------------------------------------------------ driver


def _read_table(root: Path, stem: str) -> pd.DataFrame:
    if (root / f"{stem}.parquet").exists():
        return pd.read_parquet(root / f"{stem}.parquet")
    return pd.read_csv(root / f"{stem}.csv")


def _tables_stale(root: Path) -> bool:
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


def plot_results(results_dir, formats=("png", "pdf"), scenes=None) -> list[Path]:
    """Draw every figure every scene of the run asks for; return the paths written.

    ``scenes`` (names) restricts the drawing to those scenes; an unknown name is a
    UserError.
    """
    root = Path(results_dir)
    if isinstance(formats, str):
        formats = (formats,)
    for fmt in formats:
        if fmt not in FORMATS:
            raise UserError(f"unknown figure format {fmt!r}{did_you_mean(fmt, FORMATS)}; "
                            f"allowed: {', '.join(FORMATS)}")
    if _tables_stale(root):
        write_slopes(root)
    points = _read_table(root, "points")
    slopes = _read_table(root, "slopes")
    manifest = {}
    if (root / "manifest.json").exists():
        manifest = json.loads((root / "manifest.json").read_text())
    wanted = scenes
    scenes = list(manifest.get("scenes") or [])
    known = {s.get("name") for s in scenes}
    if "scene" in points.columns:
        scenes += [{"name": n} for n in points["scene"].drop_duplicates() if n not in known]
    if wanted is not None:
        names = [s.get("name") for s in scenes]
        for w in wanted:
            if w not in names:
                raise UserError(f"no scene {w!r} in {root}{did_you_mean(w, names)}; "
                                f"scenes: {', '.join(map(str, names))}")
        scenes = [s for s in scenes if s.get("name") in wanted]
    out_dir = root / "figures"
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    with matplotlib.rc_context(_RC):
        for i, scene in enumerate(scenes):
            name = scene.get("name")
            specs = _unique([validate_figure(f, f"scenes[{i}].figures[{j}]")
                             for j, f in enumerate(scene.get("figures") or ["rmse_dx"])])
            sp = points[points["scene"] == name] if "scene" in points.columns else points
            ss = slopes[slopes["scene"] == name] if "scene" in slopes.columns else slopes
            data = {"scene": scene, "points": sp, "slopes": ss,
                    "styler": _Styler(sp) if not sp.empty else None}
            for spec in specs:
                fig = Figure(figsize=(8.0, 4.8), layout="constrained")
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
                    fig.savefig(path, dpi=150, metadata=meta)
                    written.append(path)
    return written
