"""Compare two results folders case by case: which errors, statuses and flag counts changed.

Contract
--------
:func:`compare_folders(a, b, ...)` reads both folders with the one validating reader
(``sphconv.results.store.read_cases``, which upgrades older schemas; a missing, damaged or
unreadable folder is a UserError, exit 2) and returns a :class:`Comparison`.

Matching
    A case is matched by :data:`sphconv.results.schema.IDENTITY_COLUMNS` (``scene`` and every
    case column), never by ``case_id``: the id also hashes the code version, so the
    same case computed by two versions of the code has two ids.  Rows of A with no
    partner in B are ``only_a``, and the other way round ``only_b``.  A folder holding
    two rows of one identity is refused (no run writes one; ``sphconv merge`` keeps
    one row per case).  No matched case at all is a UserError too: two unrelated
    folders would otherwise "agree" and pass a gate vacuously.

What counts as a change, per matched case
    * an error column (the group "error" of the schema: rmse, rmse_finite,
      rmse_interior, rmse_face, rmse_edge_corner, max_error, l1) whose values a, b
      differ by more than ``max(atol, rtol * max(|a|, |b|), floor)``, where ``floor``
      is the larger of the two rows' ``roundoff_floor`` (unless ``roundoff_floor`` is
      False): below the estimated round-off level the digits are noise, and a case
      that reproduces its function exactly has rmse ~1e-14 that another CPU or libm
      changes by 100%.  NaN and NaN are equal, NaN and a number differ, inf equals
      only the same inf;
    * a flag count (:data:`COUNT_COLUMNS`) that is not equal;
    * ``status`` or ``fallback`` not equal, except that ``roundoff`` and ``ok`` are
      one outcome when no error column changed: the line between them is a
      threshold on the error itself, so round-off noise can move a case across it;
    * with ``time_ratio`` R: a case whose median run time (``time_s``) in B is more
      than R times A's and whose timed samples do not overlap (B's fastest is slower
      than A's slowest), like ``asv continuous``.  Faster cases are reported but are
      not a change (a gate fails on regressions).  Timing is off by default: it
      differs between runs by nature.

    ``message`` is not compared (a failure's text may name paths); it is shown with
    a status change.  A column that one folder's schema version did not record
    (:data:`FIRST_RECORDED`: its table holds the upgrade's fill value) is not
    compared, and the report says so.

Defaults
    ``rtol = 1e-9``: two runs of the same code on one machine are bit-identical
    (sphconv keeps every number bit-identical and thread-count independent), and
    across machines (libm, FMA, SIMD) errors above the round-off floor move by at
    most ~1e-12 relative (N eps for the few thousand terms of a sum); a change of
    method that matters moves them by percent.  1e-9 sits three orders above the
    noise and seven below a real change.  ``atol = 0``: the per-row round-off floor
    is the absolute floor, scaled to each case (a fixed one would be too loose for
    coarse cases and too tight for fine ones).

``only_a`` and ``only_b`` are a change only with ``strict``: a reduced run
(``--max-levels``) or a study that gained a scene differs in its cases by design,
and the gate is about the cases both computed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sphconv.errors import UserError
from sphconv.results.schema import CASE_COLUMNS, ERROR_COLUMNS, IDENTITY_COLUMNS, columns_of

__all__ = ["compare_folders", "compare_tables", "Comparison", "Change", "differs",
           "DEFAULT_RTOL", "DEFAULT_ATOL", "COUNT_COLUMNS", "STATUS_COLUMNS", "read_folder",
           "duplicated_cases", "case_label", "format_comparison", "comparison_document",
           "not_recorded", "FIRST_RECORDED"]

DEFAULT_RTOL = 1e-9  # why: the module docstring, "Defaults"
DEFAULT_ATOL = 0.0
#: Flag counts compared exactly (each a count of flagged or non-finite particles).
COUNT_COLUMNS = ("n_nonfinite", "n_singular", "n_few", "n_overflow", "n_illcond", "n_fixed")
#: Outcome columns compared exactly (roundoff == ok when the errors agree: see above).
STATUS_COLUMNS = ("status", "fallback")
assert set(COUNT_COLUMNS) <= set(columns_of("diagnostic"))
assert set(STATUS_COLUMNS) <= set(columns_of("status", "diagnostic"))
_SAME_OUTCOME = {"roundoff", "ok"}
#: Compared columns first recorded by a schema version (sphconv.results.schema, "Versions"): a
#: table of an older version holds a fill value there (NaN, 0), which is no result.
FIRST_RECORDED = {"rmse_face": 4, "rmse_edge_corner": 4, "n_overflow": 3}


@dataclass
class Change:
    """One matched case that changed: its identity, its ids in A and B, and the
    changed columns as dicts {column, kind (error, count, status, time), a, b, rel}."""

    case: dict
    case_id_a: str
    case_id_b: str
    changes: list
    #: Sort key, larger first: inf for a status, count or NaN change, else the largest
    #: relative change of an error column (or a time ratio).
    score: float = 0.0


@dataclass
class Comparison:
    """What :func:`compare_tables` found; ``changed``, ``slower``, ``faster`` worst first."""

    n_matched: int
    changed: list = field(default_factory=list)   # Change: errors, counts, statuses
    slower: list = field(default_factory=list)    # Change: kind "time", B slower
    faster: list = field(default_factory=list)    # Change: kind "time", B faster (info)
    only_a: list = field(default_factory=list)    # identity dicts
    only_b: list = field(default_factory=list)
    strict: bool = False
    skipped: tuple = ()                           # columns not compared (not recorded)

    @property
    def any_change(self) -> bool:
        """Whether the gate fails (exit 1): a changed case, a slower one, or, with
        ``strict``, a case in one folder only."""
        return bool(self.changed or self.slower or
                    (self.strict and (self.only_a or self.only_b)))


def differs(a, b, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, floor=0.0):
    """Element-wise: whether ``a`` and ``b`` differ beyond ``max(atol, rtol max(|a|,
    |b|), floor)``; NaN equals NaN and differs from a number, inf equals only itself."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    floor = np.nan_to_num(np.asarray(floor, dtype=float), nan=0.0, posinf=0.0)
    na, nb = np.isnan(a), np.isnan(b)
    with np.errstate(invalid="ignore", over="ignore"):
        tol = np.maximum(np.maximum(atol, rtol * np.maximum(abs(a), abs(b))), floor)
        far = ~(abs(a - b) <= tol)
    infinite = np.isinf(a) | np.isinf(b)
    return np.where(na | nb, na != nb, np.where(infinite, a != b, far))


def _relative(a: float, b: float) -> float:
    if math.isnan(a) != math.isnan(b) or (a != b and (math.isinf(a) or math.isinf(b))):
        return math.inf
    top = max(abs(a), abs(b))
    return 0.0 if a == b or top == 0 else abs(a - b) / top


def duplicated_cases(df) -> int:
    """How many rows of ``df`` repeat the identity of an earlier row."""
    return int(df.duplicated(list(IDENTITY_COLUMNS)).sum())


def read_folder(path, what: str):
    """``(manifest, cases)`` of a results folder (UserError, exit 2, when it is not
    one); ``what`` ("A", "B", ...) names it in the messages."""
    from sphconv.results.store import read_cases, read_manifest

    root = Path(path)
    if not root.is_dir():
        raise UserError(f"{what}: results folder {root} "
                        f"{'is not a folder' if root.exists() else 'does not exist'}")
    if not (root / "manifest.json").exists():
        raise UserError(f"{what}: {root} is not a results folder (no manifest.json); name a "
                        "folder written by `sphconv run`")
    manifest = read_manifest(root)
    df = read_cases(root, manifest)
    missing = [c for c in IDENTITY_COLUMNS if c not in df.columns]
    if missing:
        raise UserError(f"{what}: {root} has no column {', '.join(missing)}; it was not "
                        "written by `sphconv run`")
    dups = duplicated_cases(df)
    if dups:
        raise UserError(f"{what}: {root} has {dups} row(s) repeating a case (same scene and "
                        "case columns); a run writes one row per case")
    return manifest, df


def _identity(row) -> dict:
    return {c: row[c] for c in IDENTITY_COLUMNS}


def not_recorded(*manifests) -> tuple:
    """The compared columns that a table of one of ``manifests`` did not record (its
    schema version is older than :data:`FIRST_RECORDED` says); a merged folder's
    manifest counts with the versions of its sources (``merged.sources``)."""
    from sphconv.results.schema import SCHEMA_VERSION
    from sphconv.results.store import manifest_version

    versions = []
    for m in manifests:
        versions.append(manifest_version(m))
        merged = m.get("merged") if isinstance(m.get("merged"), dict) else {}
        versions += [manifest_version(s.get("manifest") or {}) for s in
                     merged.get("sources") or [] if isinstance(s, dict)]
    oldest = min((v for v in versions if isinstance(v, int)), default=SCHEMA_VERSION)
    return tuple(c for c, v in FIRST_RECORDED.items() if oldest < v)


def _row_changes(ra, rb, rtol, atol, use_floor, skip=()):
    """The changed columns of one matched pair (records A and B) and the sort score;
    the columns of ``skip`` are not compared."""
    changes, score = [], 0.0
    floors = [float(r.get("roundoff_floor", math.nan)) for r in (ra, rb)] if use_floor else []
    floor = max([f for f in floors if math.isfinite(f)], default=0.0)
    for c in (c for c in ERROR_COLUMNS if c not in skip):
        a, b = float(ra[c]), float(rb[c])
        if bool(differs(a, b, rtol, atol, floor)):
            rel = _relative(a, b)
            changes.append({"column": c, "kind": "error", "a": a, "b": b, "rel": rel})
            score = max(score, rel)
    for c in (c for c in COUNT_COLUMNS if c not in skip):
        if int(ra[c]) != int(rb[c]):
            changes.append({"column": c, "kind": "count", "a": int(ra[c]), "b": int(rb[c]),
                            "rel": None})
            score = math.inf
    errors_changed = bool(changes)
    for c in STATUS_COLUMNS:
        a, b = str(ra.get(c, "")), str(rb.get(c, ""))
        if a != b and not (c == "status" and {a, b} <= _SAME_OUTCOME and not errors_changed):
            entry = {"column": c, "kind": "status", "a": a, "b": b, "rel": None}
            if c == "status":
                entry.update(message_a=str(ra.get("message", "")),
                             message_b=str(rb.get("message", "")))
            changes.insert(0, entry)
            score = math.inf
    return changes, score


def _timing(ra, rb, ratio):
    """("slower" or "faster", change dict) when the run time moved by more than
    ``ratio`` and the samples do not overlap; else None."""
    a, b = float(ra["time_s"]), float(rb["time_s"])
    if not (a > 0 and b > 0 and math.isfinite(a) and math.isfinite(b)):
        return None
    amin, amax = float(ra.get("time_min_s", a)), float(ra.get("time_max_s", a))
    bmin, bmax = float(rb.get("time_min_s", b)), float(rb.get("time_max_s", b))
    entry = {"column": "time_s", "kind": "time", "a": a, "b": b, "rel": b / a}
    if b > ratio * a and not bmin <= amax:
        return "slower", entry
    if a > ratio * b and not amin <= bmax:
        return "faster", entry
    return None


def compare_tables(da, db, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                   time_ratio: float | None = None, roundoff_floor: bool = True,
                   strict: bool = False, skip=()) -> Comparison:
    """Compare two cases tables (current schema, one row per identity); see the module
    docstring for what counts as a change.  The columns of ``skip`` (e.g. those an
    older table did not record: :func:`not_recorded`) are not compared."""
    import pandas as pd

    keys = list(IDENTITY_COLUMNS)
    left, right = da.reset_index(drop=True), db.reset_index(drop=True)
    pairs = pd.merge(left[keys].assign(_ia=range(len(left))),
                     right[keys].assign(_ib=range(len(right))), on=keys, how="outer",
                     sort=False)
    both = pairs[pairs["_ia"].notna() & pairs["_ib"].notna()]
    out = Comparison(n_matched=len(both), strict=strict, skipped=tuple(skip))
    out.only_a = [_identity(left.iloc[int(i)]) for i in pairs.loc[pairs["_ib"].isna(), "_ia"]]
    out.only_b = [_identity(right.iloc[int(i)]) for i in pairs.loc[pairs["_ia"].isna(), "_ib"]]
    records_a, records_b = left.to_dict("records"), right.to_dict("records")
    for ia, ib in zip(both["_ia"].astype(int), both["_ib"].astype(int)):
        ra, rb = records_a[ia], records_b[ib]
        ident = _identity(ra)
        changes, score = _row_changes(ra, rb, rtol, atol, roundoff_floor, skip)
        if changes:
            out.changed.append(Change(ident, str(ra["case_id"]), str(rb["case_id"]), changes,
                                      score))
        if time_ratio is not None:
            got = _timing(ra, rb, time_ratio)
            if got:
                r = got[1]["rel"]
                getattr(out, got[0]).append(Change(ident, str(ra["case_id"]),
                                                   str(rb["case_id"]), [got[1]],
                                                   max(r, 1 / r)))
    for name in ("changed", "slower", "faster"):
        getattr(out, name).sort(key=lambda c: -c.score)  # stable: table order on ties
    return out


def compare_folders(a, b, **options):
    """``(manifest A, manifest B, Comparison)`` of two results folders (the options
    of :func:`compare_tables`).  UserError (exit 2) for a folder that is not a
    readable results folder, or when no case of A is in B."""
    ma, da = read_folder(a, "A")
    mb, db = read_folder(b, "B")
    result = compare_tables(da, db, skip=not_recorded(ma, mb), **options)
    if result.n_matched == 0 and (len(da) or len(db)):
        raise UserError(f"no case of {a} (study {ma.get('study')!r}) is in {b} (study "
                        f"{mb.get('study')!r}): nothing to compare; cases are matched by scene "
                        f"and case columns ({', '.join(CASE_COLUMNS[:4])}, ...)")
    return ma, mb, result


def case_label(case: dict, varying=()) -> str:
    """A short name of a case: method, function, eta, dx, and the other case columns
    of ``varying`` (those that differ between the cases listed)."""
    from sphconv.util import fmt_value

    parts = [f"{case['method']} {case['function']} eta={fmt_value(case['eta'], 4)} "
             f"dx={fmt_value(case['dx'], 4)}"]
    parts += [f"{c}={fmt_value(case[c], 6)}" for c in varying
              if c not in ("method", "function", "function_name", "function_params", "eta",
                           "dx")]
    return " ".join(parts)


def _fmt_change(ch: dict) -> str:
    if ch["kind"] in ("status", "count"):
        text = f"{ch['column']} {ch['a']} -> {ch['b']}"
        if ch.get("message_b"):
            text += f" ({ch['message_b'][:60]})"
        return text
    if ch["kind"] == "time":
        return f"time_s {ch['a']:.3g} -> {ch['b']:.3g} s (x{ch['rel']:.2f})"
    rel = ch["rel"]
    how = "" if rel is None or math.isinf(rel) else \
        f" ({'+' if ch['b'] > ch['a'] else '-'}{rel:.2g} rel)"
    return f"{ch['column']} {ch['a']:.6g} -> {ch['b']:.6g}{how}"


def _varying(cases) -> list:
    """The case columns (and scene) that differ between ``cases``."""
    return [c for c in IDENTITY_COLUMNS
            if len({repr(case[c]) for case in cases}) > 1]


def _lines(title: str, entries, limit: int, describe) -> list:
    """A titled, capped list: ``describe(entry, varying)`` per line."""
    if not entries:
        return []
    idents = [e.case if isinstance(e, Change) else e for e in entries]
    varying = [c for c in _varying(idents) if c != "scene"]
    out = [f"{title} ({len(entries)}):"]
    for e, ident in zip(entries[:limit], idents):
        out.append(f"  {ident['scene']}: {case_label(ident, varying)}" + describe(e))
    if len(entries) > limit:
        out.append(f"  ... and {len(entries) - limit} more (--limit, or --json for all)")
    return out


def format_comparison(a, b, ma: dict, mb: dict, cmp: Comparison, options: dict,
                      limit: int = 20) -> str:
    """The text report of ``compare``: the folders, the tolerances, then the changed
    cases worst first, slower and faster ones, and the cases of one folder only, each
    list capped at ``limit`` lines with the count of the rest."""
    def folder(path, m):
        code = m.get("code_version") or ", ".join(m.get("code_versions") or ["?"])
        host = m.get("host") or ", ".join(m.get("hosts") or ["?"])
        return f"{path} (study {m.get('study')!r}, code {code}, host {host})"

    floor = " and each row's round-off floor" if options.get("roundoff_floor", True) else ""
    lines = [f"A: {folder(a, ma)}", f"B: {folder(b, mb)}",
             f"{cmp.n_matched} cases matched; tolerance rtol {options.get('rtol'):g}, atol "
             f"{options.get('atol'):g}{floor}"]
    if cmp.skipped:
        lines.append(f"not compared (an older schema did not record them): "
                     f"{', '.join(cmp.skipped)}")

    def details(e):
        shown = e.changes[:3]
        more = f"; +{len(e.changes) - 3} more" if len(e.changes) > 3 else ""
        return ": " + "; ".join(_fmt_change(c) for c in shown) + more

    lines += _lines("changed beyond tolerance, worst first", cmp.changed, limit, details)
    ratio = options.get("time_ratio")
    if ratio is not None:
        lines += _lines(f"slower in B by more than x{ratio:g}", cmp.slower, limit, details)
        lines += _lines(f"faster in B by more than x{ratio:g} (not a change)", cmp.faster,
                        limit, details)
    tag = "" if cmp.strict else ", not a change without --strict"
    lines += _lines(f"only in A{tag}", cmp.only_a, limit, lambda e: "")
    lines += _lines(f"only in B{tag}", cmp.only_b, limit, lambda e: "")
    verdict = ("changed" if cmp.any_change else "no change beyond tolerance")
    lines.append(f"{verdict}: {len(cmp.changed)} changed, {len(cmp.slower)} slower, "
                 f"{len(cmp.faster)} faster, {len(cmp.only_a)} only in A, "
                 f"{len(cmp.only_b)} only in B")
    return "\n".join(lines)


def comparison_document(a, b, ma: dict, mb: dict, cmp: Comparison, options: dict) -> dict:
    """``compare --json``'s document (every entry, uncapped; the shape in its help)."""
    def folder(path, m):
        return {"path": str(path), "study": m.get("study"), "n_rows": m.get("n_rows"),
                "code_version": m.get("code_version"), "host": m.get("host"),
                "schema_version": m.get("schema_version")}

    def entry(c: Change):
        return {"case": c.case, "case_id_a": c.case_id_a, "case_id_b": c.case_id_b,
                "changes": c.changes}

    return {"a": folder(a, ma), "b": folder(b, mb),
            "options": dict(options, strict=cmp.strict), "not_compared": list(cmp.skipped),
            "changed": [entry(c) for c in cmp.changed],
            "slower": [entry(c) for c in cmp.slower], "faster": [entry(c) for c in cmp.faster],
            "only_a": cmp.only_a, "only_b": cmp.only_b,
            "summary": {"n_matched": cmp.n_matched, "n_changed": len(cmp.changed),
                        "n_slower": len(cmp.slower), "n_faster": len(cmp.faster),
                        "n_only_a": len(cmp.only_a), "n_only_b": len(cmp.only_b),
                        "any_change": cmp.any_change}}
