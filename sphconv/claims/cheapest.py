"""The claim kind ``cheapest``: which value of ``across`` reaches an error target most
cheaply (the verdict behind a line of ``cheapest.md``, see :mod:`sphconv.analysis.cheapest`).

``_k_cheapest(e, d)`` follows the contract of the kinds (claims/kinds.py): ``e`` the
normalised expectation, ``d`` the scene's ``{"cases", "points", "slopes"}`` tables;
it returns ``(verdict, expected, measured)``.

The rule: among the selected seed-aggregated points (``d["points"]`` of the claim's
error column) that are not broken (status singular, nonfinite or failed never count)
and have a finite error and time, those with error <= ``target`` reach it; the one
with the smallest ``time_s`` wins (ties: the smaller error).  The runner-up is the
fastest point that reaches the target with another value of ``across`` (the point the
verdict is decided against).  The claim holds when the winner's ``across`` value is
one of ``expected``, in every function the selection holds (each judged alone, as
cheapest.md does).  The ranking is marked unreliable as cheapest.md marks it: the
winner's timing is unstable (its sample IQR over 20% of the median), or the
runner-up's fastest sample is no slower than the winner's slowest.  A target no
point reaches fails, naming the smallest error reached.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from sphconv.analysis.cheapest import time_mark
from sphconv.statuses import BROKEN_STATUSES
from sphconv.util import fmt_time, fmt_value as fmt
from sphconv.claims.select import describe, join, match, points_of, statuses, varying

__all__ = ["UNRELIABLE"]

#: What each time mark of sphconv.analysis.cheapest says about a ranking, in a verdict's words.
UNRELIABLE = {
    "*": "ranking unreliable: the winner's timing is unstable (IQR > 20% of median)",
    "~": "ranking unreliable: the runner-up's fastest sample is no slower than the "
         "winner's slowest",
}


def _point_text(r, keys, column) -> str:
    """'rk1 eta=2 dx=0.0125 N=161 time 1.2 ms (rmse 3.1e-07)'."""
    n = r.get("n_particles", math.nan)
    n_text = f"{int(n)}" if isinstance(n, (int, float, np.number)) and math.isfinite(n) else "-"
    return (f"{describe(r, keys)} dx={float(r['dx']):.4g} N={n_text} time "
            f"{fmt_time(float(r['time_s']))} ({column} {float(r['value']):.3g})")


def _judge_group(e, g, keys) -> tuple[bool, str]:
    """(holds, text) of one group of points (one function)."""
    across, target, column = e["across"], e["target"], e["column"]
    ok = g[~g["status"].astype(str).isin(BROKEN_STATUSES)
           & np.isfinite(g["value"].to_numpy(dtype=float))
           & np.isfinite(g["time_s"].to_numpy(dtype=float))]
    if ok.empty:
        return False, f"no point with a finite {column} and time ({statuses(g)})"
    hit = ok[ok["value"].to_numpy(dtype=float) <= target]
    if hit.empty:
        best = ok.iloc[int(np.argmin(ok["value"].to_numpy(dtype=float)))]
        return False, (f"no point reaches {column} <= {target:.3g}; the smallest reached is "
                       f"{float(best['value']):.3g} ({_point_text(best, keys, column)})")
    ranked = hit.sort_values(["time_s", "value"], kind="stable")
    win = ranked.iloc[0]
    others = ranked[~match(ranked[across], win[across])]
    runner = others.iloc[0] if not others.empty else None
    good = bool(match(pd.Series([win[across]]), e["expected"])[0])
    text = (f"cheapest {across} = {fmt(win[across])}: {_point_text(win, keys, column)}; "
            + (f"runner-up {across} = {fmt(runner[across])}: "
               f"{_point_text(runner, keys, column)}" if runner is not None else
               f"no other {across} reaches it")
            + f"; {len(hit)} of {len(ok)} points reach it")
    mark = time_mark(win, runner)
    if mark:
        text += f"; {UNRELIABLE[mark]}"
    return good, text


def _k_cheapest(e, d):
    across, want = e["across"], e["expected"]
    expected = (f"{across} = {fmt(want)} reaches {e['column']} <= {e['target']:.3g} at the "
                f"smallest time_s")
    pts, why = points_of(d, e, e.get("select"))
    if pts.empty:
        return False, expected, why
    if across not in pts.columns:
        return False, expected, f"the tables have no column {across!r}"
    keys = [k for k in varying(pts, (across,)) if k not in ("function", "dx")]
    split = "function" in pts.columns and pts["function"].nunique() > 1
    parts, ok = [], True
    for label, g in (pts.groupby("function", sort=True) if split else [("", pts)]):
        good, text = _judge_group(e, g, keys)
        ok &= good
        parts.append(f"{label}: {text}" if label else text)
    return ok, expected, join(parts)
