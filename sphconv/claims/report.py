"""The two reports of a check: the terminal text and the Markdown reproduction report."""
from __future__ import annotations

import textwrap

import pandas as pd

from sphconv.claims.schema import STATUSES

__all__ = ["format_check", "markdown_report"]

#: claim status -> the "holds" column of the Markdown report
_HOLDS = {"reproduced": "yes", "partial": "in part", "not_reproduced": "no"}


def _summary(df: pd.DataFrame) -> tuple[int, int]:
    """(number of claims, number that fail)."""
    return len(df), int((df["verdict"] == "fail").sum())


def format_check(df: pd.DataFrame, width: int = 100) -> str:
    """A readable report: one block per claim, then a summary line.

    Parameters
    ----------
    df : pandas.DataFrame
        The table of :func:`sphconv.claims.evaluate` (or ``check``).
    width : int, optional
        Line width the claim, expected, measured and note texts are wrapped to.

    Returns
    -------
    str
        Per claim ``PASS  scene / id  [kind, recorded as <status>]`` and its texts;
        last ``N claims: P pass, F fail (as recorded: ...)``.
    """
    if df.empty:
        return "No claims to check (no [[scenes.expect]] tables in the study)."
    out = []

    def wrap(label, text):
        return textwrap.fill(str(text), width=width, initial_indent=f"    {label:<9}",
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
    n, fails = _summary(df)
    counts = df["status"].value_counts()
    recorded = ", ".join(f"{counts.get(s, 0)} {s.replace('_', ' ')}" for s in STATUSES)
    out.append(f"{n} claims: {n - fails} pass, {fails} fail (as recorded: {recorded})")
    return "\n".join(out)


def markdown_report(df: pd.DataFrame) -> str:
    """The reproduction report: one row per claim (Markdown), then a summary line.

    Parameters
    ----------
    df : pandas.DataFrame
        The table of :func:`sphconv.claims.evaluate` (or ``check``).

    Returns
    -------
    str
        A Markdown table (scene / id, the paper says, sphconv measured, holds,
        check) and a line explaining "holds" and "check"; ends with a newline.
    """
    if df.empty:
        return "No claims in this study.\n"

    def cell(v):
        return str(v).replace("|", "\\|").replace("\n", " ")

    lines = ["| scene / id | the paper says | sphconv measured | holds | check |",
             "| --- | --- | --- | --- | --- |"]
    for _, r in df.iterrows():
        measured = cell(r["measured"])
        if r["note"]:
            measured += f" -- {cell(r['note'])}"
        lines.append(f"| {r['scene']} / {r['id']} | {cell(r['claim'])} | {measured} | "
                     f"{_HOLDS.get(r['status'], r['status'])} | {r['verdict']} |")
    n, fails = _summary(df)
    lines += ["", f"{n} checks: {n - fails} pass, {fails} fail. \"holds\" is whether the paper's "
              "claim reproduces under sphconv's defaults; \"check\" is whether the measured "
              "behaviour is still what the config records."]
    return "\n".join(lines) + "\n"
