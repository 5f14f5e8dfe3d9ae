"""Parts the figures of sphconv.plots.draw share: the styles and labels of a scene's series
(:class:`_Styler`), legend entries, log axes, the slope text of a fit, and the drawing of
one error-against-dx series (:func:`_error_series`).

Apart from sphconv.plots.draw so that figure kinds drawn elsewhere (sphconv.plots.classes,
sphconv.plots.maps) use the same pieces without importing plots (which registers them).
The names keep their leading underscore: they are internal to the drawing modules.
"""
from __future__ import annotations

import math

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.colors import to_hex
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, NullFormatter

from sphconv.plots.figures import FAIL_COLOUR, METHOD_STYLES, method_style
from sphconv.analysis.series import key_text, reader_keys
from sphconv.statuses import BROKEN_STATUSES

_LINESTYLES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 3)), (0, (8, 2)),
               (0, (3, 1, 1, 1)))
_FLOOR_NEAR = 100.0  # draw a series' round-off floor when its error comes this close to it
#: The ordered palette of the series within a panel per method (eta from dark to light);
#: capped below viridis' pale yellow end, which is hard to see on white.
_VARIANT_CMAP, _VARIANT_TOP = "viridis", 0.86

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
        cmap = matplotlib.colormaps[_VARIANT_CMAP]
        self._vc = {v: to_hex(cmap(_VARIANT_TOP * i / max(len(variants) - 1, 1)))
                    for i, v in enumerate(variants)}
        self.n_series = len(first)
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
        return tuple((k, key_text(k, row[k])) for k in self.varying)

    def label(self, row, drop=None) -> str:
        """'kgc, η=1.3, layout=...': the method and the varying keys, but ``drop`` (the
        panel key: every series of a panel has the same value); the method when nothing
        else is left."""
        parts = [] if drop == "method" else [str(row.get("method", ""))]
        for k, v in self._variant(row):
            if k != drop:
                parts.append(f"\u03b7={v}" if k == "eta" else f"{k}={v}")
        return ", ".join(parts) or str(row.get("method", ""))

    def style(self, row, by_variant: bool = False) -> dict:
        """Colour, marker and line style of the series of ``row``: the method's colour and
        marker, a line style per variant (eta and the other keys); with ``by_variant``
        (a panel of one method) the colour is the variant's, from an ordered palette."""
        colour, marker = method_style(str(row.get("method", "")))
        variant = self._variant(row)
        if by_variant:
            colour = self._vc[variant]
        return {"color": colour, "marker": marker, "linestyle": self._ls[variant]}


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


def _title(spec, data) -> str:
    return spec.get("title") or data["scene"].get("title") or data["scene"].get("name", "")


def _finish(ax, spec, data, subtitle, handles, labels, extra):
    """Title, axis-side legend (series, then ``extra`` entries), and a note on empty axes;
    the figure grows to hold the legend (:func:`_fit_legend`); tidy log ticks."""
    ax.set_title(f"{_title(spec, data)}\n{subtitle}")
    handles = list(handles) + [h for h, _ in extra]
    labels = list(labels) + [lab for _, lab in extra]
    if handles:
        leg = ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                        frameon=False, borderaxespad=0.0, ncols=1 if len(handles) <= 45 else 2)
        _fit_legend(ax.figure, leg, 5.6, 1.2)
    if not ax.has_data():
        _no_data(ax)
    _tidy_log(ax)


def _no_data(ax):
    ax.text(0.5, 0.5, "no finite data", transform=ax.transAxes, ha="center", va="center",
            color="0.4")
    ax.set_ylim(1e-16, 1.0)


# ------------------------------------------------------------------ sizes and ticks


def _inches(fig, artist) -> tuple[float, float]:
    """(width, height) in inches of a drawn artist (a legend: its size does not depend
    on the figure's, so it can be measured before the figure is sized)."""
    if artist is None:
        return 0.0, 0.0
    if not hasattr(fig.canvas, "get_renderer"):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        FigureCanvasAgg(fig)
    bb = artist.get_window_extent(fig.canvas.get_renderer())
    return bb.width / fig.dpi, bb.height / fig.dpi


def _fit_legend(fig, legend, room_w: float, room_h: float):
    """Grow the figure (never shrink it) so that a legend beside the axes leaves them at
    least ``room_w`` inches of width beside it and is at most ``room_h`` inches shorter
    than the figure: a long legend makes a taller figure, not squashed axes."""
    w, h = _inches(fig, legend)
    fw, fh = fig.get_size_inches()
    fig.set_size_inches(max(fw, w + room_w), max(fh, h + room_h))


def _minor_labels(subs):
    """A formatter labelling the minor log ticks at the mantissas ``subs`` only."""
    def label(x, pos=None) -> str:
        if not (x > 0 and math.isfinite(x)):
            return ""
        e = math.floor(math.log10(x) + 1e-9)
        m = x / 10.0 ** e
        if abs(m - round(m)) > 1e-6 * m or round(m) not in subs:
            return ""
        return f"$\\mathdefault{{{round(m)}\\times10^{{{e}}}}}$"
    return FuncFormatter(label)


def _tidy_log(ax):
    """Minor tick labels of a log axis only when fewer than two decades (powers of ten)
    are in view: at mantissas 2 and 5 (2, 3 and 5 when the view spans under 0.8 of a
    decade); otherwise none (matplotlib's own overlapped in narrow panels)."""
    for axis, lim in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
        lo, hi = sorted(lim)
        if axis.get_scale() != "log" or not (lo > 0 and math.isfinite(hi)):
            continue
        decades = math.floor(math.log10(hi) + 1e-9) - math.ceil(math.log10(lo) - 1e-9) + 1
        subs = (2, 5) if math.log10(hi / lo) >= 0.8 else (2, 3, 5)
        axis.set_minor_formatter(NullFormatter() if decades >= 2 else _minor_labels(subs))


# ------------------------------------------------------------------ panels

_PANEL_W, _PANEL_H = 3.4, 2.5  # inches of one panel's axes, about


def _panel_groups(points: pd.DataFrame, key: str) -> list[tuple]:
    """[(title, rows)] per value of the panel key, methods in METHOD_STYLES order, other
    values sorted; [(None, points)] when the key is "none"/"class" or does not vary."""
    if key in ("none", "class") or key not in points.columns or \
            points[key].nunique(dropna=False) < 2:
        return [(None, points)]
    order = list(METHOD_STYLES)
    groups = list(points.groupby(key, dropna=False, sort=False))
    if key == "method":
        groups.sort(key=lambda kv: (order.index(kv[0]) if kv[0] in order else len(order),
                                    str(kv[0])))
        return [(str(v), g) for v, g in groups]
    groups.sort(key=lambda kv: _sort_key(kv[0]))
    name = "\u03b7" if key == "eta" else key
    return [(f"{name}={key_text(key, v)}", g) for v, g in groups]


def _panel_key(spec, points, styler) -> str:
    """The panels of a figure on this scene (sphconv.plots.figures.default_panels)."""
    from sphconv.plots.figures import default_panels

    varying = list(styler.varying)
    if "method" in points.columns and points["method"].nunique(dropna=False) > 1:
        varying.append("method")
    return default_panels(spec, styler.n_series, varying)


def _panel_grid(fig, n: int) -> tuple[list, int]:
    """n log-log axes sharing both axes, 2 or 3 a row, each with its x tick labels; the
    axes and the number of columns."""
    ncols = 2 if n == 4 else min(n, 3)
    nrows = -(-n // ncols)
    axes = fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_axis_off()
    for ax in axes[:n]:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.tick_params(which="both", labelbottom=True)
    return list(axes[:n]), ncols


def _panel_legend(ax, handles, labels):
    """A panel's own legend, under its x label, in 1 to 3 columns by label length."""
    if not handles:
        return None
    longest = max(len(lab) for lab in labels)
    ncols = min(len(handles), 3 if longest <= 10 else 2 if longest <= 20 else 1)
    return ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0),
                     borderaxespad=5.5, frameon=False, ncols=ncols, handlelength=2.6,
                     columnspacing=1.2)


def _finish_panels(fig, axes, ncols, legends, extra, text):
    """Labels, the shared legend at the bottom, the figure's size, tidy log ticks.

    ``text`` holds title, subtitle, xlabel and ylabel; ``extra`` the (handle, label)
    entries every panel shares; ``legends`` the panels' own (or None).  The figure is
    sized from the measured legends: each row of panels gets the height of its tallest
    legend on top of the panel's, each column the width of the widest."""
    fig.suptitle(f"{text['title']}\n{text['subtitle']}", fontsize=10)
    for i, ax in enumerate(axes):
        ax.set_xlabel(text["xlabel"])
        if i % ncols == 0:
            ax.set_ylabel(text["ylabel"])
        if not ax.has_data():
            ax.text(0.5, 0.5, "no finite data", transform=ax.transAxes, ha="center",
                    va="center", color="0.4")
    shared = fig.legend([h for h, _ in extra], [lab for _, lab in extra],
                        loc="outside lower center", ncols=min(3, len(extra)),
                        frameon=False) if extra else None
    sizes = [_inches(fig, leg) for leg in legends]
    nrows = -(-len(axes) // ncols)
    rows_h = sum(max(h for _, h in sizes[r * ncols:(r + 1) * ncols]) for r in range(nrows))
    width = max([_PANEL_W + 0.3] + [w + 0.3 for w, _ in sizes])
    fig.set_size_inches(ncols * width + 0.7, nrows * (_PANEL_H + 0.9) + rows_h + 0.7
                        + _inches(fig, shared)[1])
    for ax in axes:
        _tidy_log(ax)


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
    ms = st.get("markersize", 5)
    ax.plot(ok["dx"], ok["value"], color=st["color"], linestyle=st["linestyle"],
            linewidth=st.get("linewidth", 1.2), marker="none", zorder=st.get("zorder", 2),
            alpha=st.get("alpha"))
    used = ok[ok["mark"] == "used"]
    out = ok[ok["mark"] != "used"]
    ax.plot(used["dx"], used["value"], linestyle="none", marker=st["marker"],
            color=st["color"], markersize=ms)
    ax.plot(out["dx"], out["value"], linestyle="none", marker=st["marker"],
            markerfacecolor="none", markeredgecolor=st["color"], markersize=ms)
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
