"""The stability matrix: one row per (scene, dim) of a stress study, one column per method.

Each cell names the worst status over the scene's cases of that method, with how many
cases had it, e.g. ``singular 5/10``; ``-`` where the scene did not run the method.
"Worst" is in the one order of ``sphconv.statuses.STATUSES`` (best first: roundoff, ok,
fallback, singular, nonfinite, failed), so a cell is ``roundoff`` only when every case
of it is, and a cell of ok and roundoff cases reads ``ok k/n``.
"""
from __future__ import annotations

from sphconv.statuses import STATUS_LEGEND, worst_status


def stability_matrix(cases) -> str:
    """Markdown table of the worst status per (scene, dim, method), with counts and a
    legend.  Rows are the (scene, dim) pairs in the order they first appear; ``dim`` is
    the cases' ``dim`` column, 1 where the table has none (schema versions before 4)."""
    methods = list(dict.fromkeys(cases["method"]))
    if "dim" not in cases.columns:
        cases = cases.assign(dim=1)
    lines = ["| scene | dim | " + " | ".join(methods) + " |",
             "| --- | --- | " + " | ".join("---" for _ in methods) + " |"]
    for (scene, dim), grp in cases.groupby(["scene", "dim"], sort=False):
        cells = []
        for m in methods:
            sub = grp[grp["method"] == m]
            if sub.empty:
                cells.append("-")
                continue
            worst = worst_status(sub["status"])
            n = int((sub["status"] == worst).sum())
            cells.append(worst if n == len(sub) else f"{worst} {n}/{len(sub)}")
        lines.append(f"| {scene} | {int(dim)} | " + " | ".join(cells) + " |")
    legend = "\n".join(f"- **{k}**: {v}" for k, v in STATUS_LEGEND.items())
    return "\n".join(lines) + "\n\n" + legend + "\n"


def offset_table(cases, scene: str = "offset") -> str | None:
    """Markdown: RMSE at the scene's finest dx for f = (x-1)^2 + C, per method and C,
    with the decimal digits lost against C = 0 (log10 of the error ratio)."""
    import json
    import math

    sub = cases[cases["scene"] == scene]
    if sub.empty:
        return None
    sub = sub[sub["dx"] == sub["dx"].min()]
    methods = list(dict.fromkeys(sub["method"]))
    offsets = sorted({json.loads(p).get("offset", 0.0) for p in sub["function_params"]})
    lines = [f"RMSE at dx = {sub['dx'].min():.4g} (digits lost against C = 0 in brackets)", "",
             "| C | " + " | ".join(methods) + " |", "| --- | " + " | ".join("---" for _ in methods) + " |"]
    base = {}
    for c in offsets:
        cells = []
        for m in methods:
            rows = sub[(sub["method"] == m) &
                       (sub["function_params"].map(lambda p: json.loads(p).get("offset", 0.0)) == c)]
            err = float(rows["rmse"].max()) if len(rows) else math.nan
            if c == 0.0:
                base[m] = err
                cells.append(f"{err:.2e}")
            else:
                lost = math.log10(err / base[m]) if base.get(m) and err > 0 else math.nan
                cells.append(f"{err:.2e} ({max(lost, 0.0):.1f})")
        lines.append(f"| {c:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
