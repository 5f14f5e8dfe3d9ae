"""The figure vocabulary: which figures exist, what they may draw, where they go, and
the colour and marker of each method.

This module does not import matplotlib, so that reading a study (config.py validates
each scene's ``figures`` list here) never loads it; the drawing lives in plots.py,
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
"""
from __future__ import annotations

import re
import zlib
from pathlib import Path

from .schema import ERROR_COLUMNS
from .util import did_you_mean
from .validate import check_keys, choice, fail

__all__ = ["FIGURE_KINDS", "FIGURE_KEYS", "FORMATS", "TIME_COLUMNS", "METHOD_STYLES",
           "FAIL_COLOUR", "method_style", "validate_figure", "validate_figures", "figure_path"]

#: File formats plots.py can write.
FORMATS = ("png", "pdf", "svg")
TIME_COLUMNS = ("time_s", "time_min_s", "time_max_s")

#: figure kind -> (default y column, the y columns it can draw)
FIGURE_KINDS = {
    "rmse_dx": ("rmse", ERROR_COLUMNS),
    "rmse_time": ("rmse", ERROR_COLUMNS),
    "time_n": ("time_s", TIME_COLUMNS),
}
FIGURE_KEYS = ("kind", "y", "title", "name")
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
        ``{kind, y, title, name}`` with the defaults filled in.  Idempotent: a
        normalised entry validates to itself.

    Raises
    ------
    ConfigError
        Naming the key (without a file) for an unknown kind or key, a y column the
        kind cannot draw, or a value of the wrong type.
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
    name = entry.get("name") or (kind if y == y_default else f"{kind}_{y}")
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        fail(f"{key}.name", f"name must be letters, digits, '_', '.' or '-' (it names the "
                            f"file); got {name!r}")
    return {"kind": kind, "y": y, "title": title, "name": name}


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
