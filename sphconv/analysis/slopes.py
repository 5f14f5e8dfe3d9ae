"""Observed order of accuracy and work-precision fronts (the cheapest table: sphconv.analysis.cheapest;
all the tables written at once: sphconv.analysis.write).

Everything here reads the tidy ``cases`` table that ``sphconv run`` writes (one row
per scene and case) and returns new tables; nothing is drawn.  sphconv.plots.draw and
sphconv.claims consume the tables written by :func:`write_slopes`.

Series and points
-----------------
A *series* is the set of rows that agree on every key in :data:`SERIES_KEYS`
(scene, function, method, kernel, kappa, eta, layout, layout_params, volumes, a,
b, cond_limit, and the singular policy ``singular``; keys a table lacks are
skipped): everything but the resolution (dx, n_particles, h), the seed, timings and
errors.  Within a series the rows of one dx (one per seed) form a *point*:
its ``value`` is the geometric mean of the error column over the seeds, with the
spread kept as ``value_min``/``value_max``; its ``time_s`` is the median of the
seeds' medians; its ``status`` is the worst of the seeds' statuses in the order of
``sphconv.statuses.STATUSES`` (roundoff before ok: one seed above the floor keeps the
point out of the round-off regime; "fallback" is finite and fitted like "ok", so the
slope then describes the method with its fallback).

Each point gets a ``mark``:

* ``used``           inside the fit window;
* ``roundoff``       in the round-off regime: its error is at most
  :data:`ROUNDOFF_FACTOR` (10) times the case's ``roundoff_floor`` (the same rule
  the engine uses for status "roundoff"), or the engine said "roundoff", or the
  error is exactly 0; and every point finer than the coarsest such point, because
  round-off only grows as dx shrinks (the floor goes like 1/h) while the
  truncation error falls, so once a series reaches the floor it stays there; and
  the points next to it that rule 3a leaves out;
* ``preasymptotic``  a coarse level dropped because the local slopes were still
  drifting (rule 3b);
* ``singular`` / ``nonfinite`` / ``failed``  the point's status: some particle was
  flagged, a non-finite value appeared, or the case raised;
* ``undefined``      status fine but the error column is NaN (e.g. rmse_interior
  when no particle's support fits in the domain, the box);
* ``no_fit``         a valid point of a series that gets no slope (because another
  of its points is singular, or too few points remain).

Fitting rule
------------
1. A series with any singular, non-finite or failed point gets no slope (NaN)
   and a ``reason`` naming the status and the dx levels; an incomplete series
   would give a slope that describes only the levels that happened to work.
2. Round-off points are left out.  If nothing else is left the reason is
   "round-off": the method reproduces the function to machine precision.
3. Drift trimming, with the remaining points ordered coarse to fine, their
   successive local slopes ``s_1, s_2, ...`` and the tolerance
   ``tol = max(PREASYMPTOTIC_ABS_TOL, PREASYMPTOTIC_REL_TOL * |median|)`` (0.25 in
   slope units, or 10% of the slope for high orders), never leaving fewer than
   :data:`MIN_FIT_POINTS` points:

   a. next to round-off: if the series reaches the round-off regime, drop the
      finest remaining point (marked ``roundoff``) while its local slope differs
      from the median of the coarser ones by more than ``tol``; the 10x rule
      leaves points whose error is still a few percent round-off, and they bend
      the last local slope.  The fine end is never trimmed otherwise: it is the
      asymptotic regime the slope is about.
   b. pre-asymptotic: drop the coarsest point (marked ``preasymptotic``) while its
      local slope ``s_1`` differs from the median of the finer ones by more than
      ``tol``.
4. Least squares of log(value) on log(dx) over what is left gives ``slope``,
   ``intercept`` (value ~ exp(intercept) * dx^slope), the slope's standard error
   and its 95% interval from Student's t with n - 2 degrees of freedom (two points
   give a slope but no interval).  ``slope_all`` is the same fit over every valid
   point with a positive error (round-off and pre-asymptotic included), kept beside
   it so a reader can see what the window changed.

Work precision
--------------
:func:`fit_points` marks the Pareto front (column ``on_front``) of (time_s, value) per scene and
function (errors of different functions are not comparable): a point is on the
front unless another point is at least as fast and at least as accurate, and
strictly better in one of the two.  Singular, non-finite and failed points are
never on the front.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from sphconv.results.schema import ERROR_COLUMNS, SERIES_KEYS  # declared with the columns, pandas-free
from sphconv.statuses import BROKEN_STATUSES, ROUNDOFF_FACTOR, STATUSES, status_rank
from sphconv.analysis.stats import fit_loglog
from sphconv.results.store import read_cases, write_table
from sphconv.util import fmt_value

__all__ = [
    "MIN_FIT_POINTS", "PREASYMPTOTIC_ABS_TOL", "PREASYMPTOTIC_REL_TOL",
    "series_keys", "aggregate_seeds", "analyse", "fit_points", "slopes", "write_slopes",
    "write_points_and_slopes",
]

#: Fewest points the pre-asymptotic trimming leaves (three give a slope with an interval).
MIN_FIT_POINTS = 3
#: A coarse local slope further than this from the median of the finer ones is pre-asymptotic.
PREASYMPTOTIC_ABS_TOL = 0.25
#: ... or further than this fraction of that median, for high orders (0.1 * 6 = 0.6).
PREASYMPTOTIC_REL_TOL = 0.10
#: Rank of each status, 0 best (a table's unknown or missing status counts as "ok").
_RANK = {s: status_rank(s) for s in STATUSES}


# ------------------------------------------------------------------ tables


def series_keys(df: pd.DataFrame) -> list[str]:
    """The series keys present in ``df`` (synthetic tables may leave some out)."""
    return [k for k in SERIES_KEYS if k in df.columns]


def _series_id(keys, values) -> str:
    # 12 digits: two dx or eta values of a study never print alike
    return "; ".join(f"{k}={fmt_value(v, 12)}" for k, v in zip(keys, values))


def _num(df: pd.DataFrame, name: str, default=math.nan) -> np.ndarray:
    if name in df.columns:
        return pd.to_numeric(df[name], errors="coerce").to_numpy(dtype=float)
    return np.full(len(df), default, dtype=float)


def aggregate_seeds(cases: pd.DataFrame, column: str = "rmse") -> pd.DataFrame:
    """One row per (series, dx): the seeds of ``column`` aggregated as described above.

    Rows come sorted by series, and within a series from the coarsest dx to the finest.
    """
    keys = series_keys(cases)
    if column not in cases.columns:
        raise KeyError(f"column {column!r} is not in the cases table")
    if cases.empty:
        return pd.DataFrame(columns=[*keys, "series_id", "column", "dx", "value"])
    v = _num(cases, column)
    status = (cases["status"].astype(str) if "status" in cases.columns
              else pd.Series("ok", index=cases.index))
    rank = status.map(_RANK).fillna(_RANK["ok"]).astype(int)
    with np.errstate(divide="ignore", invalid="ignore"):
        work = pd.DataFrame({
            **{k: cases[k].to_numpy() for k in keys},
            "dx": _num(cases, "dx"),
            "_bad": ~np.isfinite(v) | (v < 0), "_zero": v == 0,
            "_log": np.log(np.where(v > 0, v, 1.0)),
            "_v": np.where(np.isfinite(v), v, np.nan),
            "_rank": rank.to_numpy(), "_roundoff": (status == "roundoff").to_numpy(),
            "n_particles": _num(cases, "n_particles"), "h": _num(cases, "h"),
            "roundoff_floor": _num(cases, "roundoff_floor"), "time_s": _num(cases, "time_s"),
            "time_min_s": _num(cases, "time_min_s"), "time_max_s": _num(cases, "time_max_s"),
            "time_unstable": _num(cases, "time_unstable", 0.0),
            "threads": _num(cases, "threads", 1.0),
            "n_singular": _num(cases, "n_singular", 0.0),
            "n_nonfinite": _num(cases, "n_nonfinite", 0.0),
            "n_fixed": _num(cases, "n_fixed", 0.0),
        })
    g = work.groupby([*keys, "dx"], dropna=False, sort=True)
    agg = g.agg(
        _bad=("_bad", "any"), _zero=("_zero", "any"), _log=("_log", "mean"),
        value_min=("_v", "min"), value_max=("_v", "max"), seeds=("_v", "size"),
        _rank=("_rank", "max"), engine_roundoff=("_roundoff", "all"),
        n_particles=("n_particles", "median"), h=("h", "mean"),
        roundoff_floor=("roundoff_floor", "max"), time_s=("time_s", "median"),
        time_min_s=("time_min_s", "min"), time_max_s=("time_max_s", "max"),
        time_unstable=("time_unstable", "max"), threads=("threads", "max"),
        n_singular=("n_singular", "sum"), n_nonfinite=("n_nonfinite", "sum"),
        n_fixed=("n_fixed", "sum"),
    ).reset_index()
    value = np.exp(agg["_log"].to_numpy())
    value[agg["_zero"].to_numpy()] = 0.0
    value[agg["_bad"].to_numpy()] = math.nan
    agg.insert(len(keys), "series_id", [_series_id(keys, t) for t in
                                        agg[keys].itertuples(index=False, name=None)])
    agg.insert(len(keys) + 1, "column", column)
    agg["value"] = value
    agg["status"] = [STATUSES[r] for r in agg["_rank"]]
    agg["time_unstable"] = agg["time_unstable"].fillna(0).astype(bool)
    agg["threads"] = agg["threads"].fillna(1).astype(int)
    for c in ("n_singular", "n_nonfinite", "n_fixed", "seeds"):
        agg[c] = agg[c].astype(int)
    agg["message"] = ""
    broken = status.isin(BROKEN_STATUSES)
    if broken.any() and "message" in cases.columns:
        gid = g.ngroup().to_numpy()
        for i, m in zip(gid[broken.to_numpy()], cases.loc[broken, "message"].astype(str)):
            if m and m != "nan" and not agg.at[i, "message"]:
                agg.at[i, "message"] = m
    agg = agg.drop(columns=["_bad", "_zero", "_log", "_rank"])
    # series contiguous, coarse to fine within each
    order = np.lexsort((-agg["dx"].to_numpy(), pd.factorize(agg["series_id"])[0]))
    return agg.iloc[order].reset_index(drop=True)


def _local_slopes(dx: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Slope between each point and the previous (coarser) one; NaN for the first."""
    out = np.full(dx.size, math.nan)
    if dx.size > 1:
        with np.errstate(divide="ignore", invalid="ignore"):
            out[1:] = np.log(v[:-1] / v[1:]) / np.log(dx[:-1] / dx[1:])
    out[~np.isfinite(out)] = math.nan
    return out


def _dx_list(dx) -> str:
    dx = sorted(dx, reverse=True)
    shown = ", ".join(f"{d:.4g}" for d in dx[:4])
    return shown + (", ..." if len(dx) > 4 else "")


def _analyse_series(dx, v, floor, status, engine_roundoff, messages, seeds):
    """Mark the points of one series (arrays sorted coarse to fine) and fit its slope.

    Returns ``(mark, local_slope, fields)``: two arrays over the points and the
    slope-table fields of the series.
    """
    broken = np.isin(status, BROKEN_STATUSES)
    valid = ~broken & np.isfinite(v) & (v >= 0)
    mark = np.where(broken, status, np.where(valid, "used", "undefined")).astype(object)

    with np.errstate(invalid="ignore"):
        near_floor = np.isfinite(floor) & (v <= ROUNDOFF_FACTOR * floor)
    roundoff = valid & (near_floor | (v == 0) | engine_roundoff)
    if roundoff.any():
        first = int(np.flatnonzero(roundoff)[0])
        roundoff[first:] |= valid[first:]
    mark[roundoff] = "roundoff"

    positive = valid & (v > 0)
    local = np.full(dx.size, math.nan)
    idx = np.flatnonzero(positive)
    local[idx] = _local_slopes(dx[idx], v[idx])

    cand = np.flatnonzero(valid & ~roundoff)
    reason = _no_fit_reason(dx, status, messages, broken, cand.size, bool(roundoff.any()))
    if not reason:
        # points next to the round-off regime whose local slope has already bent away
        # from the others are contaminated by round-off: leave them out as round-off too
        if roundoff.any():
            cand = _trim(dx, v, cand, mark, fine_end=True)
        cand = _trim(dx, v, cand, mark, fine_end=False)  # the pre-asymptotic coarse end
    else:
        mark[valid & ~roundoff] = "no_fit"
    return mark.astype(str), local, _series_fields(dx, v, mark, cand, reason, broken, valid,
                                                   positive, local[idx][1:], seeds)


def _no_fit_reason(dx, status, messages, broken, n_cand: int, any_roundoff: bool) -> str:
    """Why a series gets no slope (rules 1 and 2 of the module docstring), or ""."""
    if broken.any():
        parts = []
        for st in BROKEN_STATUSES:
            where = dx[status == st]
            if where.size:
                parts.append(f"{st} at dx={_dx_list(where)}")
        msgs = [m for m in messages[broken] if m]
        return "; ".join(parts) + (f" ({msgs[0]})" if msgs and "failed" in status else "")
    if n_cand == 0:
        return "round-off" if any_roundoff else "no finite error"
    if n_cand < 2:
        return "too few points outside round-off (1)" if any_roundoff else "too few points (1)"
    return ""


def _trim(dx, v, cand, mark, *, fine_end: bool):
    """Rule 3: drop points from one end of ``cand`` while that end's local slope is
    further than the tolerance from the median of the others; marks them in ``mark``
    ("roundoff" at the fine end, "preasymptotic" at the coarse one) and returns what
    is left, never fewer than MIN_FIT_POINTS."""
    while cand.size > MIN_FIT_POINTS:
        s = _local_slopes(dx[cand], v[cand])[1:]
        end, rest = (s[-1], s[:-1]) if fine_end else (s[0], s[1:])
        med = float(np.nanmedian(rest)) if np.isfinite(rest).any() else math.nan
        if not (math.isfinite(end) and math.isfinite(med)):
            break
        if abs(end - med) <= max(PREASYMPTOTIC_ABS_TOL, PREASYMPTOTIC_REL_TOL * abs(med)):
            break
        if fine_end:
            mark[cand[-1]] = "roundoff"
            cand = cand[:-1]
        else:
            mark[cand[0]] = "preasymptotic"
            cand = cand[1:]
    return cand


def _series_fields(dx, v, mark, cand, reason, broken, valid, positive, local, seeds) -> dict:
    """The slope-table fields of one series (rule 4: the fits and the counts)."""
    fit = fit_loglog(dx[cand], v[cand]) if not reason else fit_loglog([], [])
    fit_all = fit_loglog(dx[positive], v[positive]) if not broken.any() else fit_loglog([], [])
    finest_valid = np.flatnonzero(valid)
    return {
        "slope": fit["slope"], "stderr": fit["stderr"],
        "ci_low": fit["ci_low"], "ci_high": fit["ci_high"], "intercept": fit["intercept"],
        "n_points": int(cand.size) if not reason else 0,
        "dx_min": float(dx[cand].min()) if not reason else math.nan,
        "dx_max": float(dx[cand].max()) if not reason else math.nan,
        "slope_all": fit_all["slope"], "stderr_all": fit_all["stderr"],
        "ci_low_all": fit_all["ci_low"], "ci_high_all": fit_all["ci_high"],
        "n_all": int(fit_all["n"]),
        "local_slopes": json.dumps([None if math.isnan(s) else round(float(s), 6)
                                    for s in local]),
        "n_levels": int(dx.size),
        "n_used": int(np.count_nonzero(mark == "used")),
        "n_roundoff": int(np.count_nonzero(mark == "roundoff")),
        "n_preasymptotic": int(np.count_nonzero(mark == "preasymptotic")),
        "n_broken": int(np.count_nonzero(broken)),
        "n_undefined": int(np.count_nonzero(mark == "undefined")),
        "seeds": int(seeds.max()),
        "dx_finest": float(dx[finest_valid[-1]]) if finest_valid.size else math.nan,
        "value_finest": float(v[finest_valid[-1]]) if finest_valid.size else math.nan,
        "reason": reason,
    }


def _pareto(points: pd.DataFrame) -> np.ndarray:
    """on_front flags (see module docstring) for the points of one scene and function."""
    t = points["time_s"].to_numpy(dtype=float)
    v = points["value"].to_numpy(dtype=float)
    ok = (np.isfinite(t) & np.isfinite(v) & (v >= 0)
          & ~points["status"].astype(str).isin(BROKEN_STATUSES).to_numpy())
    on = np.zeros(t.size, dtype=bool)
    i_ok = np.flatnonzero(ok)
    if i_ok.size:
        tt, vv = t[i_ok][:, None], v[i_ok][:, None]
        dominated = ((tt.T <= tt) & (vv.T <= vv) & ((tt.T < tt) | (vv.T < vv))).any(axis=1)
        on[i_ok] = ~dominated
    return on


def analyse(cases: pd.DataFrame, columns=None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Points and slopes (long format, a ``column`` column) for each error column.

    ``columns`` defaults to every column of :data:`ERROR_COLUMNS` present in ``cases``.
    """
    if columns is None:
        columns = [c for c in ERROR_COLUMNS if c in cases.columns]
    elif isinstance(columns, str):
        columns = [columns]
    all_pts, all_rows = [], []
    for column in columns:
        pts = aggregate_seeds(cases, column)
        if pts.empty:
            continue
        keys = series_keys(pts)
        sid = pts["series_id"].to_numpy()
        starts = np.flatnonzero(np.r_[True, sid[1:] != sid[:-1]])
        stops = np.r_[starts[1:], sid.size]
        arrays = (pts["dx"].to_numpy(dtype=float), pts["value"].to_numpy(dtype=float),
                  pts["roundoff_floor"].to_numpy(dtype=float),
                  pts["status"].astype(str).to_numpy(),
                  pts["engine_roundoff"].to_numpy(dtype=bool),
                  pts["message"].astype(str).to_numpy(), pts["seeds"].to_numpy())
        mark = np.empty(sid.size, dtype=object)
        local = np.full(sid.size, math.nan)
        key_rows = pts[keys].iloc[starts].to_dict("records")
        for i0, i1, krow in zip(starts, stops, key_rows):
            m, loc, fields = _analyse_series(*(a[i0:i1] for a in arrays))
            mark[i0:i1] = m
            local[i0:i1] = loc
            all_rows.append({**krow, "series_id": sid[i0], "column": column, **fields})
        pts["mark"] = mark.astype(str)
        pts["local_slope"] = local
        pts["on_front"] = False
        group = [k for k in ("scene", "function") if k in pts.columns]
        if group:
            for _, g in pts.groupby(group, dropna=False, sort=False):
                pts.loc[g.index, "on_front"] = _pareto(g)
        else:
            pts["on_front"] = _pareto(pts)
        all_pts.append(pts)
    points = pd.concat(all_pts, ignore_index=True) if all_pts else pd.DataFrame()
    return points, pd.DataFrame(all_rows)


def fit_points(cases: pd.DataFrame, column: str = "rmse") -> pd.DataFrame:
    """Per-point table of one error column, each point marked (see module docstring)."""
    return analyse(cases, [column])[0]


def slopes(cases: pd.DataFrame, column: str = "rmse") -> pd.DataFrame:
    """Observed order of accuracy of every series for one error column."""
    return analyse(cases, [column])[1]


# ------------------------------------------------------------------ writing


def write_slopes(results_dir, columns=None, cases: pd.DataFrame | None = None) -> list[Path]:
    """Write slopes.{parquet,csv} and points.{parquet,csv} beside the cases table.

    Both are long tables with a ``column`` column: one slope row per series and error
    column, one point row per series, dx and error column (marks and Pareto flags
    included).  ``cases`` defaults to the folder's cases table.  Returns the paths
    written.
    """
    return write_points_and_slopes(Path(results_dir), *analyse(
        read_cases(results_dir) if cases is None else cases, columns))


def write_points_and_slopes(root: Path, points, slope_rows) -> list[Path]:
    """Write the tables :func:`analyse` returned (``points``, ``slope_rows``) as
    slopes.{parquet,csv} and points.{parquet,csv} in ``root``; returns the paths."""
    return write_table(slope_rows, root, "slopes") + write_table(points, root, "points")
