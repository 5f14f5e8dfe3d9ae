"""The methods table (``methods.md``): every method of a study side by side.

Per scene and function, one row per method and smoothing ratio eta: the RMSE slope
(``sphconv.analysis.slopes``'s fit, "-" where none), and at the finest dx the series reached
its particle count, RMSE, interior RMSE, median run time and worst status.  A user's
method (a plugin) is a row like any other, which is how its numbers are read beside the
paper's.  ``sphconv plot`` writes it with cheapest.md.
"""
from __future__ import annotations

import math

import pandas as pd

from sphconv.util import fmt_time, fmt_value

__all__ = ["methods_table"]

_GROUP = ["scene", "function"]


def _num(v) -> str:
    return "-" if v is None or not math.isfinite(float(v)) else fmt_value(float(v), 3)


def _slopes(slopes: pd.DataFrame) -> dict:
    if slopes is None or slopes.empty:
        return {}
    s = slopes[slopes["column"] == "rmse"]
    return {(r.scene, r.function, r.method, float(r.eta)): r.slope
            for r in s.itertuples(index=False)}


def methods_table(cases: pd.DataFrame, slopes: pd.DataFrame | None = None) -> str:
    """Markdown of the module docstring from the cases table (and the slopes table)."""
    if cases.empty:
        return "No cases.\n"
    slope = _slopes(slopes)
    out = []
    for (scene, function), g in cases.groupby(_GROUP, sort=False):
        dim = int(g["dim"].iloc[0]) if "dim" in g.columns else 1
        layout = g["layout"].iloc[0]
        out.append(f"**{scene}** ({function}, {dim}D, {layout})\n")
        out.append("| method | eta | slope | finest dx | N | rmse | rmse_interior | time | "
                   "status |")
        out.append("|---|---|---|---|---|---|---|---|---|")
        for (method, eta), s in g.groupby(["method", "eta"], sort=False):
            fin = s[s["dx"] == s["dx"].min()]
            row = fin.iloc[0]
            worst = "failed" if (fin["status"] == "failed").any() else str(row["status"])
            out.append(
                f"| {method} | {eta:g} | {_num(slope.get((scene, function, method, float(eta))))}"
                f" | {row['dx']:g} | {int(row['n_particles']):,} | {_num(fin['rmse'].mean())} | "
                f"{_num(fin['rmse_interior'].mean())} | {fmt_time(float(fin['time_s'].median()))}"
                f" | {worst} |")
        out.append("")
    return "\n".join(out)
