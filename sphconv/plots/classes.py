"""The ``rmse_classes`` figure: rmse_dx per error class, so the reader sees that the
boundary sets the slope.

The classes are the error columns of :data:`CLASS_COLUMNS` (every particle, interior,
face, edge_corner); a class whose column is missing or has no positive value in the
scene is left out.  Two designs, by the entry's ``panels`` (sphconv.plots.figures, "Panels";
default: per method when the scene has several methods, else per class):

* per method (or another series key): one log-log panel per value, sharing both axes.
  In a panel each series (an eta, say) has one colour, from the ordered palette of
  sphconv.plots.parts (the same eta has the same colour in every panel), and one line per
  class, told apart by line style and marker: the RMSE over all particles thick and
  solid, interior dotted, face dashed, edge/corner dash-dot.  So the thick line is seen
  to run inside the face and edge/corner bundle, with its slope, and apart from the
  interior.  Under each panel its legend gives each series' fitted slope per class; the
  line styles of the classes and the shared marks are one legend at the bottom.
* per class (``panels = "class"``): one panel per class, every series in each as rmse_dx
  draws it (colour and marker per method, line style per eta), and, faint, the same
  series' RMSE over all particles; one legend beside the panels names each series once
  with its slope in every class.

Both mark points as rmse_dx does (``sphconv.plots.parts._error_series``: filled markers
inside the fit window, hollow outside, broken cases as red crosses, the round-off floor).
"""
from __future__ import annotations

from matplotlib.lines import Line2D

from sphconv.plots.figures import FAIL_COLOUR
from sphconv.plots.parts import (_error_series, _finish_panels, _fit_legend, _panel_grid,
                         _panel_groups, _panel_key, _panel_legend, _series_handle,
                         _slope_text, _tidy_log, _title, _triangle)

__all__ = ["CLASS_COLUMNS", "draw_rmse_classes"]

#: error column -> its short name in the legend and the panel title
CLASS_COLUMNS = {"rmse": "all", "rmse_interior": "interior", "rmse_face": "face",
                 "rmse_edge_corner": "edge/corner"}
#: error column -> (line style, line width, marker, marker size, z order) in a key panel
#: (the thick line of all particles lies under the others, half transparent)
_CLASS_STYLE = {"rmse": ("-", 3.2, "o", 4.5, 1), "rmse_interior": (":", 1.2, "v", 3.5, 2),
                "rmse_face": ("--", 1.2, "s", 3.2, 2),
                "rmse_edge_corner": ("-.", 1.2, "^", 3.5, 2)}
_CLASS_LEGEND = {"rmse": "all particles (thick)", "rmse_interior": "interior particles",
                 "rmse_face": "face particles", "rmse_edge_corner": "edge/corner particles"}


def _short_slope(s) -> str:
    """The slope text without its interval: 'p=2.00', 'exact (round-off)', 'no slope (why)'."""
    text = _slope_text(s)
    return text.split(" [")[0] if text.startswith("p=") else text


def _classes(pts):
    """The class columns with some positive value in the scene's points, in table order."""
    return [c for c in CLASS_COLUMNS
            if ((pts["column"] == c) & (pts["value"] > 0)).any()] or ["rmse"]


def _slope_of(sl, col, sid):
    s_col = sl[sl["column"] == col].set_index("series_id") if not sl.empty else sl
    return s_col.loc[sid] if sid in getattr(s_col, "index", []) else None


_EXTRA = {
    "faint": (Line2D([], [], color="0.3", alpha=0.3), "faint: the series over all particles"),
    "hollow": (Line2D([], [], linestyle="none", marker="o", markerfacecolor="none",
                      markeredgecolor="0.3"), "hollow: outside fit window"),
    "broken": (Line2D([], [], linestyle="none", marker="x", color=FAIL_COLOUR,
                      markeredgewidth=1.6), "singular / non-finite / failed"),
    "floor": (Line2D([], [], color="0.55", linestyle="--", linewidth=0.8), "round-off floor"),
}


# ------------------------------------------------------------------ one panel per class


def _class_panel(ax, col, pts, sl, styler, texts):
    """One class: every series, the faint all-particle reference, the slope triangle."""
    p = pts[pts["column"] == col]
    ref = pts[pts["column"] == "rmse"]
    fitted, xs, ys, extra = [], [], [], set()
    for sid, g in styler.series(p):
        g = g.sort_values("dx")
        st = styler.style(g.iloc[0])
        if col != "rmse":
            r = ref[(ref["series_id"] == sid) & (ref["value"] > 0)].sort_values("dx")
            ax.plot(r["dx"], r["value"], color=st["color"], linestyle=st["linestyle"],
                    linewidth=0.8, alpha=0.3, zorder=0)
            extra.add("faint")
        shown = _error_series(ax, g, st)
        extra |= {k for k in ("hollow", "broken", "floor") if shown[k]}
        xs += shown["xs"]
        ys += shown["ys"]
        s = _slope_of(sl, col, sid)
        texts.setdefault(sid, (st, styler.label(g.iloc[0]), {}))[2][col] = _short_slope(s)
        if s is not None:
            fitted.append(float(s["slope"]))
    _triangle(ax, fitted, xs, ys)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("dx")
    ax.set_title(f"{CLASS_COLUMNS[col]} ({col})")
    if not ax.has_data():
        ax.text(0.5, 0.5, "no finite data", transform=ax.transAxes, ha="center",
                va="center", color="0.4")
    return extra


def _by_class(fig, data, spec, cols):
    """One panel per class, the legend beside the last (module docstring)."""
    pts, sl, styler = data["points"], data["slopes"], data["styler"]
    fig.set_size_inches(3.3 * len(cols) + 3.6, 4.6)
    axes = fig.subplots(1, len(cols), sharex=True, sharey=True, squeeze=False)[0]
    texts, extra = {}, set()
    for ax, col in zip(axes, cols):
        extra |= _class_panel(ax, col, pts, sl, styler, texts)
    axes[0].set_ylabel("RMSE over the particles of the class")
    handles = [_series_handle(st) for st, _, _ in texts.values()]
    labels = [f"{lab}: " + ", ".join(f"{CLASS_COLUMNS[c]} {slopes[c]}" for c in cols
                                     if c in slopes)
              for _, lab, slopes in texts.values()]
    handles += [_EXTRA[k][0] for k in _EXTRA if k in extra]
    labels += [_EXTRA[k][1] for k in _EXTRA if k in extra]
    if handles:
        leg = axes[-1].legend(handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                              frameon=False, borderaxespad=0.0,
                              ncols=1 if len(handles) <= 45 else 2)
        _fit_legend(fig, leg, 3.0 * len(cols) + 1.0, 1.4)
    fig.suptitle(f"{_title(spec, data)}\nRMSE per class of particle against dx; "
                 f"p = fitted slope", fontsize=10)
    for ax in axes:
        _tidy_log(ax)


# ------------------------------------------------------------------ one panel per key


def _slopes_text(slopes: dict) -> str:
    """'all 1.47, interior exact, face 1.00', or the one text all classes share
    ('no slope (singular)', 'exact (round-off)')."""
    if len(set(slopes.values())) == 1 and len(slopes) > 1:
        return next(iter(slopes.values()))
    return ", ".join(f"{CLASS_COLUMNS[c]} {t.removeprefix('p=')}".replace(" (round-off)", "")
                     for c, t in slopes.items())


def _key_panel(ax, pts, sl, styler, cols, style, label):
    """Every series of one panel, a line per class; (handles, labels, extra keys)."""
    handles, labels, extra, fitted, xs, ys = [], [], set(), [], [], []
    for sid, g in styler.series(pts[pts["column"] == "rmse"]):
        row = g.iloc[0]
        st = style(row)
        slopes = {}
        for col in cols:
            gc = pts[(pts["series_id"] == sid) & (pts["column"] == col)].sort_values("dx")
            if gc.empty:
                continue
            ls, lw, marker, ms, z = _CLASS_STYLE[col]
            shown = _error_series(ax, gc, {**st, "linestyle": ls, "linewidth": lw,
                                           "marker": marker, "markersize": ms, "zorder": z,
                                           "alpha": 0.5 if col == "rmse" else None})
            extra |= {k for k in ("hollow", "broken", "floor") if shown[k]}
            s = _slope_of(sl, col, sid)
            slopes[col] = _short_slope(s)
            if col == "rmse":
                xs += shown["xs"]
                ys += shown["ys"]
                fitted += [float(s["slope"])] if s is not None else []
        handles.append(Line2D([], [], color=st["color"], linewidth=3.2, alpha=0.5))
        labels.append(f"{label(row)}: {_slopes_text(slopes)}")
    _triangle(ax, fitted, xs, ys)
    return handles, labels, extra


def _by_key(fig, data, spec, cols, key, groups):
    """One panel per value of ``key``, the classes as line styles (module docstring)."""
    sl, styler = data["slopes"], data["styler"]
    by_variant = all(g["method"].nunique(dropna=False) <= 1 for _, g in groups) \
        if "method" in data["points"].columns else True
    axes, ncols = _panel_grid(fig, len(groups))
    legends, extra = [], set()
    for ax, (title, g) in zip(axes, groups):
        h, lab, e = _key_panel(ax, g, sl, styler, cols,
                               lambda row: styler.style(row, by_variant),
                               lambda row: styler.label(row, drop=key))
        ax.set_title(title or "", fontsize=9)
        legends.append(_panel_legend(ax, h, lab))
        extra |= e
    shared = [(Line2D([], [], color="0.2", linestyle=_CLASS_STYLE[c][0],
                      linewidth=_CLASS_STYLE[c][1], marker=_CLASS_STYLE[c][2],
                      markersize=_CLASS_STYLE[c][3]), _CLASS_LEGEND[c]) for c in cols]
    shared += [_EXTRA[k] for k in _EXTRA if k in extra]
    shared.append((Line2D([], [], linestyle="none"),
                   "slopes p per class; exact: at the round-off floor"))
    per = f"one panel per {key}" if len(groups) > 1 else "the classes as line styles"
    _finish_panels(fig, axes, ncols, legends, shared, {
        "title": _title(spec, data), "xlabel": "dx",
        "ylabel": "RMSE over the particles of the class",
        "subtitle": f"RMSE per class of particle against dx, {per}; "
                    f"p = fitted slope per class"})


def draw_rmse_classes(fig, data, spec):
    """The rmse_classes figure of one scene (see the module docstring)."""
    pts, styler = data["points"], data["styler"]
    cols = _classes(pts)
    key = _panel_key(spec, pts, styler)
    if key == "class":
        _by_class(fig, data, spec, cols)
    else:
        _by_key(fig, data, spec, cols, key, _panel_groups(pts, key))
