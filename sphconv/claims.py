"""Claims as data: the ``[[scenes.expect]]`` tables of a study, checked against its tables.

A scene states what the paper claims, and how to test it, as a list of tables::

    [[scenes.expect]]
    id = "fig2-w2-exact"
    claim = "The second-order kernel reproduces the quadratic's gradient to machine precision"
    kind = "exact"
    select = { method = "rk2", eta = [1.0, 2.0, 3.0] }

``sphconv check RESULTS_DIR`` evaluates every expectation on the run's tables
(:func:`check`), prints one block per claim (:func:`format_check`) and exits 1 if any
verdict is "fail".

Keys every kind accepts
-----------------------
* ``kind``    (required) one of the kinds below.
* ``claim``   (required) what the paper says, in a sentence.
* ``id``      a short name; default ``<scene>.<index>``.
* ``status``  "reproduced" (default), "not_reproduced" or "partial": what the author
  of the config found.  When the paper's claim fails, write the check for what WAS
  measured, set status to "not_reproduced" or "partial" and say what differs in
  ``note`` (required then).  The verdict always judges the check as written, so a
  "not_reproduced" claim that passes means the measured behaviour is still the one
  recorded; if the numbers move, it fails and someone has to look.
* ``note``    free text shown beside the verdict.

Selections
----------
``select`` is a table of series keys (function, function_name, method, kernel, kappa,
eta, layout, jitter, ratio, base, gap, volumes, a, b, cond_limit, singular, seed);
each value is a scalar
or a list of allowed values.  Numbers match to a relative 1e-9, strings exactly.  A
missing ``select`` takes every case of the scene.  ``column`` picks the error column
(rmse, rmse_finite, rmse_interior, max_error, l1; default rmse).  ``dx`` restricts the
resolutions: a number, ``[lo, hi]`` (inclusive), or "finest" / "coarsest" (the finest
or coarsest dx of the selection).  Slope-based kinds (slope, not_converge, and
compare/best on a slope) use every dx and do not accept ``dx``.

A selection that matches nothing fails, and says which values the scene does have.

Kinds
-----
``slope``         every selected series' fitted slope lies in ``range = [lo, hi]``
                  (inclusive; ``inf``/``-inf`` allowed).  ``use = "fit"`` (default: the
                  fit window of analysis.py) or ``"all"`` (the full-range slope).
                  ``ci = true`` asks the whole 95% interval to lie in the range.
``max_rmse``      every selected case has ``column`` <= ``max`` (NaN fails).
``exact``         machine-precision reproduction: every selected case has a finite
                  ``column`` <= ``max`` (if given) and <= ``floor_factor`` x its
                  roundoff_floor (if given; default 10 when ``max`` is absent, the
                  engine's definition of status "roundoff").
``agree``         the selected series agree across the values of ``across`` (default
                  "method") within each combination of the other keys (e.g. per eta):
                  ``factor`` bounds max/min of ``column`` at every common dx
                  (dx levels where a compared series is in round-off are left out: a
                  ratio of round-off noise means nothing), ``slope_tol`` bounds the
                  spread of their fitted slopes.  At least one of the two is needed;
                  a group with fewer than two series fails.
``singular``      ``expected = true`` (default): every selected case is flagged
                  singular (status "singular", or "fallback": flagged particles that
                  the fallback policy fixed, still counted); ``expected = false``: none
                  is.  (The select key ``singular`` is the policy, e.g. "fallback".)
``not_converge``  every selected series fails to converge: it has no slope because a
                  case is singular, non-finite or failed, or its fitted slope is below
                  ``below`` (default 0.5; ``use`` as for slope).  A series exact to
                  round-off converges; one with too few points is not evidence.
``compare``       series ``a`` beat series ``b``: ``quantity`` is "slope" (default),
                  "slope_all", an error column or "time_s"; ``relation`` "greater"
                  (default) or "less".  For slopes: a > b + margin (margin default 0);
                  for columns, at every common dx: a > margin * b, or a * margin < b
                  for "less" (margin default 1).  ``by = ["eta"]`` pairs a and b series
                  with equal values of those keys; without it every a meets every b.
``best``          among the selected series, the one whose ``across`` (default "eta")
                  equals ``expected`` is best, in each combination of the other keys:
                  the highest slope for quantity "slope"/"slope_all" (default "slope"),
                  the lowest value at every common dx for an error column or time_s.

Examples (one per kind)::

    [[scenes.expect]]
    kind = "slope"
    claim = "W1 converges at second order on the cubic"
    select = { method = "rk1", eta = 2.0 }
    range = [1.8, 2.2]

    [[scenes.expect]]
    kind = "max_rmse"
    claim = "kgc is accurate to 1e-4 at the finest level"
    select = { method = "kgc", eta = 2.0 }
    dx = "finest"
    max = 1e-4

    [[scenes.expect]]
    kind = "exact"
    claim = "W2 reproduces the quadratic's gradient to machine precision"
    select = { method = "rk2", eta = [1.0, 2.0, 3.0] }

    [[scenes.expect]]
    kind = "agree"
    claim = "The first-order corrections give almost the same RMSE and slope per eta"
    select = { method = ["kgc", "cgck", "rk1"], eta = [1.0, 2.0, 3.0] }
    across = "method"
    factor = 1.5
    slope_tol = 0.1

    [[scenes.expect]]
    kind = "singular"
    claim = "At eta = 0.5 W2 has too few neighbours"
    select = { method = "rk2", eta = 0.5 }

    [[scenes.expect]]
    kind = "not_converge"
    claim = "W2 does not converge at eta = 0.5"
    select = { method = "rk2", eta = 0.5 }

    [[scenes.expect]]
    kind = "compare"
    claim = "W2's RMSE slope is higher than W1's"
    a = { method = "rk2" }
    b = { method = "rk1" }
    by = ["eta"]

    [[scenes.expect]]
    kind = "best"
    claim = "eta = 3 is the best choice for W2"
    select = { method = "rk2" }
    across = "eta"
    expected = 3.0
    quantity = "rmse"
    dx = "finest"
"""
from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd

from .analysis import BROKEN_STATUSES, ERROR_COLUMNS, SERIES_KEYS, analyse, read_cases
from .errors import ConfigError
from .util import did_you_mean

__all__ = ["KINDS", "STATUSES", "SELECT_KEYS", "validate_expectation", "evaluate", "check",
           "format_check"]

STATUSES = ("reproduced", "not_reproduced", "partial")
SELECT_KEYS = tuple(k for k in SERIES_KEYS if k != "scene") + ("function_name", "seed")
GROUP_KEYS = tuple(k for k in SERIES_KEYS if k != "scene")
QUANTITIES = ("slope", "slope_all", *ERROR_COLUMNS, "time_s")
_COMMON = ("kind", "claim", "id", "status", "note")
_RTOL = 1e-9  # numbers in a selection match to this relative tolerance (dx = 0.1 * 0.5**k)


# ------------------------------------------------------------------ validation helpers


def _fail(key, msg):
    raise ConfigError(msg, key=key)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _v_number(v, key, *, positive=False, nonneg=False, allow_inf=False):
    if not _is_number(v):
        _fail(key, f"expected a number; got {v!r}")
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        _fail(key, f"expected a finite number; got {v!r}")
    if positive and not v > 0:
        _fail(key, f"expected a positive number; got {v!r}")
    if nonneg and v < 0:
        _fail(key, f"expected a number >= 0; got {v!r}")
    return float(v)


def _v_str(v, key):
    if not isinstance(v, str) or not v.strip():
        _fail(key, f"expected a non-empty string; got {v!r}")
    return v


def _v_bool(v, key):
    if not isinstance(v, bool):
        _fail(key, f"expected true or false; got {v!r}")
    return v


def _v_choice(choices):
    def check(v, key):
        if v not in choices:
            _fail(key, f"expected one of {', '.join(map(repr, choices))}; got {v!r}"
                       f"{did_you_mean(v, choices)}")
        return v
    return check


def _v_scalar(v, key):
    if isinstance(v, bool) or not isinstance(v, (str, int, float)):
        _fail(key, f"expected a string or a number; got {v!r}")
    return v


def _v_select(v, key):
    if not isinstance(v, dict):
        _fail(key, f"expected a table like {{ method = \"rk2\", eta = [1.0, 2.0] }}; got {v!r}")
    out = {}
    for k, val in v.items():
        if k not in SELECT_KEYS:
            _fail(f"{key}.{k}", f"unknown selection key {k!r}{did_you_mean(k, SELECT_KEYS)}; "
                                f"allowed: {', '.join(SELECT_KEYS)}")
        if isinstance(val, (list, tuple)):
            if not val:
                _fail(f"{key}.{k}", "expected a value or a non-empty list of values; got []")
            out[k] = [_v_scalar(x, f"{key}.{k}[{i}]") for i, x in enumerate(val)]
        else:
            out[k] = _v_scalar(val, f"{key}.{k}")
    return out


def _v_range(v, key):
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        _fail(key, f"expected [lo, hi]; got {v!r}")
    lo = _v_number(v[0], f"{key}[0]", allow_inf=True)
    hi = _v_number(v[1], f"{key}[1]", allow_inf=True)
    if lo > hi:
        _fail(key, f"expected lo <= hi; got [{lo!r}, {hi!r}]")
    return [lo, hi]


def _v_dx(v, key):
    if isinstance(v, str):
        return _v_choice(("finest", "coarsest"))(v, key)
    if _is_number(v):
        return [_v_number(v, key, positive=True)] * 2
    rng = _v_range(v, key)
    if not (rng[0] >= 0 and rng[1] > 0):
        _fail(key, f"dx bounds must be >= 0 and hi > 0; got {v!r}")
    return rng


def _v_group_key(v, key):
    return _v_choice(GROUP_KEYS)(v, key)


def _v_key_list(v, key):
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, (list, tuple)):
        _fail(key, f"expected a list of series keys; got {v!r}")
    return [_v_group_key(x, f"{key}[{i}]") for i, x in enumerate(v)]


_column = _v_choice(ERROR_COLUMNS)
_use = _v_choice(("fit", "all"))

# kind -> (validators of its own keys, required keys, defaults)
_SPEC = {
    "slope": ({"select": _v_select, "column": _column, "range": _v_range, "use": _use,
               "ci": _v_bool}, ("range",), {"column": "rmse", "use": "fit", "ci": False}),
    "max_rmse": ({"select": _v_select, "column": _column, "dx": _v_dx,
                  "max": lambda v, k: _v_number(v, k, nonneg=True)},
                 ("max",), {"column": "rmse"}),
    "exact": ({"select": _v_select, "column": _column, "dx": _v_dx,
               "max": lambda v, k: _v_number(v, k, nonneg=True),
               "floor_factor": lambda v, k: _v_number(v, k, positive=True)},
              (), {"column": "rmse"}),
    "agree": ({"select": _v_select, "column": _column, "dx": _v_dx, "across": _v_group_key,
               "factor": lambda v, k: _v_number(v, k, positive=True),
               "slope_tol": lambda v, k: _v_number(v, k, nonneg=True)},
              (), {"column": "rmse", "across": "method"}),
    "singular": ({"select": _v_select, "dx": _v_dx, "expected": _v_bool}, (),
                 {"expected": True}),
    "not_converge": ({"select": _v_select, "column": _column, "use": _use,
                      "below": lambda v, k: _v_number(v, k)},
                     (), {"column": "rmse", "use": "fit", "below": 0.5}),
    "compare": ({"a": _v_select, "b": _v_select, "column": _column, "dx": _v_dx,
                 "quantity": _v_choice(QUANTITIES), "relation": _v_choice(("greater", "less")),
                 "by": _v_key_list, "margin": lambda v, k: _v_number(v, k, nonneg=True)},
                ("a", "b"), {"column": "rmse", "quantity": "slope", "relation": "greater",
                             "by": []}),
    "best": ({"select": _v_select, "column": _column, "dx": _v_dx, "across": _v_group_key,
              "expected": _v_scalar, "quantity": _v_choice(QUANTITIES)},
             ("expected",), {"column": "rmse", "across": "eta", "quantity": "slope"}),
}
KINDS = tuple(_SPEC)


def validate_expectation(entry, key: str) -> dict:
    """Check one ``[[scenes.expect]]`` table; return it normalised with defaults filled in.

    Raises ConfigError(message, key=...) naming the key (e.g. ``scenes[1].expect[0].range``)
    for an unknown kind or key, a missing key or a value of the wrong type.
    Idempotent: a normalised entry validates to itself.
    """
    if not isinstance(entry, dict):
        _fail(key, f"expected a table ([[scenes.expect]]); got {entry!r}")
    kind = entry.get("kind")
    if kind is None:
        _fail(key, f"missing kind; one of {', '.join(KINDS)}")
    if kind not in _SPEC:
        _fail(f"{key}.kind", f"unknown kind {kind!r}{did_you_mean(kind, KINDS)}; "
                             f"allowed: {', '.join(KINDS)}")
    validators, required, defaults = _SPEC[kind]
    allowed = (*_COMMON, *validators)
    for k in entry:
        if k not in allowed:
            hint = (f" (kind {kind!r} uses every dx)" if k == "dx"
                    else did_you_mean(k, allowed))
            _fail(f"{key}.{k}", f"unknown key {k!r} for kind {kind!r}{hint}; "
                                f"allowed: {', '.join(allowed)}")
    if "claim" not in entry:
        _fail(key, "missing claim: say in a sentence what the paper claims")
    out = {"kind": kind, "claim": _v_str(entry["claim"], f"{key}.claim")}
    if entry.get("id") is not None:
        out["id"] = _v_str(entry["id"], f"{key}.id")
    out["status"] = _v_choice(STATUSES)(entry.get("status", "reproduced"), f"{key}.status")
    note = entry.get("note")
    if note not in (None, ""):
        note = _v_str(note, f"{key}.note")
    if out["status"] != "reproduced" and not note:
        _fail(f"{key}.note", f"status = {out['status']!r} needs a note saying what was measured")
    out["note"] = note or ""
    for k in required:
        if k not in entry:
            _fail(key, f"kind {kind!r} needs {k!r}")
    for k, fn in validators.items():
        if k in entry:
            out[k] = fn(entry[k], f"{key}.{k}")
        elif k in defaults:
            out[k] = defaults[k]
    if kind == "agree" and "factor" not in out and "slope_tol" not in out:
        _fail(key, "kind 'agree' needs factor (ratio of errors) or slope_tol (slope spread), "
                   "or both")
    if kind in ("compare", "best"):
        slope_q = out["quantity"] in ("slope", "slope_all")
        if slope_q and "dx" in out:
            _fail(f"{key}.dx", f"quantity {out['quantity']!r} uses every dx; drop dx")
        if kind == "compare":
            out.setdefault("margin", 0.0 if slope_q else 1.0)
            if not slope_q and out["margin"] <= 0:
                _fail(f"{key}.margin", "margin is a factor for column quantities; give > 0")
    return out


# ------------------------------------------------------------------ selection helpers


def _match(col: pd.Series, wanted) -> np.ndarray:
    wanted = wanted if isinstance(wanted, list) else [wanted]
    mask = np.zeros(len(col), dtype=bool)
    numeric = pd.api.types.is_numeric_dtype(col)
    for w in wanted:
        if numeric and _is_number(w):
            vals = col.to_numpy(dtype=float)
            with np.errstate(invalid="ignore"):
                mask |= np.isclose(vals, float(w), rtol=_RTOL, atol=0.0) | (vals == w)
        elif not numeric and isinstance(w, str):
            mask |= (col.astype(str) == w).to_numpy()
        elif not numeric and _is_number(w):
            # a number against text (e.g. a csv column read as strings): compare as numbers
            vals = pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)
            with np.errstate(invalid="ignore"):
                mask |= np.isclose(vals, float(w), rtol=_RTOL, atol=0.0)
    return mask


def _select(df: pd.DataFrame, select: dict | None) -> tuple[pd.DataFrame, str]:
    """Rows matching ``select``; when none match, a message naming what exists."""
    if df.empty:
        return df, "no rows in this scene"
    mask = np.ones(len(df), dtype=bool)
    for k, want in (select or {}).items():
        if k not in df.columns:
            return df.iloc[0:0], f"the tables have no column {k!r}"
        m = _match(df[k], want)
        if not (mask & m).any():
            have = ", ".join(_fmt(v) for v in sorted(df.loc[mask, k].dropna().unique(),
                                                     key=str)[:12])
            return df.iloc[0:0], f"no rows with {k} = {_fmt(want)}; this scene has {k} in: {have}"
        mask &= m
    return df[mask], ""


def _fmt(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, (float, np.floating)):
        return f"{float(v):g}"
    return str(v)


def _dx_filter(df: pd.DataFrame, dx) -> pd.DataFrame:
    if dx is None or df.empty:
        return df
    if dx == "finest":
        return df[np.isclose(df["dx"], df["dx"].min(), rtol=_RTOL, atol=0.0)]
    if dx == "coarsest":
        return df[np.isclose(df["dx"], df["dx"].max(), rtol=_RTOL, atol=0.0)]
    lo, hi = dx
    return df[(df["dx"] >= lo * (1 - _RTOL)) & (df["dx"] <= hi * (1 + _RTOL))]


def _dx_text(dx) -> str:
    if dx is None:
        return ""
    if isinstance(dx, str):
        return f" at the {dx} dx"
    return f" at dx = {dx[0]:g}" if dx[0] == dx[1] else f" for dx in [{dx[0]:g}, {dx[1]:g}]"


def _describe(row, keys) -> str:
    """A series or case as 'rk2 eta=3' with the keys that vary in the selection."""
    keys = [*(k for k in ("eta",) if k in row and k not in keys), *keys]
    parts = [str(row["method"])] if "method" in row else []
    parts += [f"{k}={_fmt(row[k])}" for k in keys if k != "method" and k in row]
    return " ".join(parts) or "all"


def _varying(df: pd.DataFrame, extra=()) -> list[str]:
    keys = [k for k in GROUP_KEYS if k in df.columns and df[k].nunique(dropna=False) > 1]
    return [*keys, *[k for k in extra if k not in keys]]


def _dxkey(dx) -> float:
    return float(f"{float(dx):.10g}")


def _join(items, limit=6) -> str:
    items = list(items)
    more = f"; ... ({len(items) - limit} more)" if len(items) > limit else ""
    return "; ".join(items[:limit]) + more


def _fit(row, use: str) -> tuple[float, float, float]:
    if use == "all":
        return row["slope_all"], row["ci_low_all"], row["ci_high_all"]
    return row["slope"], row["ci_low"], row["ci_high"]


def _slope_text(row, use="fit") -> str:
    s, lo, hi = _fit(row, use)
    if math.isfinite(s):
        ci = f" [{lo:.2f}, {hi:.2f}]" if math.isfinite(lo) else ""
        return f"{s:.3f}{ci}"
    return f"no slope ({row['reason'] or 'n/a'})"


# ------------------------------------------------------------------ the kinds


def _k_slope(e, d):
    sl, why = _select(d["slopes"][d["slopes"]["column"] == e["column"]], e.get("select"))
    lo, hi = e["range"]
    expected = (f"{'95% interval of ' if e['ci'] else ''}{e['use']} slope of {e['column']} "
                f"in [{lo:g}, {hi:g}]")
    if sl.empty:
        return False, expected, why
    keys = _varying(sl)
    ok, parts = True, []
    for _, r in sl.iterrows():
        s, clo, chi = _fit(r, e["use"])
        good = math.isfinite(s) and lo <= s <= hi
        if e["ci"]:
            good = good and math.isfinite(clo) and lo <= clo and chi <= hi
        ok &= bool(good)
        parts.append(f"{_describe(r, keys)}: {_slope_text(r, e['use'])}")
    return ok, expected, _join(parts)


def _rows(e, d, select_key="select"):
    rows, why = _select(d["cases"], e.get(select_key))
    rows = _dx_filter(rows, e.get("dx"))
    if rows.empty and not why:
        why = f"no rows{_dx_text(e.get('dx'))}"
    return rows, why


def _k_max_rmse(e, d):
    col = e["column"]
    expected = f"{col} <= {e['max']:g}{_dx_text(e.get('dx'))} in every selected case"
    rows, why = _rows(e, d)
    if rows.empty:
        return False, expected, why
    if col not in rows.columns:
        return False, expected, f"no column {col!r} in the cases table"
    v = rows[col].to_numpy(dtype=float)
    bad = ~np.isfinite(v)
    worst = rows.iloc[int(np.nanargmax(np.where(bad, -np.inf, v)))] if (~bad).any() else None
    keys = _varying(rows, ("dx",))
    measured = (f"max {col} {np.nanmax(v):.3g} ({_describe(worst, keys)})"
                if worst is not None else "no finite value")
    if bad.any():
        measured += f"; {int(bad.sum())} of {len(v)} cases NaN ({_statuses(rows[bad])})"
    ok = bool(not bad.any() and np.all(v <= e["max"]))
    return ok, expected, measured + f"; {len(v)} cases"


def _statuses(rows) -> str:
    if "status" not in rows.columns:
        return "status unknown"
    counts = rows["status"].value_counts()
    return ", ".join(f"{n} {s}" for s, n in counts.items())


def _k_exact(e, d):
    col = e["column"]
    ff = e.get("floor_factor", 10.0 if "max" not in e else None)
    conds = []
    if "max" in e:
        conds.append(f"{col} <= {e['max']:g}")
    if ff is not None:
        conds.append(f"{col} <= {ff:g} x roundoff_floor")
    expected = " and ".join(conds) + f"{_dx_text(e.get('dx'))} in every selected case"
    rows, why = _rows(e, d)
    if rows.empty:
        return False, expected, why
    if col not in rows.columns:
        return False, expected, f"no column {col!r} in the cases table"
    v = rows[col].to_numpy(dtype=float)
    ok = np.isfinite(v)
    if "max" in e:
        ok &= v <= e["max"]
    parts = [f"max {col} {np.nanmax(v):.3g}" if np.isfinite(v).any() else "no finite value"]
    if ff is not None:
        floor = rows["roundoff_floor"].to_numpy(dtype=float) if "roundoff_floor" in rows \
            else np.full(len(rows), np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = v / floor
        ok &= np.isfinite(floor) & (ratio <= ff)
        if np.isfinite(ratio).any():
            parts.append(f"max {col}/roundoff_floor {np.nanmax(ratio):.3g}")
    nbad = int((~ok).sum())
    parts.append(f"{nbad} of {len(v)} cases fail the bound" if nbad else f"{len(v)} cases")
    if (~np.isfinite(v)).any():
        parts.append(f"NaN in {int((~np.isfinite(v)).sum())} ({_statuses(rows[~np.isfinite(v)])})")
    return bool(ok.all()), expected, "; ".join(parts)


def _k_singular(e, d):
    want = e["expected"]
    expected = (("every" if want else "no") + " selected case flagged singular"
                + _dx_text(e.get("dx")))
    rows, why = _rows(e, d)
    if rows.empty:
        return False, expected, why
    sing = rows["status"].astype(str).isin(("singular", "fallback")).to_numpy()
    measured = f"{int(sing.sum())} of {len(rows)} cases flagged singular ({_statuses(rows)})"
    if "n_singular" in rows.columns and sing.any():
        measured += f"; up to {int(rows['n_singular'].max())} flagged particles"
    ok = bool(sing.all()) if want else bool(not sing.any())
    return ok, expected, measured


def _k_not_converge(e, d):
    sl, why = _select(d["slopes"][d["slopes"]["column"] == e["column"]], e.get("select"))
    expected = (f"no convergence of {e['column']}: singular/non-finite/failed, or "
                f"{e['use']} slope < {e['below']:g}")
    if sl.empty:
        return False, expected, why
    keys = _varying(sl)
    ok, parts = True, []
    for _, r in sl.iterrows():
        s = _fit(r, e["use"])[0]
        reason = str(r["reason"] or "")
        broken = any(reason.startswith(b) or f"; {b}" in reason for b in BROKEN_STATUSES)
        diverges = broken or (math.isfinite(s) and s < e["below"])
        ok &= bool(diverges)
        parts.append(f"{_describe(r, keys)}: {_slope_text(r, e['use'])}")
    return ok, expected, _join(parts)


def _slopes_of(d, e, select):
    return _select(d["slopes"][d["slopes"]["column"] == e["column"]], select)


def _points_of(d, e, select):
    """Points of the error column the claim is about (time_s is the same in every copy)."""
    q = e.get("quantity")
    col = q if q in ERROR_COLUMNS else e["column"]
    pts = d["points"]
    if pts.empty or col not in set(pts["column"]):
        return pts.iloc[0:0], f"no points for column {col!r}"
    pts, why = _select(pts[pts["column"] == col], select)
    pts = _dx_filter(pts, e.get("dx"))
    if pts.empty and not why:
        why = f"no points{_dx_text(e.get('dx'))}"
    return pts, why


def _qvalue(e):
    return "time_s" if e["quantity"] == "time_s" else "value"


def _k_compare(e, d):
    q, rel, margin, by = e["quantity"], e["relation"], e["margin"], e["by"]
    slope_q = q in ("slope", "slope_all")
    sym = ">" if rel == "greater" else "<"
    if slope_q:
        m = f" {'+' if rel == 'greater' else '-'} {margin:g}" if margin else ""
        expected = f"{q} of {e['column']}: a {sym} b{m}"
    else:
        m = f"{margin:g} x " if margin != 1 else ""
        expected = (f"{q}: a {sym} {m}b at every common dx{_dx_text(e.get('dx'))}"
                    if rel == "greater" else
                    f"{q}: {m}a {sym} b at every common dx{_dx_text(e.get('dx'))}")
    if by:
        expected += f", paired by {', '.join(by)}"
    get = (lambda s: _slopes_of(d, e, s)) if slope_q else (lambda s: _points_of(d, e, s))
    a, why_a = get(e["a"])
    b, why_b = get(e["b"])
    if a.empty or b.empty:
        return False, expected, f"a: {why_a or 'ok'}; b: {why_b or 'ok'}"
    keys = _varying(pd.concat([a, b]))
    ok, parts, pairs = True, [], 0
    for _, ga in a.groupby("series_id", sort=False):
        ra = ga.iloc[0]
        for _, gb in b.groupby("series_id", sort=False):
            rb = gb.iloc[0]
            if ra["series_id"] == rb["series_id"]:
                continue
            if any(_fmt(ra[k]) != _fmt(rb[k]) for k in by if k in ra and k in rb):
                continue
            pairs += 1
            name = f"{_describe(ra, keys)} vs {_describe(rb, keys)}"
            if slope_q:
                sa, sb = _fit(ra, "all" if q == "slope_all" else "fit")[0], \
                    _fit(rb, "all" if q == "slope_all" else "fit")[0]
                good = (math.isfinite(sa) and math.isfinite(sb)
                        and (sa > sb + margin if rel == "greater" else sa < sb - margin))
                parts.append(f"{name}: {sa:.3f} {sym} {sb:.3f}" if good else
                             f"{name}: {sa:.3f} vs {sb:.3f} FAILS")
            else:
                va = ga.assign(k=ga["dx"].map(_dxkey)).set_index("k")[_qvalue(e)]
                vb = gb.assign(k=gb["dx"].map(_dxkey)).set_index("k")[_qvalue(e)]
                common = va.index.intersection(vb.index)
                if common.empty:
                    good = False
                    parts.append(f"{name}: no common dx")
                else:
                    x, y = va.loc[common].to_numpy(float), vb.loc[common].to_numpy(float)
                    with np.errstate(invalid="ignore"):
                        hold = (x > margin * y) if rel == "greater" else (x * margin < y)
                    good = bool(np.all(hold))
                    with np.errstate(divide="ignore", invalid="ignore"):
                        r = y / x if rel == "less" else x / y
                    worst = np.nanmin(r) if np.isfinite(r).any() else math.nan
                    parts.append(f"{name}: worst ratio {worst:.3g} over {common.size} dx"
                                 + ("" if good else f" ({int((~hold).sum())} dx fail)"))
            ok &= bool(good)
    if pairs == 0:
        return False, expected, "no (a, b) pairs" + (f" with equal {', '.join(by)}" if by else "")
    return ok, expected, _join(parts)


def _groups(df: pd.DataFrame, across: str):
    """Split series into groups that differ only in ``across``."""
    keys = [k for k in _varying(df) if k != across]
    if not keys:
        yield "", df
        return
    for vals, g in df.groupby(keys, dropna=False, sort=True):
        vals = vals if isinstance(vals, tuple) else (vals,)
        yield " ".join(f"{k}={_fmt(v)}" for k, v in zip(keys, vals)), g


def _k_agree(e, d):
    across = e["across"]
    conds = []
    if "factor" in e:
        conds.append(f"{e['column']} within a factor {e['factor']:g}"
                     f"{_dx_text(e.get('dx')) or ' at every common dx'}")
    if "slope_tol" in e:
        conds.append(f"slopes within {e['slope_tol']:g}")
    expected = f"across {across}: " + " and ".join(conds)
    sl, why = _slopes_of(d, e, e.get("select"))
    if sl.empty:
        return False, expected, why
    if across not in sl.columns:
        return False, expected, f"the tables have no column {across!r}"
    pts, _ = _points_of(d, {**e, "quantity": e["column"]}, e.get("select"))
    ok, parts = True, []
    for label, g in _groups(sl, across):
        label = label or "all"
        if g["series_id"].nunique() < 2:
            ok = False
            parts.append(f"{label}: only one series ({_fmt(g[across].iloc[0])})")
            continue
        bits = []
        if "factor" in e:
            gp = pts[pts["series_id"].isin(g["series_id"])]
            gp = gp.assign(k=gp["dx"].map(_dxkey))
            table = gp.pivot_table(index="k", columns="series_id", values="value",
                                   aggfunc="first", dropna=False)
            marks = gp.pivot_table(index="k", columns="series_id", values="mark",
                                   aggfunc="first", dropna=False)
            table = table.reindex(columns=g["series_id"].unique())
            marks = marks.reindex(index=table.index, columns=table.columns)
            present = marks.notna().all(axis=1)
            noisy = (marks == "roundoff").any(axis=1)
            rows = table[present & ~noisy]
            if rows.empty:
                ok = False
                bits.append("no common dx outside round-off")
            else:
                vals = rows.to_numpy(dtype=float)
                with np.errstate(divide="ignore", invalid="ignore"):
                    ratio = np.nanmax(vals, axis=1) / np.nanmin(vals, axis=1)
                ratio[~np.isfinite(vals).all(axis=1)] = np.nan
                if np.isnan(ratio).any():
                    ok = False
                    bits.append(f"NaN at {int(np.isnan(ratio).sum())} of {ratio.size} dx")
                worst = np.nanmax(ratio) if np.isfinite(ratio).any() else math.nan
                ok &= bool(math.isfinite(worst) and worst <= e["factor"])
                skipped = f", {int(noisy.sum())} round-off dx left out" if noisy.any() else ""
                bits.append(f"max ratio {worst:.3g} over {ratio.size} dx{skipped}")
        if "slope_tol" in e:
            s = g["slope"].to_numpy(dtype=float)
            if not np.isfinite(s).all():
                ok = False
                bad = g[~np.isfinite(s)]
                bits.append("no slope for " + ", ".join(
                    f"{_fmt(r[across])} ({r['reason']})" for _, r in bad.iterrows()))
            if np.isfinite(s).any():
                spread = np.nanmax(s) - np.nanmin(s)
                ok &= bool(np.isfinite(s).all() and spread <= e["slope_tol"])
                bits.append(f"slopes {np.nanmin(s):.3f}..{np.nanmax(s):.3f} (spread {spread:.3f})")
        parts.append(f"{label}: " + ", ".join(bits))
    return ok, expected, _join(parts)


def _k_best(e, d):
    across, want, q = e["across"], e["expected"], e["quantity"]
    slope_q = q in ("slope", "slope_all")
    expected = (f"{across} = {_fmt(want)} has the highest {q}" if slope_q else
                f"{across} = {_fmt(want)} has the lowest {q}"
                f"{_dx_text(e.get('dx')) or ' at every common dx'}")
    if slope_q:
        df, why = _slopes_of(d, e, e.get("select"))
    else:
        df, why = _points_of(d, e, e.get("select"))
    if df.empty:
        return False, expected, why
    if across not in df.columns:
        return False, expected, f"the tables have no column {across!r}"
    ok, parts = True, []
    for label, g in _groups(df, across):
        label = f"{label}: " if label else ""
        if not _match(g[across], want).any():
            ok = False
            parts.append(f"{label}no series with {across} = {_fmt(want)}")
            continue
        if slope_q:
            s = g["slope_all" if q == "slope_all" else "slope"].to_numpy(dtype=float)
            s = np.where(np.isfinite(s), s, -np.inf)
            i = int(np.argmax(s))
            winner = g.iloc[i][across]
            good = bool(_match(pd.Series([winner]), want)[0]) and math.isfinite(s[i])
            use = "all" if q == "slope_all" else "fit"
            ranking = ", ".join(f"{_fmt(r[across])}: {_slope_text(r, use)}"
                                for _, r in g.sort_values(across).iterrows())
            parts.append(f"{label}best {across} = {_fmt(winner)} ({ranking})")
        else:
            g = g.assign(k=g["dx"].map(_dxkey))
            table = g.pivot_table(index="k", columns=across, values=_qvalue(e), aggfunc="first",
                                  dropna=False)
            counts = g.groupby("k")["series_id"].nunique()
            table = table.loc[counts.index[counts == g["series_id"].nunique()]]
            good = not table.empty
            lost = []
            for k, r in table.iterrows():
                vals = r.to_numpy(dtype=float)
                vals = np.where(np.isfinite(vals), vals, np.inf)
                winner = r.index[int(np.argmin(vals))]
                if not _match(pd.Series([winner]), want)[0]:
                    good = False
                    lost.append(f"dx={k:g}: {across}={_fmt(winner)}")
            parts.append(f"{label}best at {table.shape[0] - len(lost)} of {table.shape[0]} "
                         f"common dx" + (f"; lost {_join(lost, 3)}" if lost else ""))
        ok &= good
    return ok, expected, _join(parts)


_CHECKS = {"slope": _k_slope, "max_rmse": _k_max_rmse, "exact": _k_exact, "agree": _k_agree,
           "singular": _k_singular, "not_converge": _k_not_converge, "compare": _k_compare,
           "best": _k_best}
assert set(_CHECKS) == set(_SPEC)


# ------------------------------------------------------------------ running


_COLUMNS = ["scene", "id", "claim", "kind", "expected", "measured", "verdict", "status", "note"]


def evaluate(cases: pd.DataFrame, scenes: list[dict]) -> pd.DataFrame:
    """Check the expectations of ``scenes`` (manifest entries) against a cases table."""
    checks = [(i, scene, [validate_expectation(raw, f"scenes[{i}].expect[{j}]")
                          for j, raw in enumerate(scene.get("expect") or [])])
              for i, scene in enumerate(scenes)]
    # analyse only the scenes and error columns the claims look at
    columns = sorted({c for _, _, es in checks for e in es
                      for c in (e.get("column"), e.get("quantity")) if c in ERROR_COLUMNS}
                     & set(cases.columns))
    names = {scene.get("name") for _, scene, es in checks if es}
    used = cases[cases["scene"].isin(names)] if "scene" in cases.columns else cases
    points, slopes = analyse(used, columns) if columns and not used.empty else (
        pd.DataFrame(columns=["scene", "column"]), pd.DataFrame(columns=["scene", "column"]))
    rows = []
    for i, scene, expects in checks:
        name = scene.get("name")
        if not expects:
            continue
        sel = (lambda df: df[df["scene"] == name] if "scene" in df.columns else df)
        data = {"cases": sel(used), "points": sel(points), "slopes": sel(slopes)}
        for j, e in enumerate(expects):
            if data["cases"].empty:
                verdict, expected, measured = False, e["kind"], f"no cases for scene {name!r}"
            else:
                try:
                    verdict, expected, measured = _CHECKS[e["kind"]](e, data)
                except KeyError as exc:  # a column the table lacks
                    verdict, expected, measured = False, e["kind"], f"missing column {exc}"
            rows.append({"scene": name, "id": e.get("id") or f"{name}.{j}", "claim": e["claim"],
                         "kind": e["kind"], "expected": expected, "measured": measured,
                         "verdict": "pass" if verdict else "fail", "status": e["status"],
                         "note": e["note"]})
    return pd.DataFrame(rows, columns=_COLUMNS)


def check(results_dir) -> pd.DataFrame:
    """Check every ``expect`` entry of the manifest of ``results_dir`` against its cases.

    Returns one row per claim: scene, id, claim, kind, expected, measured, verdict
    ("pass"/"fail"), status and note.
    """
    root = Path(results_dir)
    manifest_path = root / "manifest.json"
    if not manifest_path.exists():
        from .errors import UserError

        raise UserError(f"{root}: no manifest.json; run `sphconv run` first")
    manifest = json.loads(manifest_path.read_text())
    return evaluate(read_cases(root), list(manifest.get("scenes") or []))


def format_check(df: pd.DataFrame, width: int = 100) -> str:
    """A readable report: one block per claim, then a summary line."""
    if df.empty:
        return "No claims to check (no [[scenes.expect]] tables in the study)."
    out = []
    wrap = lambda label, text: textwrap.fill(  # noqa: E731
        str(text), width=width, initial_indent=f"    {label:<9}",
        subsequent_indent=" " * 13, break_on_hyphens=False)
    for _, r in df.iterrows():
        status = "" if r["status"] == "reproduced" else f", recorded as {r['status']}"
        out.append(f"{r['verdict'].upper():<4}  {r['scene']} / {r['id']}  [{r['kind']}{status}]")
        out.append(wrap("claim", r["claim"]))
        out.append(wrap("expected", r["expected"]))
        out.append(wrap("measured", r["measured"]))
        if r["note"]:
            out.append(wrap("note", r["note"]))
        out.append("")
    n = len(df)
    fails = int((df["verdict"] == "fail").sum())
    counts = df["status"].value_counts()
    recorded = ", ".join(f"{counts.get(s, 0)} {s.replace('_', ' ')}" for s in STATUSES)
    out.append(f"{n} claims: {n - fails} pass, {fails} fail (as recorded: {recorded})")
    return "\n".join(out)


def markdown_report(df: pd.DataFrame) -> str:
    """The reproduction report: one row per claim (Markdown), then a summary line."""
    if df.empty:
        return "No claims in this study.\n"

    def cell(v):
        return str(v).replace("|", "\\|").replace("\n", " ")

    lines = ["| scene / id | the paper says | sphconv measured | holds | check |",
             "| --- | --- | --- | --- | --- |"]
    holds = {"reproduced": "yes", "partial": "in part", "not_reproduced": "no"}
    for _, r in df.iterrows():
        measured = cell(r["measured"])
        if r["note"]:
            measured += f" -- {cell(r['note'])}"
        lines.append(f"| {r['scene']} / {r['id']} | {cell(r['claim'])} | {measured} | "
                     f"{holds.get(r['status'], r['status'])} | {r['verdict']} |")
    n, fails = len(df), int((df["verdict"] == "fail").sum())
    lines += ["", f"{n} checks: {n - fails} pass, {fails} fail. \"holds\" is whether the paper's "
              "claim reproduces under sphconv's defaults; \"check\" is whether the measured "
              "behaviour is still what the config records."]
    return "\n".join(lines) + "\n"
