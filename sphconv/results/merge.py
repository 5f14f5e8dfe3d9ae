"""Merge results folders (from several machines) into one, keeping where each row came from.

Contract
--------
:func:`merge_folders(out, sources)` reads every source with the one validating reader
(``sphconv.results.compare.read_folder``: older schemas are upgraded, a damaged folder is a
UserError) and writes into ``out``:

* ``cases.parquet`` / ``cases.csv``: the union of the sources' rows, one per case
  (``scene`` and the case columns, :data:`sphconv.results.schema.IDENTITY_COLUMNS`), in the
  order of the sources, in the current schema, plus the column ``source``: the source
  folder the row came from (as given; a source that is itself a merge keeps its rows'
  ``source``).  Each row already records its ``host`` and ``code_version``.
* ``manifest.json``: a run's manifest (schema version, study, the union of the
  sources' scenes with their figures and claims, ``n_rows``, ``tables_sha``), so
  ``sphconv plot``, ``check`` and ``matrix`` read the folder like a run's, plus
  ``merged``: every source's path (as given and resolved), rows kept and whole
  manifest (its machine, versions, config text), and what the merge decided
  (duplicates, conflicts, tolerances), with the merging host and time;
  ``hosts`` and ``code_versions``: those of its rows.  ``config_text``,
  ``config_path`` and ``config_hash`` are the sources' when they all share one
  config, else null.
* ``cache/cases.jsonl``: one line per row, so ``sphconv run CONFIG --out OUT`` reuses
  every merged case its code version still keys and computes only the rest.  It then
  writes the tables of CONFIG's cases as a run does (``host`` stays per row,
  ``source`` and ``merged`` go; the other cases stay in the cache): give it the whole
  study's config.
* ``particles/<case_id>.parquet`` of the kept rows that a source has.

Rules, and why
--------------
* The same case in several sources: its error, flag-count and status columns must
  agree within the tolerance of ``sphconv compare`` (:func:`sphconv.results.compare.differs`;
  machines differ in round-off, not in more), and the first source's row is kept
  (``merged.duplicates`` counts the others).  Rows that disagree are a UserError naming
  them, unless ``on_conflict="first"``: two machines that disagree beyond round-off
  mean a bug or a different code, and silently keeping either would hide it.
  Keeping both rows is not offered: the analysis would take them for two seeds.
  A failed row is no evidence against a finished one: a case that failed in one source
  and finished in another keeps the finished row, whatever the order, and is no
  conflict.
* The sources must be of one study (the manifest's ``study``) unless
  ``allow_different_studies``; even then a scene name shared by two sources must have
  the same definition (title, figures, claims), since plot and check apply one
  definition to all of the scene's rows.
* Run times are kept as each machine measured them: a time figure or a timing claim
  of a merged folder compares times of different machines (the ``host`` column says
  which); merge one machine's folders where run time is the question.
* ``out`` must not exist or be empty, unless ``force``: then the files above are
  replaced (each atomically, the manifest last) and nothing else in it is deleted;
  the lines of its old cache whose cases the merge does not write are kept.
  ``out`` can never be one of the sources.  The run lock of ``out`` is held while
  writing, so a merge and a run never write one folder at once.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import shutil
import socket
from dataclasses import dataclass
from pathlib import Path

from sphconv.results.compare import COUNT_COLUMNS, DEFAULT_ATOL, DEFAULT_RTOL, STATUS_COLUMNS, case_label, \
    differs, not_recorded, read_folder
from sphconv.errors import UserError
from sphconv.results.schema import COLUMNS, ERROR_COLUMNS, IDENTITY_COLUMNS, RESULT_COLUMNS, SCHEMA_VERSION

__all__ = ["merge_folders", "MergeSummary", "SOURCE_COLUMN", "ON_CONFLICT"]

#: The column a merged table adds: the source folder of each row.
SOURCE_COLUMN = "source"
#: What to do with a case whose sources disagree.
ON_CONFLICT = ("refuse", "first")
_SCENE_KEYS = ("title", "description", "figures", "expect")
_REMEDY = "run the same `sphconv merge` again with --force (the sources are not changed)"


@dataclass
class MergeSummary:
    """What a merge wrote: rows kept per source, duplicates dropped, conflicts kept
    anyway (``on_conflict="first"``), and notes (different code versions)."""

    out: Path
    n_rows: int
    kept: dict
    duplicates: int
    conflicts: list
    notes: list


def _check_paths(out: Path, sources, force: bool):
    if len(sources) < 2:
        raise UserError("merge needs at least two source folders")
    resolved = [Path(s).resolve() for s in sources]
    for i, r in enumerate(resolved):
        if r in resolved[:i]:
            raise UserError(f"source {sources[i]} is given twice")
    if out.resolve() in resolved:
        raise UserError(f"OUT {out} is one of the sources; merge into a new folder")
    if out.exists() and not out.is_dir():
        raise UserError(f"OUT {out} exists and is not a folder; choose another OUT")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise UserError(f"OUT {out} exists and is not empty; choose a new folder, or pass "
                        "--force to replace the tables, manifest and cache it holds (nothing "
                        "else in it is deleted)")


def _scenes(manifests, names, allow_different: bool) -> list:
    """The union of the sources' scenes (first definition, in order); a UserError for
    sources of different studies (unless allowed) or two definitions of one scene."""
    studies = list(dict.fromkeys(str(m.get("study")) for m in manifests))
    if len(studies) > 1 and not allow_different:
        raise UserError(f"the sources are of different studies ({', '.join(studies)}); merge "
                        "one study's folders, or pass --allow-different-studies")
    seen, out = {}, []
    for m, name in zip(manifests, names):
        for scene in m.get("scenes") or []:
            key = scene["name"]
            if key not in seen:
                seen[key] = (scene, name)
                out.append(scene)
            elif any(scene.get(k) != seen[key][0].get(k) for k in _SCENE_KEYS):
                raise UserError(f"scene {key!r} is defined differently in {seen[key][1]} and "
                                f"{name} (title, figures or claims); plot and check apply one "
                                "definition to all its rows: rename the scene in one study")
    return out


def _disagree(first: dict, other: dict, rtol: float, atol: float, skip=()) -> list:
    """The columns in which two rows of one case disagree (errors within the tolerance
    of ``sphconv compare`` and its round-off floor; counts and statuses exactly; the
    columns of ``skip``, not recorded by an older source, not at all)."""
    floor = max([f for f in (float(first.get("roundoff_floor", math.nan)),
                             float(other.get("roundoff_floor", math.nan))) if math.isfinite(f)],
                default=0.0)
    cols = [c for c in ERROR_COLUMNS if c not in skip and
            bool(differs(first[c], other[c], rtol, atol, floor))]
    cols += [c for c in COUNT_COLUMNS if c not in skip and int(first[c]) != int(other[c])]
    same = {first.get("status"), other.get("status")} <= {"roundoff", "ok"} and not cols
    cols += [c for c in STATUS_COLUMNS if str(first[c]) != str(other[c])
             and not (c == "status" and same)]
    return cols


def _union(tables, names, rtol, atol, on_conflict, skip=()):
    """``(rows, the source each came from, kept per source, duplicates, conflicts)``:
    the first row of each case."""
    first, rows, origins, kept, dups, conflicts = {}, [], [], {}, 0, []
    pos = {}  # case -> its index in rows
    for df, name in zip(tables, names):
        kept[name] = 0
        for row in df.to_dict("records"):
            key = tuple(repr(row[c]) for c in IDENTITY_COLUMNS)
            if key not in first:
                first[key] = row
                pos[key] = len(rows)
                rows.append(row)
                origins.append(name)
                kept[name] += 1
                continue
            dups += 1
            failed = (str(first[key].get("status")) == "failed", str(row.get("status")) == "failed")
            if failed[0] and not failed[1]:  # finished work replaces a failed attempt
                i = pos[key]
                kept[origins[i]] -= 1
                rows[i], origins[i], first[key] = row, name, row
                kept[name] += 1
                continue
            if failed[1]:  # a failed attempt never replaces or contradicts a finished row
                continue
            cols = _disagree(first[key], row, rtol, atol, skip)
            if cols:
                conflicts.append({"scene": row["scene"], "case_id": row["case_id"],
                                  "case": case_label(row),
                                  "kept": first[key][SOURCE_COLUMN], "dropped": name,
                                  "columns": cols})
    if conflicts and on_conflict == "refuse":
        shown = "; ".join(f"{c['scene']}: {c['case']} ({', '.join(c['columns'][:3])}) in "
                          f"{c['kept']} and {c['dropped']}" for c in conflicts[:5])
        more = f" and {len(conflicts) - 5} more" if len(conflicts) > 5 else ""
        raise UserError(f"{len(conflicts)} case(s) disagree between sources beyond tolerance: "
                        f"{shown}{more}; compare them with `sphconv compare`, or pass "
                        "--on-conflict first to keep the first source's row")
    return rows, origins, kept, dups, conflicts


def _frame(rows):
    """The merged rows as a table: the schema's columns in order, ``source`` after
    ``host``, then any other column the sources had."""
    import pandas as pd

    df = pd.DataFrame(rows)
    order = [c.name for c in COLUMNS if c.name in df.columns]
    order.insert(order.index("host") + 1 if "host" in order else len(order), SOURCE_COLUMN)
    order += [c for c in df.columns if c not in order]
    return df[order]


def _plain(v):
    """A table value as the Python value a run's cache line holds."""
    return v.item() if hasattr(v, "item") and not isinstance(v, (str, bytes)) else v


def _cache_text(df) -> str:
    """cache/cases.jsonl of the merged rows: one line per case id (the first)."""
    from sphconv.results.store import _row_sha

    lines, seen = [], set()
    fields = [c for c in (*RESULT_COLUMNS, "code_version", "host") if c in df.columns]
    for rec in df[["case_id", *fields]].to_dict("records"):
        key = str(rec.pop("case_id"))
        if key in seen:
            continue
        seen.add(key)
        row = {c: _plain(rec[c]) for c in fields}
        lines.append(json.dumps({"key": key, "row": row, "sha": _row_sha(row)}) + "\n")
    return "".join(lines)


def _kept_cache_lines(path: Path, text: str) -> str:
    """The lines of an existing cache (``--force`` into a used folder) to keep after
    ``text``: those of cases ``text`` does not hold, and the finished lines of cases it
    holds as failed (the cache reads the last line of a key, so finished work of OUT is
    never replaced by a failed attempt)."""
    try:
        old = path.read_text().splitlines(keepends=True)
    except (FileNotFoundError, UnicodeDecodeError):
        return ""
    new = {}
    for line in text.splitlines():
        if line.strip():
            rec = json.loads(line)
            new[rec["key"]] = str(rec["row"].get("status")) == "failed"
    kept = []
    for line in old:
        try:
            rec = json.loads(line)
            key, finished = rec["key"], str(rec["row"].get("status")) != "failed"
        except (ValueError, KeyError, TypeError, AttributeError):
            continue  # a damaged line: the reader would skip it too
        # a case the merge does not write, or one it writes failed that OUT had finished
        if key not in new or (new[key] and finished):
            kept.append(line if line.endswith("\n") else line + "\n")
    return "".join(kept)


def _manifest(df, scenes, manifests, names, kept, decided) -> dict:
    from sphconv.results.machine import sphconv_version
    from sphconv.results.store import tables_sha

    configs = {m.get("config_hash") for m in manifests}
    common = manifests[0] if len(configs) == 1 else {}
    studies = list(dict.fromkeys(str(m.get("study")) for m in manifests))
    return {
        "schema_version": SCHEMA_VERSION, "study": "+".join(studies),
        "description": manifests[0].get("description") if len(studies) == 1 else
        f"merge of the studies {', '.join(studies)}",
        "config_path": common.get("config_path"), "config_hash": common.get("config_hash"),
        "config_text": common.get("config_text"), "n_rows": len(df), "tables_sha": tables_sha(df),
        "scenes": scenes, "hosts": sorted(set(map(str, df["host"]))) if "host" in df else [],
        "code_versions": sorted(set(map(str, df["code_version"]))) if "code_version" in df
        else [],
        "merged": {"sources": [{"path": n, "resolved": str(Path(n).resolve()),
                                "n_rows_kept": kept[n], "manifest": m}
                               for n, m in zip(names, manifests)], **decided,
                   "host": socket.gethostname(), "sphconv_version": sphconv_version(),
                   "written": _dt.datetime.now().astimezone().isoformat(timespec="seconds")},
    }


def _write(out: Path, df, manifest: dict, particles: list):
    """Write the folder: particle files, cache, tables, the manifest last (each
    atomically), holding ``out``'s run lock."""
    from sphconv.results.fileio import atomic_write, atomic_write_text, make_dirs
    from sphconv.results.lock import RunLock
    from sphconv.results.store import write_table

    make_dirs(out, _REMEDY)
    lock = RunLock(out / ".lock")
    lock.acquire()
    try:
        if particles:
            make_dirs(out / "particles", _REMEDY)
        for src, key in particles:
            atomic_write(out / "particles" / f"{key}.parquet",
                         lambda p, src=src: shutil.copyfile(src, p), _REMEDY)
        make_dirs(out / "cache", _REMEDY)
        text = _cache_text(df)
        text += _kept_cache_lines(out / "cache" / "cases.jsonl", text)
        atomic_write_text(out / "cache" / "cases.jsonl", text, _REMEDY)
        write_table(df, out, "cases", _REMEDY)
        atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=2, default=str),
                          _REMEDY)
    finally:
        lock.release()


def merge_folders(out, sources, *, force: bool = False, allow_different_studies: bool = False,
                  on_conflict: str = "refuse", rtol: float = DEFAULT_RTOL,
                  atol: float = DEFAULT_ATOL) -> MergeSummary:
    """Merge the results folders ``sources`` into ``out`` (see the module docstring).

    Raises UserError (exit 2) for bad input: fewer than two sources, a source given
    twice or equal to ``out``, a non-empty ``out`` without ``force``, a source that is
    not a readable results folder, different studies or scene definitions, cases
    that disagree (with ``on_conflict="refuse"``); and a failed write (exit 3)."""
    if on_conflict not in ON_CONFLICT:
        raise UserError(f"on_conflict {on_conflict!r}: choose one of {', '.join(ON_CONFLICT)}")
    out, names = Path(out), [str(s) for s in sources]
    _check_paths(out, sources, force)
    read = [read_folder(s, f"source {s}") for s in sources]
    manifests = [m for m, _ in read]
    scenes = _scenes(manifests, names, allow_different_studies)
    tables = []
    for (_, df), name in zip(read, names):
        df = df.copy()
        if SOURCE_COLUMN not in df.columns:
            df[SOURCE_COLUMN] = name
        tables.append(df)
    rows, origins, kept, dups, conflicts = _union(tables, names, rtol, atol, on_conflict,
                                                  not_recorded(*manifests))
    df = _frame(rows)
    notes = []
    if "code_version" in df and df["code_version"].nunique() > 1:
        notes.append(f"the rows were computed by {df['code_version'].nunique()} code versions "
                     "(column code_version); compare them with `sphconv compare` first")
    decided = {"duplicates": dups, "on_conflict": on_conflict, "conflicts": conflicts,
               "rtol": rtol, "atol": atol}
    particles = [(p, row["case_id"]) for row, name in zip(rows, origins)
                 if (p := Path(name) / "particles" / f"{row['case_id']}.parquet").is_file()]
    _write(out, df, _manifest(df, scenes, manifests, names, kept, decided), particles)
    return MergeSummary(out, len(df), kept, dups, conflicts, notes)
