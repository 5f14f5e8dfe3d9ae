"""The figure vocabulary: which figures exist, what they may draw, where they go, and
the colour and marker of each method.

This module does not import matplotlib, so that reading a study (sphconv.config validates
each scene's ``figures`` list here) never loads it; the drawing lives in sphconv.plots.draw,
which registers one function per name of :data:`FIGURE_KINDS` (and checks that the
two registries agree).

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

Panels
------
``rmse_dx``, ``rmse_time`` and ``rmse_classes`` (:data:`PANEL_KINDS`) take ``panels``:
a series key (:data:`PANEL_KEYS`: ``"method"``, ``"eta"``, ``"layout"``, ...) to draw one
log-log panel per value of that key, the panels sharing both axes, the other keys as
the series within each panel; ``"none"`` for a single panel; and, for rmse_classes only,
``"class"`` for one panel per error class.  A given ``panels`` adds ``_by_<key>`` to the
default name::

    {kind = "rmse_dx", panels = "eta"}          # file <scene>_rmse_dx_by_eta.png

Default (``panels`` omitted, normalised to None; resolved per scene by
:func:`default_panels`): rmse_dx and rmse_time draw one panel unless the scene has more
than :data:`AUTO_PANEL_SERIES` (16) series, and then one panel per method; a scene of
one method gets one panel per value of its first other varying key (layout, kernel, ...,
in :data:`PANEL_KEYS` order) but eta, and a single panel when only eta varies (a panel
per eta would hold one series).  So a 1D paper figure (at most 16 series) keeps its
single panel.  A single panel's legend stays beside it and the figure grows to hold it.
rmse_classes draws one panel per method when the scene has several methods,
else one panel per class.

Within a panel per method, the colour (and line style) of a series is its eta, or more
generally its values of the other varying keys, from one ordered palette (the same eta
has the same colour in every panel and every figure of the scene); otherwise the colour
and marker are the method's, as in a single panel.  Each panel has its own legend under
it (its series, with the fitted slopes); what every panel shares (hollow markers, red
crosses, the round-off floor, the Pareto front, the line styles of the classes) is one
legend at the bottom of the figure.  The Pareto front of rmse_time is the scene's front
over all its series, drawn in every panel.  rmse_classes per method draws in each panel,
for each series, one line per error class, in the series' colour: the RMSE over all
particles thick and solid, interior dotted, face dashed, edge/corner dash-dot; the thick
line lies in the bundle of the class that sets it (face, edge/corner), visibly apart from
the interior, and the legend lists each series' slope per class.  With ``panels =
"class"`` it is one panel per class, every series in each (sphconv.plots.classes).

Maps
----
``error_map`` and ``cond_map`` (:data:`MAP_KINDS`) draw the particles of one case per
panel from the per-particle files ``particles/<case_id>.parquet``; they alone take the
keys ``dx``, ``eta`` (positive numbers) and ``function`` (a label such as
``power(p=2)`` or a registry name such as ``power``), each optional, and their default
name is ``<kind>``, plus ``_dx<dx>`` and ``_eta<eta>`` when those are given::

    {kind = "error_map", dx = 0.025, eta = 1.5}

:func:`map_rows` picks the cases of a scene a map draws and :func:`map_cases` marks the
cases whose per-particle files the runner must write.  Defaults when a key is omitted
(deterministic, whatever the row order): the function, the first label in sorted
order; dx, the finest dx of the scene whose cases all have at most
:data:`MAP_MAX_PARTICLES` particles (the coarsest dx when none has); eta, for each
panel its smallest eta >= :data:`MAP_ETA` (1.3), or its largest when all are smaller.
A panel is a method, or a method and the values of the other series keys that vary in
the scene (layout, kernel, ...); of several seeds the smallest is drawn.  A 1D scene's
map draws the value against x, one panel per method (sphconv.plots.maps).
"""
from __future__ import annotations

import re
import zlib
from pathlib import Path

from sphconv.errors import UserError
from sphconv.results.schema import ERROR_COLUMNS, SERIES_KEYS
from sphconv.analysis.series import reader_keys
from sphconv.util import did_you_mean, fmt_value
from sphconv.values import check_keys, choice, fail, number

__all__ = ["normalise_scene_figures", "FIGURE_KINDS", "FIGURE_KEYS", "MAP_KINDS", "MAP_KEYS",
           "MAP_MAX_PARTICLES",
           "MAP_ETA", "FORMATS", "TIME_COLUMNS", "METHOD_STYLES", "FAIL_COLOUR",
           "method_style", "validate_figure", "validate_figures", "figure_path",
           "map_rows", "map_cases", "near", "PANEL_KINDS", "PANEL_KEYS", "AUTO_PANEL_SERIES",
           "default_panels"]

#: File formats sphconv.plots.draw can write.
FORMATS = ("png", "pdf", "svg")
TIME_COLUMNS = ("time_s", "time_min_s", "time_max_s")

#: figure kind -> (default y column, the y columns it can draw)
FIGURE_KINDS = {
    "rmse_dx": ("rmse", ERROR_COLUMNS),
    "rmse_time": ("rmse", ERROR_COLUMNS),
    "time_n": ("time_s", TIME_COLUMNS),
    "rmse_classes": ("rmse", ("rmse",)),
    "error_map": ("error", ("error",)),
    "cond_map": ("cond", ("cond",)),
}
#: The kinds drawn from per-particle files; only they take :data:`MAP_KEYS`.
MAP_KINDS = ("error_map", "cond_map")
MAP_KEYS = ("dx", "eta", "function")
#: The kinds that take ``panels`` (module docstring); its values: a key of PANEL_KEYS,
#: "none" (one panel), and for rmse_classes "class".
PANEL_KINDS = ("rmse_dx", "rmse_time", "rmse_classes")
PANEL_KEYS = reader_keys(drop=("scene",))
#: Without ``panels``, a scene with more series than this is drawn one panel per method.
AUTO_PANEL_SERIES = 16
FIGURE_KEYS = ("kind", "y", "title", "name", "panels", *MAP_KEYS)
#: A map's default dx is the finest whose cases have at most this many particles.
MAP_MAX_PARTICLES = 20_000
#: A map's default eta is the smallest >= this (the usual SPH choice), per panel.
MAP_ETA = 1.3
_NAME = re.compile(r"[A-Za-z0-9_.-]+")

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
    "rk1_ig": ("#98df8a", "4"),
    "rk2_ig": ("#c5b0d5", "3"),
}
_FALLBACK_COLOURS = ("#393b79", "#637939", "#8c6d31", "#7b4173", "#3182bd", "#31a354",
                     "#756bb1", "#636363")
_FALLBACK_MARKERS = ("o", "s", "D", "^", "v", "P", "X", "h")
#: The colour of singular, non-finite and failed cases; no method has it.
FAIL_COLOUR = "#d62728"


def method_style(method: str) -> tuple[str, str]:
    """The (colour, marker) of a method.

    Parameters
    ----------
    method : str
        A method name.

    Returns
    -------
    tuple of str
        From :data:`METHOD_STYLES`; a name not there gets a pick from a fallback
        palette by a hash of the name, the same in every run.
    """
    if method in METHOD_STYLES:
        return METHOD_STYLES[method]
    k = zlib.crc32(str(method).encode())
    return _FALLBACK_COLOURS[k % len(_FALLBACK_COLOURS)], _FALLBACK_MARKERS[k % 7]


def validate_figure(entry, key: str) -> dict:
    """Check one ``figures`` entry and return it normalised.

    Parameters
    ----------
    entry : str or dict
        A kind name, or a table with the keys of :data:`FIGURE_KEYS`.
    key : str
        Its key path, e.g. ``scenes[1].figures[2]``.

    Returns
    -------
    dict
        ``{kind, y, title, name}`` with the defaults filled in, for a kind of
        :data:`PANEL_KINDS` also ``panels``, and for a map (:data:`MAP_KINDS`) also
        ``dx``, ``eta``, ``function`` (None when omitted).
        Idempotent: a normalised entry validates to itself.

    Raises
    ------
    ConfigError
        Naming the key (without a file) for an unknown kind or key, a y column the
        kind cannot draw, a value of the wrong type, a map key on a kind that is
        not a map, or a ``panels`` that is not a series key (or on another kind).
    """
    if isinstance(entry, str):
        entry = {"kind": entry}
    check_keys(entry, key, FIGURE_KEYS, what="figure key",
               expected='a figure kind or a table like {kind = "rmse_dx"}')
    kind = entry.get("kind")
    if kind is None:
        fail(key, f"a figure table needs kind = one of {', '.join(FIGURE_KINDS)}")
    choice(kind, f"{key}.kind", FIGURE_KINDS, "figure kind")
    y_default, y_allowed = FIGURE_KINDS[kind]
    y = entry.get("y", y_default)
    if y not in y_allowed:
        fail(f"{key}.y", f"y = {y!r} is not a column figure {kind!r} can draw"
                         f"{did_you_mean(y, y_allowed)}; allowed: {', '.join(y_allowed)}")
    title = entry.get("title")
    if title is not None and not isinstance(title, str):
        fail(f"{key}.title", f"title must be a string; got {title!r}")
    at = {**_map_keys(entry, key, kind), **_panels_key(entry, key, kind)}
    name = entry.get("name") or (kind if y == y_default else f"{kind}_{y}") + "".join(
        f"_{k}{fmt_value(at[k])}" for k in ("dx", "eta") if at.get(k) is not None) + (
        f"_by_{at['panels']}" if at.get("panels") else "")
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        fail(f"{key}.name", f"name must be letters, digits, '_', '.' or '-' (it names the "
                            f"file); got {name!r}")
    return {"kind": kind, "y": y, "title": title, "name": name, **at}


def _panels_key(entry: dict, key: str, kind: str) -> dict:
    """``{"panels": ...}`` of an entry of PANEL_KINDS (None when omitted), {} otherwise."""
    value = entry.get("panels")
    if kind not in PANEL_KINDS:
        if value is not None:
            fail(f"{key}.panels", f"panels applies only to {', '.join(PANEL_KINDS)}, "
                                  f"not to figure {kind!r}")
        return {}
    if value is not None:
        allowed = ("none", *PANEL_KEYS, *(("class",) if kind == "rmse_classes" else ()))
        choice(value, f"{key}.panels", allowed, "panels key (a series key, or 'none')")
    return {"panels": value}


def default_panels(spec: dict, n_series: int, varying) -> str:
    """The panels of a figure on one scene, its own or the default (module docstring).

    Parameters
    ----------
    spec : dict
        A normalised entry of :data:`PANEL_KINDS`.
    n_series : int
        How many series the scene has.
    varying : collection of str
        The series keys with more than one value in the scene (method included).

    Returns
    -------
    str
        A key of :data:`PANEL_KEYS`, ``"class"``, or ``"none"`` (one panel).
    """
    if spec.get("panels"):
        return spec["panels"]
    if spec["kind"] == "rmse_classes":
        return "method" if "method" in varying else "class"
    if n_series <= AUTO_PANEL_SERIES:
        return "none"
    other = [k for k in PANEL_KEYS if k in varying and k not in ("method", "eta")]
    return "method" if "method" in varying else other[0] if other else "none"


def _map_keys(entry: dict, key: str, kind: str) -> dict:
    """The checked ``dx``, ``eta``, ``function`` of a map entry ({} for other kinds)."""
    if kind not in MAP_KINDS:
        for k in MAP_KEYS:
            if entry.get(k) is not None:
                fail(f"{key}.{k}", f"{k} applies only to the maps ({', '.join(MAP_KINDS)}), "
                                   f"not to figure {kind!r}")
        return {}
    out = {k: None for k in MAP_KEYS}
    for k in ("dx", "eta"):
        if entry.get(k) is not None:
            out[k] = number(entry[k], f"{key}.{k}", positive=True)
    func = entry.get("function")
    if func is not None and (not isinstance(func, str) or not func):
        fail(f"{key}.function", f"function must be a function label or name (a string); "
                                f"got {func!r}")
    out["function"] = func
    return out


def validate_figures(entries, key: str) -> list[dict]:
    """Validate a whole ``figures`` list.

    Parameters
    ----------
    entries : list
        The entries (see :func:`validate_figure`).
    key : str
        The key path of the list, e.g. ``scenes[1].figures``.

    Returns
    -------
    list of dict
        The normalised entries, in order.

    Raises
    ------
    ConfigError
        As :func:`validate_figure` (naming ``key[j]``), and when two entries would
        write the same file (the same ``name``).
    """
    if not isinstance(entries, (list, tuple)):
        fail(key, f"expected a list of figures; got {entries!r}")
    out, seen = [], {}
    for j, e in enumerate(entries):
        spec = validate_figure(e, f"{key}[{j}]")
        if spec["name"] in seen:
            fail(f"{key}[{j}]", f"figure name {spec['name']!r} is already used by {key}"
                                f"[{seen[spec['name']]}]; give one of them name = \"...\"")
        seen[spec["name"]] = j
        out.append(spec)
    return out


def figure_path(results_dir, scene: str, name: str, fmt: str = "png") -> Path:
    """Where a figure of a scene goes.

    Parameters
    ----------
    results_dir : str or path
        The run's folder.
    scene : str
        The scene name; characters other than letters, digits, '_', '.' and '-'
        become '_'.
    name : str
        The figure's ``name`` (see :func:`validate_figure`).
    fmt : str, optional
        The file format, one of :data:`FORMATS`.

    Returns
    -------
    Path
        ``<results_dir>/figures/<scene>_<name>.<fmt>``.
    """
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(scene))
    return Path(results_dir) / "figures" / f"{safe}_{name}.{fmt}"


# ------------------------------------------------------------------ the cases of a map


def near(values, v: float):
    """Which of ``values`` equal ``v`` to 1e-9 relative (a dx or eta read back from a table)."""
    return abs(values - v) <= 1e-9 * abs(v)


def _map_function(spec: dict, table, where: str):
    """The function label a map draws (see the module docstring), or a UserError."""
    labels = sorted({str(s) for s in table["function"]}) if "function" in table else []
    want = spec.get("function")
    if want is None:
        return labels[0] if labels else None
    if want in labels:
        return want
    if "function_name" in table:
        named = sorted({str(lab) for lab, n in zip(table["function"], table["function_name"])
                        if n == want})
        if len(named) == 1:
            return named[0]
        if named:
            raise UserError(f"{where}: function = {want!r} names {len(named)} functions of "
                            f"the scene ({', '.join(named)}); give one label")
    raise UserError(f"{where}: function = {want!r} is not a function of the scene"
                    f"{did_you_mean(want, labels)}; its functions: {', '.join(labels)}")


def _map_dx(spec: dict, table, where: str) -> float:
    """The dx a map draws (see the module docstring), or a UserError."""
    import numpy as np

    dx = table["dx"].to_numpy(dtype=float)
    levels = sorted(set(dx.tolist()), reverse=True)  # coarse to fine
    if spec.get("dx") is not None:
        hit = [d for d in levels if near(d, spec["dx"])]
        if not hit:
            raise UserError(f"{where}: dx = {fmt_value(spec['dx'])} is not a dx of the scene; "
                            f"its dx: {', '.join(fmt_value(d) for d in levels)}")
        return hit[0]
    n = (table["n_particles"].to_numpy(dtype=float) if "n_particles" in table
         else np.zeros(dx.size))
    small = [d for d in levels if n[dx == d].max() <= MAP_MAX_PARTICLES]
    return small[-1] if small else levels[0]


def map_rows(spec: dict, table, where: str = "map"):
    """The rows of a scene's cases that one map draws, one per panel, in panel order.

    Parameters
    ----------
    spec : dict
        A normalised map entry (:func:`validate_figure`, kind in :data:`MAP_KINDS`).
    table : pandas.DataFrame
        The scene's cases, with the case columns (method, eta, dx, function, ...) and
        n_particles; any index (it is kept).
    where : str, optional
        What the errors name, e.g. ``scene 'corner', figure 'error_map'``.

    Returns
    -------
    pandas.DataFrame
        A subset of ``table``'s rows: at the map's function and dx (module docstring),
        per panel (method and the other varying series keys but eta) the chosen eta and
        the smallest seed; sorted by method as in :data:`METHOD_STYLES`, then by those
        keys.  Empty for an empty table.

    Raises
    ------
    UserError
        Naming ``where``, when the entry's function or dx is not the scene's, or no
        panel has its eta.
    """
    if table.empty:
        return table
    func = _map_function(spec, table, where)
    t = table if func is None else table[table["function"].astype(str) == func]
    dx = _map_dx(spec, t, where)
    t = t[near(t["dx"].to_numpy(dtype=float), dx)]
    keys = [k for k in SERIES_KEYS if k in t and k not in ("scene", "function", "eta")]
    picked = []
    for _, g in (t.groupby(keys, dropna=False, sort=False) if keys else [(None, t)]):
        etas = sorted(set(g["eta"].astype(float))) if "eta" in g else []
        if spec.get("eta") is not None:
            eta = next((e for e in etas if near(e, spec["eta"])), None)
            if eta is None:
                continue
        elif etas:
            eta = next((e for e in etas if e >= MAP_ETA), etas[-1])
        g = g[near(g["eta"].astype(float), eta)] if etas else g
        picked.append(g.sort_values("seed").index[0] if "seed" in g else g.index[0])
    if not picked:
        have = sorted(set(t["eta"].astype(float)))
        raise UserError(f"{where}: eta = {fmt_value(spec['eta'])} is not an eta of the scene "
                        f"at dx = {fmt_value(dx)}; its eta: {', '.join(map(fmt_value, have))}")
    rows = table.loc[picked]
    order = list(METHOD_STYLES)
    rank = [(order.index(m) if m in order else len(order), str(m),
             [fmt_value(r[k], 12) for k in keys if k != "method"])
            for m, (_, r) in zip(rows["method"] if "method" in rows else [""] * len(rows),
                                 rows.iterrows())]
    return rows.iloc[sorted(range(len(rows)), key=lambda i: rank[i])]


def map_cases(figures, table):
    """Which cases of a scene the scene's maps draw: their per-particle files are needed.

    Parameters
    ----------
    figures : iterable of dict or str
        The scene's figure entries, normalised (:func:`validate_figures`, at the
        study's load); entries that are not maps are ignored.
    table : pandas.DataFrame
        The scene's cases (see :func:`map_rows`).

    Returns
    -------
    pandas.Series of bool
        Indexed like ``table``: True for the cases some map draws
        (``particles/<case_id>.parquet``).

    Raises
    ------
    UserError
        As :func:`map_rows`.
    """
    import pandas as pd

    mask = pd.Series(False, index=table.index)
    for spec in figures:
        if spec["kind"] in MAP_KINDS:
            rows = map_rows(spec, table, f"figure {spec['name']!r}")
            mask[rows.index] = True
    return mask


def normalise_scene_figures(i: int, scene: dict) -> None:
    """The ``check_scene`` of :func:`sphconv.results.store.read_manifest` for a reader
    that draws: scene ``i``'s figure entries validated and replaced, in place, by their
    normalised form (:func:`validate_figure`, idempotent on what a run wrote), so the
    drawing trusts them; a ConfigError naming the entry otherwise."""
    if scene.get("figures"):
        scene["figures"] = [validate_figure(f, f"scenes[{i}].figures[{j}]")
                            for j, f in enumerate(scene["figures"])]
