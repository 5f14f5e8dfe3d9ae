"""The cheapest-method table (``cheapest.md``): per scene, function and error target,
the fastest point reaching it, with the reliability of that ranking by time marked.

Points come from ``sphconv.analysis.slopes`` (seed-aggregated, with the statuses and timing
columns); a winner whose timing is unstable (``sphconv.timing``) is marked ``*``, one
whose fastest-to-slowest sample range the runner-up's fastest sample reaches ``~``,
each with a footnote under the table.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from sphconv.analysis.series import key_text
from sphconv.analysis.slopes import fit_points, series_keys
from sphconv.particles import describe_layout_params
from sphconv.statuses import BROKEN_STATUSES
from sphconv.util import fmt_time, fmt_value

__all__ = ["cheapest_table", "TIME_MARKS", "time_mark"]



def cheapest_table(cases: pd.DataFrame | None, targets=(1e-2, 1e-4, 1e-6, 1e-8),
                   column: str = "rmse", points: pd.DataFrame | None = None) -> str:
    """Markdown: for each scene (and function) and error target, the fastest point reaching it.

    When some point has ``dim`` other than 1 (an nD study, which may mix 2D and 3D
    scenes), a ``dim`` column follows the scene and the rows are grouped by it too; a
    1D table reads as before.

    A point reaches a target when its seed-aggregated ``column`` is at most the target;
    among those the smallest ``time_s`` wins (ties: the smaller error).  Singular,
    non-finite and failed points never count.  A target nobody reaches says so, with
    the smallest error the scene did reach.  ``points`` (the long points table of
    :func:`analyse`, already computed) saves analysing ``cases`` again.  A winner whose
    timing is unstable (``sphconv.timing``), or whose time is within the spread of the
    runner-up's, is marked, with a footnote: the ranking by time is then not reliable.
    """
    pts = (fit_points(cases, column) if points is None
           else points[points["column"] == column].reset_index(drop=True))
    if pts.empty:
        return f"_No cases with a {column} column._\n"
    nd = "dim" in pts.columns and bool((pd.to_numeric(pts["dim"], errors="coerce")
                                         .fillna(1) != 1).any())
    shown = ("scene", "method", "eta", "function", *(("dim",) if nd else ()))
    keys = [k for k in series_keys(pts) if k not in shown]
    ok = pts[~pts["status"].isin(BROKEN_STATUSES) & np.isfinite(pts["value"])
             & np.isfinite(pts["time_s"])]
    dim_head, dim_rule = ("dim | ", "---|") if nd else ("", "")
    lines = [f"| scene | {dim_head}function | target {column} | method | eta | variant | dx | "
             f"N | {column} | time | threads |",
             f"|---|{dim_rule}---|---|---|---|---|---|---|---|---|---|"]
    marks = set()
    group = [k for k in ("scene", "dim", "function") if k in pts.columns
             and (k != "dim" or nd)]
    for gvals, g in pts.groupby(group, dropna=False, sort=True):
        gvals = gvals if isinstance(gvals, tuple) else (gvals,)
        scene = gvals[0] if "scene" in group else ""
        if nd:  # a study may mix 1D, 2D and 3D scenes: say which each row is
            d = pd.to_numeric(gvals[group.index("dim")], errors="coerce")
            scene = f"{scene} | {int(d) if d == d else '-'}"
        func = gvals[group.index("function")] if "function" in group else ""
        gok = ok.loc[ok.index.intersection(g.index)]
        varying = [k for k in keys if g[k].nunique(dropna=False) > 1]
        for target in targets:
            hit = gok[gok["value"] <= target]
            if hit.empty:
                best = gok["value"].min() if not gok.empty else math.nan
                lines.append(f"| {scene} | {func} | {target:.0e} | not reached "
                             f"(best {best:.3g}) | | | | | | | |")
                continue
            ranked = hit.sort_values(["time_s", "value"])
            r = ranked.iloc[0]
            mark = time_mark(r, ranked.iloc[1] if len(ranked) > 1 else None)
            marks.add(mark)
            variant = ", ".join(describe_layout_params(r[k]) if k == "layout_params"
                                else f"{k}={key_text(k, r[k])}" if k == "box"
                                else f"{k}={fmt_value(r[k], 12)}" for k in varying)
            eta = fmt_value(r["eta"], 12) if "eta" in r else ""
            n = f"{int(r['n_particles'])}" if math.isfinite(r["n_particles"]) else "-"
            lines.append(f"| {scene} | {func} | {target:.0e} | {r.get('method', '')} | {eta} | "
                         f"{variant} | {r['dx']:.4g} | {n} | {r['value']:.3g} | "
                         f"{fmt_time(float(r['time_s']))}{mark} | {r.get('threads', '')} |")
    notes = [f"\n{m} {TIME_MARKS[m]}" for m in sorted(marks) if m]
    return "\n".join(lines) + "\n" + "".join(notes) + ("\n" if notes else "")


#: Footnotes of the cheapest table's time marks.
TIME_MARKS = {
    "*": "unstable timing: the spread (IQR) of its samples exceeds 20% of the median "
         "(sphconv.timing); the ranking by time is not reliable.",
    "~": "the runner-up's fastest sample is no slower than this one's slowest: the two "
         "are not told apart by time.",
}


def time_mark(best, runner_up) -> str:
    """"*" for an unstable winner, "~" for one whose sample range the runner-up's reaches."""
    if bool(best.get("time_unstable", False)):
        return "*"
    if runner_up is None:
        return ""
    slowest = float(best.get("time_max_s", math.nan))
    fastest_other = float(runner_up.get("time_min_s", math.nan))
    return "~" if fastest_other <= slowest else ""
