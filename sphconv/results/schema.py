"""The columns of the cases table, declared once, and the upgrade of older tables.

``cases.parquet`` (and ``cases.csv``) hold one row per (scene, case).  Every column is
a :class:`Column` in :data:`COLUMNS`, in table order, with its dtype, its group and a
one-line meaning; everything else derives from that list: the fields of
``sphconv.run.study.Case`` (group "case"), the row of a computed case and of a failed one
(:func:`result_row`, :func:`failed_row`), the column reference of docs/configuration.md.

Groups
------
``key``         ``scene`` and ``case_id`` (a hash of the case and the code version)
``case``        what fixes one computation: the fields of a ``Case``
``derived``     follows from the case alone (particle count, h)
``error``       norms of gradient - exact
``diagnostic``  counts and measures of what the method met (flags, conditioning, pairs)
``timing``      run time and how it was measured; differs between runs by nature
``status``      the outcome (``sphconv.statuses``) and the message of a failure
``provenance``  the code version and host that computed the row

A row is identified by ``scene`` and the case columns (:data:`IDENTITY_COLUMNS`);
two runs of the same code give the same error, diagnostic and status columns there.

Versions
--------
:data:`SCHEMA_VERSION` is recorded in every manifest.  :func:`upgrade` brings a table
of an older version to this one, step by step:

1 -> 2  the layout parameters ``jitter``, ``ratio``, ``base``, ``gap`` (one column each,
        filled for every layout) became one column ``layout_params``: the JSON of the
        parameters the row's layout declares (``sphconv.particles``), e.g.
        ``{"base": "nodes", "jitter": 0.25}``, ``{}`` for nodes.
2 -> 3  calibrated timing (``sphconv.timing``): new columns ``loops`` (evaluations per
        timed sample; 1 in older tables, where each sample was one call) and
        ``time_unstable`` (recomputed from ``time_iqr_s`` and ``time_s``); ``threads``
        now counts the threads the evaluation used, not the threads Numba had; new
        column ``n_overflow`` (particles flagged overflow, flag 4; 0 in older tables).
3 -> 4  2D and 3D (issue 14): new case columns ``dim`` (1) and ``box`` ("");
        error columns ``rmse_face`` and ``rmse_edge_corner`` and diagnostics
        ``n_face``, ``n_edge_corner``, ``max_error_class``, ``max_error_x/y/z`` and
        ``mem_bytes``, not recorded in older tables (NaN, -1, "" and -1).
4 -> 5  ``box`` is the only domain (issue 22): filled in 1D too (``[[a, b]]`` from
        the columns ``a`` and ``b``), which are dropped (in 2D and 3D they were
        axis 0 of ``box``).  Nothing else changes: the values of every other column,
        and the ``case_id`` of every row, are kept (:func:`v4_domain` says how a case
        id still hashes the schema-4 form of the domain).

The domain
----------
A ``Case`` (and a ``Scene``) holds its domain as ``box``: one ``(a_k, b_k)`` pair
of floats per axis, ``((a, b),)`` in 1D; the table holds its JSON
(:func:`box_text`), read back by :func:`box_of`.  Readers that want the extent of
axis 0 use :func:`axis0`.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

__all__ = ["Column", "COLUMNS", "SCHEMA_VERSION", "READABLE_VERSIONS", "CASE_COLUMNS",
           "IDENTITY_COLUMNS", "RESULT_COLUMNS", "ERROR_COLUMNS", "SERIES_KEYS", "columns_of",
           "result_row", "failed_row", "upgrade", "infer_version", "column_reference",
           "box_text", "box_of", "axis0", "v4_domain"]

#: Version of the table schema written by this code (see the module docstring).
SCHEMA_VERSION = 5

_TYPES = {"str": str, "float": float, "int": int}
_MISSING = {"str": "", "float": math.nan, "int": 0}


@dataclass(frozen=True)
class Column:
    """One column: ``dtype`` is "str", "float" or "int" (float64 and int64 in the
    tables); ``missing`` is its value in the row of a case that failed."""

    name: str
    dtype: str
    group: str
    doc: str

    @property
    def type(self) -> type:
        return _TYPES[self.dtype]

    @property
    def missing(self):
        return _MISSING[self.dtype]


def _cols(group, *specs):
    return tuple(Column(name, dtype, group, doc) for name, dtype, doc in specs)


# A table of data, one line per column: its lines look alike on purpose (this is the one
# place the columns are written).
COLUMNS: tuple[Column, ...] = (
    *_cols("key",
           ("scene", "str", "scene of the study file the row belongs to"),
           ("case_id", "str", "hash of the case and the code version; a case shared by two "
                              "scenes has one id")),
    *_cols("case",
           ("function", "str", "label of the test function, e.g. power(p=2)"),
           ("function_name", "str", "registry name of the test function"),
           ("function_params", "str", "its parameters as JSON with sorted keys"),
           ("method", "str", "gradient method (sphconv list)"),
           ("kernel", "str", "smoothing kernel"),
           ("kappa", "float", "support radius in units of h"),
           ("eta", "float", "h / dx"),
           ("layout", "str", "particle layout"),
           ("layout_params", "str", "the layout's parameters as JSON with sorted keys, {} "
                                    "when it has none"),
           ("seed", "int", "seed of a random layout (0 for the others)"),
           ("dim", "int", "dimension of the particles: 1, 2 or 3"),
           ("box", "str", "the domain, one interval per axis, as JSON [[a_0, b_0], ...] "
                          "([[a, b]] in 1D)"),
           ("dx", "float", "particle spacing: (b - a) / N on a lattice (docs/"
                           "conventions.md says it for every layout)"),
           ("volumes", "str", "volume rule: uniform (dx^d), voronoi (half-gaps, 1D) or shepard "
                               "(1 / sum_j W_ij, 2D and 3D)"),
           ("cond_limit", "float", "bound on the scaled condition number"),
           ("singular", "str", "singular policy of the scene")),
    *_cols("derived",
           ("n_particles", "int", "number of particles"),
           ("h", "float", "smoothing length eta dx")),
    *_cols("error",
           ("rmse", "float", "root mean square error over every particle (NaN if one is "
                             "NaN)"),
           ("rmse_finite", "float", "root mean square error over the finite particles"),
           ("rmse_interior", "float", "root mean square error over the particles whose "
                                      "support crosses no face of the domain"),
           ("rmse_face", "float", "root mean square error over the particles whose support "
                                  "crosses one face (NaN: none)"),
           ("rmse_edge_corner", "float", "root mean square error over the particles whose "
                                         "support crosses two or more faces (NaN: none)"),
           ("max_error", "float", "largest absolute error"),
           ("l1", "float", "mean absolute error")),
    *_cols("diagnostic",
           ("n_interior", "int", "particles whose support crosses no face (-1: not recorded, "
                                 "older table)"),
           ("n_face", "int", "particles whose support crosses one face (-1: not recorded)"),
           ("n_edge_corner", "int", "particles whose support crosses two or more faces (-1: "
                                    "not recorded)"),
           ("max_error_class", "str", "class of the particle with the largest error: "
                                      "interior, face or edge_corner"),
           ("max_error_x", "float", "position of the largest error, axis 0"),
           ("max_error_y", "float", "position of the largest error, axis 1 (NaN in 1D)"),
           ("max_error_z", "float", "position of the largest error, axis 2 (NaN below 3D)"),
           ("n_nonfinite", "int", "particles with a non-finite gradient"),
           ("n_singular", "int", "flagged particles (any flag)"),
           ("n_few", "int", "particles flagged for too few neighbours"),
           ("n_overflow", "int", "particles flagged because the method's sums overflowed "
                                 "float64"),
           ("n_illcond", "int", "particles flagged singular or ill-conditioned"),
           ("cond_max", "float", "largest scaled condition number (NaN: nothing inverted)"),
           ("nbr_min", "int", "fewest neighbours of a particle, itself included"),
           ("nbr_max", "int", "most neighbours of a particle"),
           ("n_pairs", "int", "ordered pairs visited"),
           ("roundoff_floor", "float", "estimated round-off level of the error"),
           ("mem_bytes", "int", "estimated peak memory of the case on one thread, bytes "
                                "(sphconv.config.sizes.memory_estimate)")),
    *_cols("timing",
           ("time_s", "float", "median run time of one evaluation, seconds (over the "
                               "timed samples, each a calibrated loop: sphconv.timing)"),
           ("time_min_s", "float", "fastest sample, per evaluation"),
           ("time_max_s", "float", "slowest sample, per evaluation"),
           ("time_iqr_s", "float", "interquartile range of the samples, per evaluation"),
           ("repeats", "int", "timed samples"),
           ("loops", "int", "evaluations per sample (calibrated to last min_sample_s)"),
           ("time_unstable", "int", "1 if time_iqr_s > 20% of time_s: too noisy to rank "
                                    "by run time"),
           ("compile_s", "float", "first call minus the median: compiling or loading the "
                                  "cache"),
           ("threads", "int", "threads the evaluation used (1 below the parallel "
                              "crossover: sphconv.threads.threads_for)")),
    *_cols("diagnostic",
           ("n_fixed", "int", "flagged particles given a value by the singular policy"),
           ("fallback", "str", "what the policy used there")),
    *_cols("status",
           ("status", "str", "outcome of the case (sphconv.statuses.STATUS_LEGEND)"),
           ("message", "str", "the exception of a failed case")),
    *_cols("provenance",
           ("code_version", "str", "hash of the sphconv sources that computed the row"),
           ("host", "str", "machine that computed the row")),
)


def columns_of(*groups: str) -> tuple[str, ...]:
    """Names of the columns of ``groups``, in table order."""
    return tuple(c.name for c in COLUMNS if c.group in groups)


#: The fields of a ``Case``.
CASE_COLUMNS = columns_of("case")
#: What identifies a row across runs (``case_id`` also hashes the code version).
IDENTITY_COLUMNS = ("scene", *CASE_COLUMNS)
#: What computing a case returns: the row without key, case and provenance columns.
RESULT_COLUMNS = columns_of("derived", "error", "diagnostic", "timing", "status")
#: The error columns a slope is fitted to.
ERROR_COLUMNS = columns_of("error")
#: What a series of the analysis holds fixed (sphconv.analysis.slopes): the scene and every
#: case column but the resolution (dx), the seed and the function's name and parameters
#: (its label ``function`` says both); in this order, which orders the points tables.
SERIES_KEYS = ("scene", "function", "method", "kernel", "kappa", "eta", "layout",
               "layout_params", "volumes", "dim", "box", "cond_limit", "singular")
_BY_NAME = {c.name: c for c in COLUMNS}


# ------------------------------------------------------------------ the domain


def box_text(box) -> str:
    """The ``box`` column of a domain ``((a_0, b_0), ...)``: its JSON ``[[a_0, b_0],
    ...]`` (floats as ``json`` writes them, so that equal boxes give equal texts)."""
    return json.dumps([list(ab) for ab in box])


def box_of(text) -> tuple:
    """The domain ``((a_0, b_0), ...)`` (floats) of a ``box`` column's text; ValueError
    for a text that is not a non-empty list of ``[a, b]`` pairs."""
    axes = json.loads(text) if isinstance(text, str) else None
    if not isinstance(axes, list) or not axes or \
            not all(isinstance(ab, list) and len(ab) == 2 for ab in axes):
        raise ValueError(f"box: expected JSON [[a_0, b_0], ...]; got {text!r:.80}")
    return tuple((float(a), float(b)) for a, b in axes)


def axis0(box) -> tuple[float, float]:
    """``(a, b)``: the extent of axis 0 of a domain (a tuple of pairs, or the text of a
    ``box`` column), the whole domain in 1D."""
    a, b = (box_of(box) if isinstance(box, str) else box)[0]
    return float(a), float(b)


def v4_domain(box, dim: int) -> dict:
    """The domain as schema 4 held it: ``{"a": a_0, "b": b_0, "box": text}``, the
    text :func:`box_text` in 2D and 3D and ``""`` in 1D.

    A case id (``sphconv.run.study.Case.key``) hashes the case's fields in this form,
    as it did when these were the case columns: so a case has the id it had at schema 4,
    and the ``case_id`` of a committed schema-4 table is the one a fresh run gives the
    same case (with the same code version)."""
    a, b = axis0(box)
    return {"a": a, "b": b, "box": box_text(box) if dim > 1 else ""}


def result_row(**values) -> dict:
    """The result columns in table order; ValueError if one is missing or unknown."""
    missing = [c for c in RESULT_COLUMNS if c not in values]
    extra = [k for k in values if k not in RESULT_COLUMNS]
    if missing or extra:
        raise ValueError(f"result row: missing {missing}, unknown {extra}")
    return {c: values[c] for c in RESULT_COLUMNS}


def failed_row(n_particles: int, h: float, threads: int, message: str) -> dict:
    """The result columns of a case that raised: status "failed", the message, every
    other column its ``missing`` value (NaN, 0 or "")."""
    row = {c: _BY_NAME[c].missing for c in RESULT_COLUMNS}
    row.update(n_particles=int(n_particles), h=float(h), threads=int(threads),
               status="failed", message=message)
    return row


# ------------------------------------------------------------------ older versions


#: Schema 1 kept each layout parameter in a column of its own.
V1_LAYOUT_COLUMNS = ("jitter", "ratio", "base", "gap")


def _v1_layout_params(df):
    """1 -> 2: jitter, ratio, base, gap -> layout_params, by each layout's parameters."""
    from sphconv.particles import get_layout

    old = [c for c in V1_LAYOUT_COLUMNS if c in df.columns]
    if "layout" not in df.columns or "layout_params" in df.columns:
        return df.drop(columns=old)
    texts = {}
    keys = df[["layout", *old]].astype(object).itertuples(index=False, name=None)
    values = []
    for key in keys:
        if key not in texts:
            layout, given = key[0], dict(zip(old, key[1:]))
            entry = get_layout(layout)
            texts[key] = entry.params_json(**{p.name: given[p.name] for p in entry.params
                                              if p.name in given})
        values.append(texts[key])
    at = df.columns.get_loc("layout") + 1
    df = df.drop(columns=old)
    df.insert(at, "layout_params", values)
    return df


def _v2_timing(df):
    """2 -> 3: ``loops`` = 1 and ``time_unstable`` from the recorded spread."""
    from sphconv.timing import is_unstable

    df = df.copy()
    if "n_overflow" not in df.columns:
        at = df.columns.get_loc("n_few") + 1 if "n_few" in df.columns else len(df.columns)
        df.insert(at, "n_overflow", 0)
    if "loops" not in df.columns:
        at = df.columns.get_loc("repeats") + 1 if "repeats" in df.columns else len(df.columns)
        df.insert(at, "loops", 1)
    if "time_unstable" not in df.columns:
        if {"time_iqr_s", "time_s"} <= set(df.columns):
            flags = [int(is_unstable(q, m)) for q, m in zip(df["time_iqr_s"], df["time_s"])]
        else:
            flags = 0
        df.insert(df.columns.get_loc("loops") + 1, "time_unstable", flags)
    return df


#: 3 -> 4: the columns schema 4 added, with their value in an older (1D) table.
_V3_NEW = {"dim": 1, "box": "", "rmse_face": math.nan, "rmse_edge_corner": math.nan,
           "n_face": -1, "n_edge_corner": -1, "max_error_class": "", "max_error_x": math.nan,
           "max_error_y": math.nan, "max_error_z": math.nan, "mem_bytes": -1}


def _insert_in_order(df, name, value):
    """Insert column ``name`` (in place) after the last column of ``df`` that comes
    before it in :data:`COLUMNS` (first if none does)."""
    order = [c.name for c in COLUMNS]
    before = [c for c in order[:order.index(name)] if c in df.columns]
    df.insert(df.columns.get_loc(before[-1]) + 1 if before else 0, name, value)


def _v3_dims(df):
    """3 -> 4: the columns of 2D and 3D, each where the schema puts it, with the value
    of :data:`_V3_NEW` (1D, not recorded)."""
    df = df.copy()
    for name, value in _V3_NEW.items():
        if name not in df.columns:
            _insert_in_order(df, name, value)
    return df


def _v4_box(df):
    """4 -> 5: ``box`` filled in 1D (``[[a, b]]``, as :func:`box_text` writes it), the
    columns ``a`` and ``b`` dropped; a 2D/3D row keeps its ``box`` text as it is."""
    if not {"a", "b"} <= set(df.columns):
        return df.drop(columns=[c for c in ("a", "b") if c in df.columns])
    boxes = df["box"].astype(object) if "box" in df.columns else [""] * len(df)
    filled = [text if isinstance(text, str) and text else box_text(((float(a), float(b)),))
              for text, a, b in zip(boxes, df["a"], df["b"])]
    df = df.drop(columns=[c for c in ("a", "b", "box") if c in df.columns])
    _insert_in_order(df, "box", filled)
    return df


_UPGRADES = {1: _v1_layout_params, 2: _v2_timing, 3: _v3_dims, 4: _v4_box}
#: Schema versions this code reads (older ones are upgraded by :func:`upgrade`).
READABLE_VERSIONS = tuple(range(1, SCHEMA_VERSION + 1))


def infer_version(columns) -> int:
    """The schema version of a table without a manifest, from its columns."""
    columns = set(columns)
    if "layout_params" not in columns and columns & set(V1_LAYOUT_COLUMNS):
        return 1
    if "time_s" in columns and "loops" not in columns:
        return 2
    if "rmse" in columns and "dim" not in columns:
        return 3
    if "dim" in columns and "a" in columns:
        return 4
    return SCHEMA_VERSION


def upgrade(df, version: int):
    """``df`` (a cases table of schema ``version``) in the current schema.

    ValueError for a version this code cannot read (newer, or older than 1).
    """
    if not isinstance(version, int) or isinstance(version, bool) or version not in READABLE_VERSIONS:
        raise ValueError(f"schema version {version!r}; this sphconv reads versions 1 to "
                         f"{SCHEMA_VERSION}")
    for v in range(version, SCHEMA_VERSION):
        df = _UPGRADES[v](df)
    return df


def column_reference() -> str:
    """Markdown table of every column: name, dtype, group, meaning (the generated block of
    docs/configuration.md)."""
    lines = ["| column | type | group | meaning |", "| --- | --- | --- | --- |"]
    lines += [f"| `{c.name}` | {c.dtype} | {c.group} | {c.doc} |" for c in COLUMNS]
    return "\n".join(lines) + "\n"
