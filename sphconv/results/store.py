"""Results folder: tables, manifest, case cache, per-particle files and a run lock.

Layout of ``results/<study>/``::

    cases.parquet, cases.csv   one row per (scene, case), the same rows in both; the
                               columns are declared in sphconv.results.schema
    manifest.json              schema version, config text and hash, git commit,
                               versions, machine, times, and the identity of the
                               tables it describes (``n_rows``, ``tables_sha``)
    cache/cases.jsonl          one line per finished case, each with a checksum
    particles/<case_id>.parquet  per-particle values, for cases asked with --particles
    .lock                      held by a running ``sphconv run`` (sphconv.results.lock)

Writing
-------
Every file is written through :mod:`sphconv.results.fileio`: tables and the manifest
atomically (replaced whole, never torn), cache lines appended whole.  A failed write
raises a UserError naming the file and the cause (exit 3, or 2 for a wrong path), and
leaves what was there: finished cases stay in the cache, the lock is released.

Reading
-------
:func:`read_manifest` and :func:`read_cases` are the one validating reader of a
results folder, used by every command: a missing, damaged, wrongly shaped or foreign
file (a manifest of one run beside the tables of another) is a UserError (exit 2)
naming the file and the remedy, never a traceback.  ``sphconv run`` itself reads only
the cache: a damaged manifest or table is rebuilt from it (:meth:`Store.prepare`).
A cache line whose checksum does not match is reported and its case recomputed,
never used; a run (holding the lock) then removes such lines, so each is reported once.

Versions
--------
The manifest records ``schema_version`` (:data:`sphconv.results.schema.SCHEMA_VERSION`).
:func:`read_cases` upgrades a table of an older version as it reads it
(``sphconv.results.schema.upgrade``), so ``plot``, ``check`` and ``matrix`` read results
written by older code.  A run into a folder of an older version rewrites its tables in
the current version; its cached cases cannot be reused (their keys hash the old case
fields), so they are computed again.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
from pathlib import Path


from sphconv.errors import UserError
from sphconv.results.fileio import (WriteError, append_line, atomic_write, atomic_write_text, make_dirs,
                     read_error, write_error)
from sphconv.results.lock import LockHeld, RunLock
from sphconv.results.machine import machine_info
from sphconv.results.schema import READABLE_VERSIONS, SCHEMA_VERSION, infer_version, upgrade

__all__ = ["Store", "SCHEMA_VERSION", "read_cases", "read_manifest", "read_table",
           "machine_info", "atomic_write", "write_table", "manifest_version", "tables_sha",
           "WriteError", "LockHeld", "DamagedResults"]

#: What a run leaves in a folder: name -> (kind, what it is), checked by Store.prepare.
_LAYOUT = {"cache": ("folder", "case cache"), "cache/cases.jsonl": ("file", "case cache"),
           "manifest.json": ("file", "manifest"), "cases.parquet": ("file", "cases table"),
           "cases.csv": ("file", "cases table"), "particles": ("folder", "per-particle files"),
           ".lock": ("file", "run lock")}
_RESUME = "run the same command again to resume: the cases that finished are kept in the cache"


def _row_sha(row: dict) -> str:
    return hashlib.sha256(json.dumps(row, sort_keys=True).encode()).hexdigest()[:16]


def _cache_entry(raw: bytes):
    """``(key, row)`` of one cache line, or None when it is corrupt."""
    try:
        entry = json.loads(raw)
        row = entry["row"]
        if entry["sha"] != _row_sha(row) or not isinstance(entry["key"], str):
            return None
        return entry["key"], row
    except (ValueError, KeyError, TypeError):
        return None


class Store:
    """A results folder (see the module docstring)."""

    def __init__(self, root):
        self.root = Path(root)
        self.cache_path = self.root / "cache" / "cases.jsonl"
        self.lock_path = self.root / ".lock"
        self._lock = RunLock(self.lock_path)
        #: The schema version of the folder's tables when ``prepare`` found an older one.
        self.older_version = None
        #: What ``prepare`` found damaged and the run rebuilds (a sentence), else None.
        self.rebuilt = None

    @property
    def _locked(self) -> bool:
        return self._lock.held

    # ---------------------------------------------------------- safety checks
    def prepare(self):
        """Create the folder, check it is writable and of a format this code writes or
        upgrades (an older version sets ``older_version``; a run rewrites its tables).

        A path of the layout that is a folder where a file belongs, or the other way
        round, is a UserError naming it.  A damaged or foreign manifest is not: the run
        rebuilds it from the cache (``rebuilt`` says so)."""
        if self.root.exists() and not self.root.is_dir():
            raise UserError(f"output folder {self.root} exists and is not a folder; choose another --out")
        for name, (kind, what) in _LAYOUT.items():
            p = self.root / name
            if p.exists() and p.is_dir() != (kind == "folder"):
                other = "folder" if kind == "file" else "file"
                raise UserError(f"{p} is a {other} where sphconv keeps its {what} {kind}; move "
                                "it away (sphconv deletes nothing) or choose another --out")
        try:
            (self.root / "cache").mkdir(parents=True, exist_ok=True)
            probe = self.root / f".write-test-{os.getpid()}"
            probe.write_text("ok")
            probe.unlink()
        except OSError as e:
            raise write_error(self.root, e, "choose a writable --out",
                              what="to the output folder") from None
        self.older_version = self.rebuilt = None
        if not (self.root / "manifest.json").exists():
            return
        try:
            fmt = manifest_version(read_manifest(self.root))
        except DamagedResults as e:
            self.rebuilt = f"{e.path} {e.problem}; this run rebuilds it from the cache"
            return
        if fmt in READABLE_VERSIONS and fmt != SCHEMA_VERSION:
            self.older_version = fmt  # run_study says that it rewrites the tables
        elif fmt != SCHEMA_VERSION:
            raise UserError(
                f"{self.root} holds results of an incompatible sphconv format ({fmt!r}, this "
                f"version writes {SCHEMA_VERSION} and reads {READABLE_VERSIONS[0]} to "
                f"{SCHEMA_VERSION}); use another --out or delete that folder")

    def acquire(self):
        """Take the run lock, or raise LockHeld naming the run that holds it."""
        self._lock.acquire()

    def release(self, quiet: bool = False):
        """Flush the cache to disk and give the lock back (always, even if the flush
        fails; ``quiet``: a failed flush is not raised, as when an error is on its way)."""
        try:
            if self._lock.held:
                self.sync()
        except UserError:
            if not quiet:
                raise
        finally:
            self._lock.release()

    def __enter__(self):
        self.prepare()
        self.acquire()
        return self

    def __exit__(self, exc_type, *exc):
        self.release(quiet=exc_type is not None)

    # ------------------------------------------------------------------ cache
    def load_cache(self):
        """Return ``(rows by case key, number of corrupt lines)``.

        A torn last line (no newline: a write cut mid-line) counts as corrupt.  Holding
        the lock (a run), the file is also repaired: rewritten without its corrupt lines
        and with one line per key (the last), so each corrupt line is reported once."""
        try:
            data = self.cache_path.read_bytes()
        except FileNotFoundError:
            return {}, 0
        except OSError as e:
            raise read_error(self.cache_path, e, "move it away; its cases are computed again") \
                from None
        *lines, tail = data.split(b"\n")
        rows, kept, bad = {}, {}, int(bool(tail.strip()))
        for raw in lines:
            if not raw.strip():
                continue
            got = _cache_entry(raw)
            if got is None:
                bad += 1
                continue
            rows[got[0]] = got[1]
            kept.pop(got[0], None)
            kept[got[0]] = raw
        if self._locked and (bad or tail or len(kept) < len(lines)):
            body = b"".join(raw + b"\n" for raw in kept.values())
            atomic_write(self.cache_path, lambda p: p.write_bytes(body), _RESUME)
        return rows, bad

    def append_cache(self, key: str, row: dict):
        """Append one finished case (a whole line, or nothing: sphconv.results.fileio.append_line).
        The line reaches the OS before this returns, so a killed process loses nothing; an
        fsync per case (against an OS crash) would cost more than a small case itself, so
        ``sync`` does it once at the end of a run."""
        line = json.dumps({"key": key, "row": row, "sha": _row_sha(row)}) + "\n"
        append_line(self.cache_path, line.encode(), _RESUME)

    def sync(self):
        """fsync the cache (a failure is a WriteError naming it)."""
        try:
            fd = os.open(self.cache_path, os.O_RDONLY | os.O_CLOEXEC)
        except FileNotFoundError:
            return
        except OSError as e:
            raise write_error(self.cache_path, e, _RESUME) from None
        try:
            os.fsync(fd)
        except OSError as e:
            raise write_error(self.cache_path, e, _RESUME) from None
        finally:
            os.close(fd)

    # ----------------------------------------------------------------- tables
    def particles_path(self, key: str) -> Path:
        return self.root / "particles" / f"{key}.parquet"

    def write_particles(self, key, x, vol, f, exact, res, error, class_names=None):
        """particles/<key>.parquet: one row per particle (columns: the user guide's
        "Per-particle files").  1D: x, volume, f, exact, gradient, error (signed), cond,
        flag, n_neighbours, class; 2D and 3D: x, y, (z), volume, f, gradient_<axis>,
        exact_<axis>, error (the norm of the vector error), cond, flag, n_neighbours,
        class.  ``error`` and ``class_names`` are computed by the caller (the norms of
        :mod:`sphconv.run.norms`): this module stores, it does not compute."""
        import pandas as pd

        make_dirs(self.root / "particles", _RESUME)
        cols: dict = {}
        if x.ndim == 1:
            cols.update(x=x, volume=vol, f=f, exact=exact, gradient=res.grad, error=error)
        else:
            axes = "xyz"[:x.shape[1]]
            cols.update({a: x[:, k] for k, a in enumerate(axes)})
            cols.update(volume=vol, f=f)
            cols.update({f"gradient_{a}": res.grad[:, k] for k, a in enumerate(axes)})
            cols.update({f"exact_{a}": exact[:, k] for k, a in enumerate(axes)})
            cols["error"] = error
        cols.update(cond=res.cond, flag=res.flag, n_neighbours=res.n_neighbours)
        if class_names is not None:
            cols["class"] = class_names
        atomic_write(self.particles_path(key), _parquet_writer(pd.DataFrame(cols)), _RESUME)

    def write_tables(self, rows: list[dict], study, extra: dict | None = None):
        """Write cases.parquet, cases.csv (one row per dict of ``rows``) and the manifest,
        last, with the identity of the tables it describes."""
        import pandas as pd

        df = pd.DataFrame(rows)
        write_table(df, self.root, "cases", _RESUME)
        manifest = {
            "schema_version": SCHEMA_VERSION,
            "study": study.name,
            "description": study.description,
            "config_path": study.path,
            "config_hash": study.config_hash,
            "config_text": study.text,
            "n_rows": len(df),
            "tables_sha": tables_sha(df),
            "scenes": [{"name": s.name, "title": s.title, "description": s.description,
                        "figures": list(s.figures), "expect": list(s.expect)} for s in study.scenes],
            **machine_info(),
            **(extra or {}),
            "written": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        }
        atomic_write_text(self.root / "manifest.json",
                          json.dumps(manifest, indent=2, default=str), _RESUME)


def _parquet_writer(df):
    """``write(path)`` of ``df`` as parquet, through a Python file (so every write of a
    table opens its file the same way)."""
    def write(path):
        with open(path, "wb") as fh:
            df.to_parquet(fh, index=False)
    return write


def write_table(df, root, stem: str, remedy: str = "") -> list[Path]:
    """Write ``df`` as ``<root>/<stem>.parquet`` and ``.csv`` (atomically); return the paths.
    A failure is a UserError naming the file (``remedy`` appended)."""
    out = []
    for suffix, write in ((".parquet", _parquet_writer(df)),
                          (".csv", lambda p: df.to_csv(p, index=False))):
        path = Path(root) / f"{stem}{suffix}"
        atomic_write(path, write, remedy)
        out.append(path)
    return out


def tables_sha(df) -> str | None:
    """The identity of a cases table that its manifest records: a hash of its (scene,
    case_id) pairs in order (None for a table without those columns)."""
    if "scene" not in df.columns or "case_id" not in df.columns:
        return None
    text = "\n".join(f"{s}\t{c}" for s, c in zip(df["scene"], df["case_id"]))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def manifest_version(manifest: dict):
    """The schema version a manifest records (``format_version`` before version 2)."""
    return manifest.get("schema_version", manifest.get("format_version"))


# ------------------------------------------------------------------ the reader


class DamagedResults(UserError):
    """A file of a results folder is missing, damaged, wrongly shaped or foreign (exit 2).
    ``path`` is the file, ``problem`` what is wrong with it, in words."""

    def __init__(self, path, problem: str, remedy: str):
        super().__init__(f"{path} {problem}; {remedy}")
        self.path, self.problem = Path(path), problem


#: Manifest keys the readers use, with the types they must have (None is allowed).
_MANIFEST_TYPES = {"schema_version": int, "format_version": int, "study": str,
                   "description": str, "config_path": str, "config_hash": str,
                   "config_text": str, "n_rows": int, "tables_sha": str, "scenes": list}
_SCENE_TYPES = {"name": str, "title": str, "description": str, "figures": list, "expect": list}


def _rerun(root, manifest=None) -> str:
    config = (manifest or {}).get("config_path") or "CONFIG"
    return f"run `sphconv run {config} --out {root}` to rewrite it from the cache"


def _results_folder(results_dir) -> Path:
    root = Path(results_dir)
    if not root.is_dir():
        what = "is not a folder" if root.exists() else "does not exist"
        raise UserError(f"results folder {root} {what}; name a folder written by `sphconv run`")
    return root


def _wrong_type(value, types) -> bool:
    return value is not None and (not isinstance(value, types) or
                                  (types is int and isinstance(value, bool)))


def _manifest_problem(m, check_scene=None) -> str | None:
    """What is wrong with the shape of a parsed manifest, or None: the keys the readers
    use and each scene; then ``check_scene(i, scene)`` on each scene, when given.

    ``check_scene`` is how a reader that uses the entries of a scene written in a
    vocabulary of a higher package validates them once, on reading: the figures
    (:func:`sphconv.plots.figures.normalise_scene_figures`, which puts the normalised
    entries in ``m``, so the drawing trusts them) or the claims
    (:func:`sphconv.claims.schema.check_scene_expectations`).  It raises a UserError
    naming the entry; this module does not import those vocabularies."""
    if not isinstance(m, dict):
        return f"holds a JSON {type(m).__name__}, not an object"
    for key, types in _MANIFEST_TYPES.items():
        if _wrong_type(m.get(key), types):
            return f"has {key} = {m[key]!r:.60}, not a {types.__name__}"
    for i, scene in enumerate(m.get("scenes") or []):
        if not isinstance(scene, dict) or not isinstance(scene.get("name"), str):
            return f"has scenes[{i}] = {scene!r:.60}, not a scene with a name"
        for key, types in _SCENE_TYPES.items():
            if _wrong_type(scene.get(key), types):
                return f"has scenes[{i}].{key} = {scene[key]!r:.60}, not a {types.__name__}"
        if check_scene is None:
            continue
        try:
            check_scene(i, scene)
        except UserError as e:  # ConfigError, naming the entry
            return f"has an invalid entry {e}"
    return None


def read_manifest(results_dir, check_scene=None) -> dict:
    """The manifest of a results folder, checked for the shape the readers rely on, and
    each scene by ``check_scene(i, scene)`` when given (:func:`_manifest_problem`).

    Raises
    ------
    UserError
        Naming manifest.json and the remedy, when the folder or the file is missing,
        the file is a folder, unreadable, not JSON (torn) or wrongly shaped
        (:class:`DamagedResults` for the last four).
    """
    root = _results_folder(results_dir)
    path = root / "manifest.json"
    if not path.exists():
        raise UserError(f"{path} is missing; run `sphconv run CONFIG --out {root}` first")
    try:
        m = json.loads(path.read_bytes())
    except IsADirectoryError:
        raise DamagedResults(path, "is a folder, not a file",
                             "move it away, then " + _rerun(root)) from None
    except OSError as e:
        raise read_error(path, e, _rerun(root)) from None
    except ValueError as e:  # not UTF-8, or not JSON: a torn or damaged file
        raise DamagedResults(path, f"is not valid JSON ({e})", _rerun(root)) from None
    problem = _manifest_problem(m, check_scene)
    if problem:
        raise DamagedResults(path, problem, _rerun(root, m if isinstance(m, dict) else None))
    return m


def read_table(root, stem: str, remedy: str):
    """The table ``<root>/<stem>.parquet`` (``.csv`` if there is no parquet file), or a
    UserError naming the file and ``remedy`` when it is missing, a folder or unreadable."""
    return _read_table(root, stem, remedy)[1]


def _read_table(root, stem: str, remedy: str):
    """``(path, table)`` of :func:`read_table`."""
    import pandas as pd

    root = Path(root)
    path = root / f"{stem}.parquet"
    if not path.exists():
        path = root / f"{stem}.csv"
    if not path.exists():
        raise UserError(f"no {stem}.parquet or {stem}.csv in {root}; {remedy}")
    if path.is_dir():
        raise DamagedResults(path, "is a folder, not a file", f"move it away, then {remedy}")
    try:
        return path, (pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path))
    except Exception as e:  # pyarrow and pandas raise several types for a damaged file
        raise read_error(path, e, remedy) from None


def _check_table(path, df, manifest, root):
    """A table written by a run (its manifest records ``n_rows``) has every column of
    the schema, numbers in its number columns, and the rows its manifest describes."""
    from sphconv.results.schema import COLUMNS

    if not isinstance(manifest.get("n_rows"), int):
        return  # a manifest written by hand: nothing recorded to check against
    missing = [c.name for c in COLUMNS if c.name not in df.columns]
    if missing:
        raise DamagedResults(path, f"lacks the columns {', '.join(missing)}",
                             _rerun(root, manifest))
    import pandas as pd

    for c in COLUMNS:
        if c.dtype != "str" and not pd.api.types.is_numeric_dtype(df[c.name]):
            raise DamagedResults(path, f"has non-numbers in its {c.dtype} column {c.name}",
                                 _rerun(root, manifest))
    why = []
    if manifest["n_rows"] != len(df):
        why.append(f"it records {manifest['n_rows']} rows, the table has {len(df)}")
    elif manifest.get("tables_sha") and manifest["tables_sha"] != tables_sha(df):
        why.append("its case ids are not the table's")
    names = {s["name"] for s in manifest.get("scenes") or []}
    foreign = sorted(set(map(str, df["scene"])) - names)
    if foreign:
        why.append(f"the table has scenes {', '.join(foreign)} it does not list")
    if why:
        raise DamagedResults(root / "manifest.json", f"does not describe {path} ({'; '.join(why)}): "
                             "they were written by different runs", _rerun(root, manifest))


def read_cases(results_dir, manifest: dict | None = None):
    """The cases table of a results folder, in the current schema, checked.

    ``manifest`` is the folder's manifest when the caller has already read it (with
    :func:`read_manifest`).

    Reads cases.parquet (cases.csv if there is no parquet file), fills a missing
    ``message`` with "" and a missing ``status`` with "ok", and upgrades a table of an
    older schema version: the version the manifest records, else the one its columns
    show (``sphconv.results.schema.infer_version``).  A table written by a run must have every
    column of the schema and the rows its manifest records (their number and identity,
    ``tables_sha``).  Raises UserError, naming the file and saying what to do, when the
    table is missing, a folder, unreadable, wrongly shaped, foreign to its manifest, or
    of a version this code cannot read.
    """
    root = _results_folder(results_dir)
    if manifest is None and (root / "manifest.json").exists():
        manifest = read_manifest(root)
    path, df = _read_table(root, "cases", f"run `sphconv run CONFIG --out {root}` first"
                          if not (root / "cache").exists() else _rerun(root, manifest))
    version = manifest_version(manifest) if manifest is not None else None
    source = root / "manifest.json"
    if version is None:  # no manifest, or one that records no version (written by hand)
        version, source = infer_version(df.columns), "its columns"
    try:
        df = upgrade(df, version)
    except ValueError as e:
        raise UserError(f"{path} cannot be read by this sphconv ({e}, as {source} records); "
                        "run `sphconv run CONFIG` again to rewrite it, or use the sphconv that "
                        "wrote it") from None
    _check_table(path, df, manifest or {}, root)
    if "message" in df.columns:
        df["message"] = df["message"].astype(object).where(df["message"].notna(), "").astype(str)
    if "status" in df.columns:
        df["status"] = df["status"].fillna("ok").astype(str)
    return df
