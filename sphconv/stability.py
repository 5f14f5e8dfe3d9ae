"""The stability matrix: one row per scene of a stress study, one column per method.

Each cell names the worst status over the scene's cases of that method, with how many
cases had it, e.g. ``singular 5/10``; ``-`` where the scene did not run the method.
The statuses, best to worst: ok, roundoff, fallback, singular, nonfinite, failed.
"""
from __future__ import annotations

STATUS_ORDER = ("ok", "roundoff", "fallback", "singular", "nonfinite", "failed")
LEGEND = {
    "ok": "every particle finite; error above the round-off floor",
    "roundoff": "every particle finite; error within 10x of the estimated round-off floor",
    "fallback": "some particles flagged, given a value by the scene's singular policy (counted)",
    "singular": "some particles flagged (too few neighbours, singular or ill-conditioned): NaN there, counted",
    "nonfinite": "a non-finite gradient that no flag explains (a bug if it ever appears)",
    "failed": "the case raised an exception (message recorded); the run went on",
}


def stability_matrix(cases) -> str:
    """Markdown table of the worst status per (scene, method), with counts and a legend."""
    methods = list(dict.fromkeys(cases["method"]))
    lines = ["| scene | " + " | ".join(methods) + " |",
             "| --- | " + " | ".join("---" for _ in methods) + " |"]
    for scene, grp in cases.groupby("scene", sort=False):
        cells = []
        for m in methods:
            sub = grp[grp["method"] == m]
            if sub.empty:
                cells.append("-")
                continue
            worst = max(sub["status"], key=STATUS_ORDER.index)
            n = int((sub["status"] == worst).sum())
            cells.append(worst if n == len(sub) else f"{worst} {n}/{len(sub)}")
        lines.append(f"| {scene} | " + " | ".join(cells) + " |")
    legend = "\n".join(f"- **{k}**: {v}" for k, v in LEGEND.items())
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
