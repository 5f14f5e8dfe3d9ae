"""Selections and the small texts of a verdict, shared by the kinds (claims/kinds.py).

``d`` below is the data of one scene: ``{"cases", "points", "slopes"}`` tables (the
last two from :func:`sphconv.analysis.slopes.analyse`); ``e`` is a normalised expectation.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from sphconv.results.schema import ERROR_COLUMNS
from sphconv.util import fmt_value as fmt
from sphconv.values import is_real
from sphconv.claims.schema import GROUP_KEYS

_RTOL = 1e-9  # numbers in a selection match to this relative tolerance (dx = 0.1 * 0.5**k)


def match(col: pd.Series, wanted) -> np.ndarray:
    """Mask of the values of ``col`` equal to ``wanted`` (a value or a list of them).

    Numbers match to a relative 1e-9, strings exactly; a number against a text
    column (a csv read as strings) is compared as a number.
    """
    wanted = wanted if isinstance(wanted, list) else [wanted]
    mask = np.zeros(len(col), dtype=bool)
    numeric = pd.api.types.is_numeric_dtype(col)
    for w in wanted:
        if numeric and is_real(w):
            vals = col.to_numpy(dtype=float)
            with np.errstate(invalid="ignore"):
                mask |= np.isclose(vals, float(w), rtol=_RTOL, atol=0.0) | (vals == w)
        elif not numeric and isinstance(w, str):
            mask |= (col.astype(str) == w).to_numpy()
        elif not numeric and is_real(w):
            vals = pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)
            with np.errstate(invalid="ignore"):
                mask |= np.isclose(vals, float(w), rtol=_RTOL, atol=0.0)
    return mask


def select(df: pd.DataFrame, sel: dict | None) -> tuple[pd.DataFrame, str]:
    """Rows matching ``sel``, and "" or, when none match, a message naming what exists."""
    if df.empty:
        return df, "no rows in this scene"
    mask = np.ones(len(df), dtype=bool)
    for k, want in (sel or {}).items():
        if k not in df.columns:
            return df.iloc[0:0], f"the tables have no column {k!r}"
        m = match(df[k], want)
        if not (mask & m).any():
            have = ", ".join(fmt(v) for v in sorted(df.loc[mask, k].dropna().unique(),
                                                    key=str)[:12])
            return df.iloc[0:0], f"no rows with {k} = {fmt(want)}; this scene has {k} in: {have}"
        mask &= m
    return df[mask], ""


def dx_filter(df: pd.DataFrame, dx) -> pd.DataFrame:
    """The rows at the resolutions ``dx`` (None, "finest", "coarsest" or [lo, hi])."""
    if dx is None or df.empty:
        return df
    if dx == "finest":
        return df[np.isclose(df["dx"], df["dx"].min(), rtol=_RTOL, atol=0.0)]
    if dx == "coarsest":
        return df[np.isclose(df["dx"], df["dx"].max(), rtol=_RTOL, atol=0.0)]
    lo, hi = dx
    return df[(df["dx"] >= lo * (1 - _RTOL)) & (df["dx"] <= hi * (1 + _RTOL))]


def dx_text(dx) -> str:
    """" at the finest dx", " at dx = 0.1", " for dx in [a, b]" or ""."""
    if dx is None:
        return ""
    if isinstance(dx, str):
        return f" at the {dx} dx"
    return f" at dx = {dx[0]:g}" if dx[0] == dx[1] else f" for dx in [{dx[0]:g}, {dx[1]:g}]"


def describe(row, keys) -> str:
    """A series or case as 'rk2 eta=3' with the keys that vary in the selection."""
    keys = [*(k for k in ("eta",) if k in row and k not in keys), *keys]
    parts = [str(row["method"])] if "method" in row else []
    parts += [f"{k}={fmt(row[k])}" for k in keys if k != "method" and k in row]
    return " ".join(parts) or "all"


def varying(df: pd.DataFrame, extra=()) -> list[str]:
    """The group keys with more than one value in ``df``, then ``extra``."""
    keys = [k for k in GROUP_KEYS if k in df.columns and df[k].nunique(dropna=False) > 1]
    return [*keys, *[k for k in extra if k not in keys]]


def groups(df: pd.DataFrame, across: str):
    """Split series into groups that differ only in ``across``: (label, rows) pairs."""
    keys = [k for k in varying(df) if k != across]
    if not keys:
        yield "", df
        return
    for vals, g in df.groupby(keys, dropna=False, sort=True):
        vals = vals if isinstance(vals, tuple) else (vals,)
        yield " ".join(f"{k}={fmt(v)}" for k, v in zip(keys, vals)), g


def dxkey(dx) -> float:
    """dx rounded to 10 digits: equal levels of two series compare equal."""
    return float(f"{float(dx):.10g}")


def join(items, limit=6) -> str:
    """The first ``limit`` items joined by '; ', and how many more there are."""
    items = list(items)
    more = f"; ... ({len(items) - limit} more)" if len(items) > limit else ""
    return "; ".join(items[:limit]) + more


def fit(row, use: str) -> tuple[float, float, float]:
    """(slope, ci_low, ci_high) of a slopes row: the fit window, or all points for "all"."""
    if use == "all":
        return row["slope_all"], row["ci_low_all"], row["ci_high_all"]
    return row["slope"], row["ci_low"], row["ci_high"]


def slope_text(row, use="fit") -> str:
    """'2.000 [1.98, 2.02]' or 'no slope (<reason>)'.  sphconv.plots.draw has its own (shorter)
    legend text: a figure and a verdict say different things about the same slope."""
    s, lo, hi = fit(row, use)
    if math.isfinite(s):
        ci = f" [{lo:.2f}, {hi:.2f}]" if math.isfinite(lo) else ""
        return f"{s:.3f}{ci}"
    return f"no slope ({row['reason'] or 'n/a'})"


def statuses(rows) -> str:
    """'3 ok, 2 singular': the status counts of ``rows``."""
    if "status" not in rows.columns:
        return "status unknown"
    counts = rows["status"].value_counts()
    return ", ".join(f"{n} {s}" for s, n in counts.items())


def case_rows(e, d):
    """The cases ``e`` selects, at its dx; and why there are none."""
    rows, why = select(d["cases"], e.get("select"))
    rows = dx_filter(rows, e.get("dx"))
    if rows.empty and not why:
        why = f"no rows{dx_text(e.get('dx'))}"
    return rows, why


def slopes_of(d, e, sel):
    """The slope rows of ``e``'s error column that ``sel`` selects; and why none."""
    return select(d["slopes"][d["slopes"]["column"] == e["column"]], sel)


def points_of(d, e, sel):
    """Points of the error column the claim is about (time_s is the same in every copy)."""
    q = e.get("quantity")
    col = q if q in ERROR_COLUMNS else e["column"]
    pts = d["points"]
    if pts.empty or col not in set(pts["column"]):
        return pts.iloc[0:0], f"no points for column {col!r}"
    pts, why = select(pts[pts["column"] == col], sel)
    pts = dx_filter(pts, e.get("dx"))
    if pts.empty and not why:
        why = f"no points{dx_text(e.get('dx'))}"
    return pts, why


def qvalue(e) -> str:
    """The points column holding ``e``'s quantity: time_s, or value (the error)."""
    return "time_s" if e["quantity"] == "time_s" else "value"
