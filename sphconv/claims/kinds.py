"""The evaluation of each kind of expectation, and :func:`evaluate` / :func:`check`.

A kind is a function ``(e, d) -> (verdict, expected, measured)``: ``e`` the normalised
expectation (claims/schema.py), ``d`` the scene's ``{"cases", "points", "slopes"}``
tables; ``verdict`` is True when the check holds, ``expected`` says what was checked
and ``measured`` what the tables show.  :data:`CHECKS` maps every kind of
:data:`~sphconv.claims.schema.KINDS` to its function.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from sphconv.analysis.slopes import analyse
from sphconv.results.schema import ERROR_COLUMNS
from sphconv.results.store import read_cases, read_manifest
from sphconv.analysis.series import expand_layout_params
from sphconv.statuses import BROKEN_STATUSES
from sphconv.util import fmt_value as fmt
from sphconv.claims.cheapest import _k_cheapest
from sphconv.claims.schema import (KINDS, SLOPE_QUANTITIES, check_scene_expectations,
                                   validate_expectation)
from sphconv.claims.select import (case_rows, describe, dx_text, dxkey, fit, groups, join, match,
                     points_of, qvalue, slope_text, slopes_of, statuses, varying)

__all__ = ["CHECKS", "COLUMNS", "evaluate", "check"]


def _each_slope(e, d, expected, holds):
    """Judge every selected series by ``holds(slopes row)``; list each one's slope."""
    sl, why = slopes_of(d, e, e.get("select"))
    if sl.empty:
        return False, expected, why
    keys = varying(sl)
    ok, parts = True, []
    for _, r in sl.iterrows():
        ok &= bool(holds(r))
        parts.append(f"{describe(r, keys)}: {slope_text(r, e['use'])}")
    return ok, expected, join(parts)


def _k_slope(e, d):
    lo, hi = e["range"]
    expected = (f"{'95% interval of ' if e['ci'] else ''}{e['use']} slope of {e['column']} "
                f"in [{lo:g}, {hi:g}]")

    def holds(r):
        s, clo, chi = fit(r, e["use"])
        good = math.isfinite(s) and lo <= s <= hi
        return good and (not e["ci"] or (math.isfinite(clo) and lo <= clo and chi <= hi))
    return _each_slope(e, d, expected, holds)


def _k_not_converge(e, d):
    expected = (f"no convergence of {e['column']}: singular/non-finite/failed, or "
                f"{e['use']} slope < {e['below']:g}")

    def holds(r):
        s = fit(r, e["use"])[0]
        reason = str(r["reason"] or "")
        broken = any(reason.startswith(b) or f"; {b}" in reason for b in BROKEN_STATUSES)
        return broken or (math.isfinite(s) and s < e["below"])
    return _each_slope(e, d, expected, holds)


def _column_of_cases(e, d):
    """(rows, values of e's column, why-not): the selected cases at e's dx."""
    rows, why = case_rows(e, d)
    if rows.empty:
        return rows, None, why
    if e["column"] not in rows.columns:
        return rows, None, f"no column {e['column']!r} in the cases table"
    return rows, rows[e["column"]].to_numpy(dtype=float), ""


def _k_max_rmse(e, d):
    col = e["column"]
    expected = f"{col} <= {e['max']:g}{dx_text(e.get('dx'))} in every selected case"
    rows, v, why = _column_of_cases(e, d)
    if v is None:
        return False, expected, why
    bad = ~np.isfinite(v)
    worst = rows.iloc[int(np.nanargmax(np.where(bad, -np.inf, v)))] if (~bad).any() else None
    keys = varying(rows, ("dx",))
    measured = (f"max {col} {np.nanmax(v):.3g} ({describe(worst, keys)})"
                if worst is not None else "no finite value")
    if bad.any():
        measured += f"; {int(bad.sum())} of {len(v)} cases NaN ({statuses(rows[bad])})"
    ok = bool(not bad.any() and np.all(v <= e["max"]))
    return ok, expected, measured + f"; {len(v)} cases"


def _k_exact(e, d):
    col = e["column"]
    ff = e.get("floor_factor", 10.0 if "max" not in e else None)
    conds = []
    if "max" in e:
        conds.append(f"{col} <= {e['max']:g}")
    if ff is not None:
        conds.append(f"{col} <= {ff:g} x roundoff_floor")
    expected = " and ".join(conds) + f"{dx_text(e.get('dx'))} in every selected case"
    rows, v, why = _column_of_cases(e, d)
    if v is None:
        return False, expected, why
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
        parts.append(f"NaN in {int((~np.isfinite(v)).sum())} ({statuses(rows[~np.isfinite(v)])})")
    return bool(ok.all()), expected, "; ".join(parts)


def _k_singular(e, d):
    want = e["expected"]
    expected = (("every" if want else "no") + " selected case flagged singular"
                + dx_text(e.get("dx")))
    rows, why = case_rows(e, d)
    if rows.empty:
        return False, expected, why
    sing = rows["status"].astype(str).isin(("singular", "fallback")).to_numpy()
    measured = f"{int(sing.sum())} of {len(rows)} cases flagged singular ({statuses(rows)})"
    if "n_singular" in rows.columns and sing.any():
        measured += f"; up to {int(rows['n_singular'].max())} flagged particles"
    ok = bool(sing.all()) if want else bool(not sing.any())
    return ok, expected, measured


# ------------------------------------------------------------------ compare


def _compare_expected(e) -> str:
    q, rel, margin, by = e["quantity"], e["relation"], e["margin"], e["by"]
    sym = ">" if rel == "greater" else "<"
    if q in SLOPE_QUANTITIES:
        m = f" {'+' if rel == 'greater' else '-'} {margin:g}" if margin else ""
        expected = f"{q} of {e['column']}: a {sym} b{m}"
    else:
        m = f"{margin:g} x " if margin != 1 else ""
        expected = (f"{q}: a {sym} {m}b at every common dx{dx_text(e.get('dx'))}"
                    if rel == "greater" else
                    f"{q}: {m}a {sym} b at every common dx{dx_text(e.get('dx'))}")
    if by:
        expected += f", paired by {', '.join(by)}"
    return expected


def _compare_slopes(e, name, ra, rb):
    """(holds, text) of a slope comparison of the series rows ``ra`` and ``rb``."""
    rel, margin = e["relation"], e["margin"]
    use = "all" if e["quantity"] == "slope_all" else "fit"
    sa, sb = fit(ra, use)[0], fit(rb, use)[0]
    good = (math.isfinite(sa) and math.isfinite(sb)
            and (sa > sb + margin if rel == "greater" else sa < sb - margin))
    sym = ">" if rel == "greater" else "<"
    return good, (f"{name}: {sa:.3f} {sym} {sb:.3f}" if good else
                  f"{name}: {sa:.3f} vs {sb:.3f} FAILS")


def _compare_columns(e, name, ga, gb):
    """(holds, text) of a column comparison of the point rows ``ga`` and ``gb``."""
    rel, margin = e["relation"], e["margin"]
    va = ga.assign(k=ga["dx"].map(dxkey)).set_index("k")[qvalue(e)]
    vb = gb.assign(k=gb["dx"].map(dxkey)).set_index("k")[qvalue(e)]
    common = va.index.intersection(vb.index)
    if common.empty:
        return False, f"{name}: no common dx"
    x, y = va.loc[common].to_numpy(float), vb.loc[common].to_numpy(float)
    with np.errstate(invalid="ignore"):
        hold = (x > margin * y) if rel == "greater" else (x * margin < y)
    good = bool(np.all(hold))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = y / x if rel == "less" else x / y
    worst = np.nanmin(r) if np.isfinite(r).any() else math.nan
    return good, (f"{name}: worst ratio {worst:.3g} over {common.size} dx"
                  + ("" if good else f" ({int((~hold).sum())} dx fail)")
                  + _unstable_note(e, ga, gb, common))


def _unstable_note(e, ga, gb, common) -> str:
    """For a claim about time: how many of the compared points have unstable timings."""
    if e["quantity"] != "time_s" or "time_unstable" not in ga.columns:
        return ""
    n = sum(int(g.assign(k=g["dx"].map(dxkey)).set_index("k").loc[common, "time_unstable"]
                .astype(bool).sum()) for g in (ga, gb))
    return f"; {n} of {2 * common.size} timings unstable (IQR > 20% of median)" if n else ""


def _k_compare(e, d):
    by = e["by"]
    slope_q = e["quantity"] in SLOPE_QUANTITIES
    expected = _compare_expected(e)
    get = (lambda s: slopes_of(d, e, s)) if slope_q else (lambda s: points_of(d, e, s))
    a, why_a = get(e["a"])
    b, why_b = get(e["b"])
    if a.empty or b.empty:
        return False, expected, f"a: {why_a or 'ok'}; b: {why_b or 'ok'}"
    keys = varying(pd.concat([a, b]))
    ok, parts, pairs = True, [], 0
    for _, ga in a.groupby("series_id", sort=False):
        ra = ga.iloc[0]
        for _, gb in b.groupby("series_id", sort=False):
            rb = gb.iloc[0]
            if ra["series_id"] == rb["series_id"]:
                continue
            if any(fmt(ra[k]) != fmt(rb[k]) for k in by if k in ra and k in rb):
                continue
            pairs += 1
            name = f"{describe(ra, keys)} vs {describe(rb, keys)}"
            good, text = (_compare_slopes(e, name, ra, rb) if slope_q else
                          _compare_columns(e, name, ga, gb))
            parts.append(text)
            ok &= bool(good)
    if pairs == 0:
        return False, expected, "no (a, b) pairs" + (f" with equal {', '.join(by)}" if by else "")
    return ok, expected, join(parts)


# ------------------------------------------------------------------ agree


def _agree_factor(e, g, pts):
    """(holds, text): the ratio max/min of the group's column at every common dx."""
    gp = pts[pts["series_id"].isin(g["series_id"])]
    gp = gp.assign(k=gp["dx"].map(dxkey))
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
        return False, "no common dx outside round-off"
    vals = rows.to_numpy(dtype=float)
    finite = np.isfinite(vals).all(axis=1)
    ratio = np.full(vals.shape[0], np.nan)  # a row with a NaN has no ratio
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio[finite] = vals[finite].max(axis=1) / vals[finite].min(axis=1)
    ok, bits = True, []
    if np.isnan(ratio).any():
        ok = False
        bits.append(f"NaN at {int(np.isnan(ratio).sum())} of {ratio.size} dx")
    worst = np.nanmax(ratio) if np.isfinite(ratio).any() else math.nan
    ok &= bool(math.isfinite(worst) and worst <= e["factor"])
    skipped = f", {int(noisy.sum())} round-off dx left out" if noisy.any() else ""
    bits.append(f"max ratio {worst:.3g} over {ratio.size} dx{skipped}")
    return ok, ", ".join(bits)


def _agree_slopes(e, g):
    """(holds, text): the spread of the group's fitted slopes."""
    across = e["across"]
    s = g["slope"].to_numpy(dtype=float)
    ok, bits = True, []
    if not np.isfinite(s).all():
        ok = False
        bad = g[~np.isfinite(s)]
        bits.append("no slope for " + ", ".join(
            f"{fmt(r[across])} ({r['reason']})" for _, r in bad.iterrows()))
    if np.isfinite(s).any():
        spread = np.nanmax(s) - np.nanmin(s)
        ok &= bool(np.isfinite(s).all() and spread <= e["slope_tol"])
        bits.append(f"slopes {np.nanmin(s):.3f}..{np.nanmax(s):.3f} (spread {spread:.3f})")
    return ok, ", ".join(bits)


def _k_agree(e, d):
    across = e["across"]
    conds = []
    if "factor" in e:
        conds.append(f"{e['column']} within a factor {e['factor']:g}"
                     f"{dx_text(e.get('dx')) or ' at every common dx'}")
    if "slope_tol" in e:
        conds.append(f"slopes within {e['slope_tol']:g}")
    expected = f"across {across}: " + " and ".join(conds)
    sl, why = slopes_of(d, e, e.get("select"))
    if sl.empty:
        return False, expected, why
    if across not in sl.columns:
        return False, expected, f"the tables have no column {across!r}"
    pts, _ = points_of(d, {**e, "quantity": e["column"]}, e.get("select"))
    ok, parts = True, []
    for label, g in groups(sl, across):
        label = label or "all"
        if g["series_id"].nunique() < 2:
            ok = False
            parts.append(f"{label}: only one series ({fmt(g[across].iloc[0])})")
            continue
        checks = ([_agree_factor(e, g, pts)] if "factor" in e else []) + \
                 ([_agree_slopes(e, g)] if "slope_tol" in e else [])
        ok &= all(good for good, _ in checks)
        parts.append(f"{label}: " + ", ".join(text for _, text in checks if text))
    return ok, expected, join(parts)


# ------------------------------------------------------------------ best


def _best_slope(e, label, g):
    across, want, q = e["across"], e["expected"], e["quantity"]
    s = g["slope_all" if q == "slope_all" else "slope"].to_numpy(dtype=float)
    s = np.where(np.isfinite(s), s, -np.inf)
    i = int(np.argmax(s))
    winner = g.iloc[i][across]
    good = bool(match(pd.Series([winner]), want)[0]) and math.isfinite(s[i])
    use = "all" if q == "slope_all" else "fit"
    ranking = ", ".join(f"{fmt(r[across])}: {slope_text(r, use)}"
                        for _, r in g.sort_values(across).iterrows())
    return good, f"{label}best {across} = {fmt(winner)} ({ranking})"


def _best_column(e, label, g):
    across, want = e["across"], e["expected"]
    g = g.assign(k=g["dx"].map(dxkey))
    table = g.pivot_table(index="k", columns=across, values=qvalue(e), aggfunc="first",
                          dropna=False)
    counts = g.groupby("k")["series_id"].nunique()
    table = table.loc[counts.index[counts == g["series_id"].nunique()]]
    good = not table.empty
    lost = []
    for k, r in table.iterrows():
        vals = r.to_numpy(dtype=float)
        vals = np.where(np.isfinite(vals), vals, np.inf)
        winner = r.index[int(np.argmin(vals))]
        if not match(pd.Series([winner]), want)[0]:
            good = False
            lost.append(f"dx={k:g}: {across}={fmt(winner)}")
    return good, (f"{label}best at {table.shape[0] - len(lost)} of {table.shape[0]} "
                  f"common dx" + (f"; lost {join(lost, 3)}" if lost else ""))


def _k_best(e, d):
    across, want, q = e["across"], e["expected"], e["quantity"]
    slope_q = q in SLOPE_QUANTITIES
    expected = (f"{across} = {fmt(want)} has the highest {q}" if slope_q else
                f"{across} = {fmt(want)} has the lowest {q}"
                f"{dx_text(e.get('dx')) or ' at every common dx'}")
    df, why = (slopes_of if slope_q else points_of)(d, e, e.get("select"))
    if df.empty:
        return False, expected, why
    if across not in df.columns:
        return False, expected, f"the tables have no column {across!r}"
    ok, parts = True, []
    for label, g in groups(df, across):
        label = f"{label}: " if label else ""
        if not match(g[across], want).any():
            ok = False
            parts.append(f"{label}no series with {across} = {fmt(want)}")
            continue
        good, text = (_best_slope if slope_q else _best_column)(e, label, g)
        parts.append(text)
        ok &= good
    return ok, expected, join(parts)


CHECKS = {"slope": _k_slope, "max_rmse": _k_max_rmse, "exact": _k_exact, "agree": _k_agree,
          "singular": _k_singular, "not_converge": _k_not_converge, "compare": _k_compare,
          "best": _k_best, "cheapest": _k_cheapest}
assert tuple(CHECKS) == KINDS


# ------------------------------------------------------------------ running


#: The columns of the table :func:`evaluate` returns.
COLUMNS = ["scene", "id", "claim", "kind", "expected", "measured", "verdict", "status", "note"]


def _analysed(cases, checks):
    """(cases, points, slopes) of the scenes and error columns the claims look at."""
    columns = sorted({c for _, _, es in checks for e in es
                      for c in (e.get("column"), e.get("quantity")) if c in ERROR_COLUMNS}
                     & set(cases.columns))
    names = {scene.get("name") for _, scene, es in checks if es}
    used = cases[cases["scene"].isin(names)] if "scene" in cases.columns else cases
    points, slopes = analyse(used, columns) if columns and not used.empty else (
        pd.DataFrame(columns=["scene", "column"]), pd.DataFrame(columns=["scene", "column"]))
    return tuple(expand_layout_params(t) for t in (used, points, slopes))


def _judge(e, data, name):
    """(verdict, expected, measured) of one expectation on one scene's data."""
    if data["cases"].empty:
        return False, e["kind"], f"no cases for scene {name!r}"
    try:
        return CHECKS[e["kind"]](e, data)
    except KeyError as exc:  # a column the table lacks
        return False, e["kind"], f"missing column {exc}"


def evaluate(cases: pd.DataFrame, scenes: list[dict]) -> pd.DataFrame:
    """Check the expectations of ``scenes`` against a cases table.

    Parameters
    ----------
    cases : pandas.DataFrame
        The cases table of a run (one row per scene and case).
    scenes : list of dict
        Scene entries of a manifest: ``name`` and ``expect`` (a list of expectation
        tables, validated here with :func:`validate_expectation`).

    Returns
    -------
    pandas.DataFrame
        One row per expectation, columns :data:`COLUMNS`: scene, id (default
        ``<scene>.<index>``), claim, kind, expected, measured, verdict ("pass" or
        "fail"), status and note.  A scene without cases fails each of its claims.

    Raises
    ------
    ConfigError
        When an expectation is not valid.
    """
    checks = [(i, scene, [validate_expectation(raw, f"scenes[{i}].expect[{j}]")
                          for j, raw in enumerate(scene.get("expect") or [])])
              for i, scene in enumerate(scenes)]
    used, points, slopes = _analysed(cases, checks)
    rows = []
    for _, scene, expects in checks:
        name = scene.get("name")
        if not expects:
            continue
        sel = (lambda df: df[df["scene"] == name] if "scene" in df.columns else df)
        data = {"cases": sel(used), "points": sel(points), "slopes": sel(slopes)}
        for j, e in enumerate(expects):
            verdict, expected, measured = _judge(e, data, name)
            rows.append({"scene": name, "id": e.get("id") or f"{name}.{j}", "claim": e["claim"],
                         "kind": e["kind"], "expected": expected, "measured": measured,
                         "verdict": "pass" if verdict else "fail", "status": e["status"],
                         "note": e["note"]})
    return pd.DataFrame(rows, columns=COLUMNS)


def check(results_dir) -> pd.DataFrame:
    """Check every ``expect`` entry of the manifest of ``results_dir`` against its cases.

    Parameters
    ----------
    results_dir : str or path
        A finished run: manifest.json and the cases table.

    Returns
    -------
    pandas.DataFrame
        As :func:`evaluate`.

    Raises
    ------
    UserError
        When the manifest or the cases table is missing or unreadable.
    """
    root = Path(results_dir)
    manifest = read_manifest(root, check_scene_expectations)
    return evaluate(read_cases(root, manifest), list(manifest.get("scenes") or []))
