"""Results folder: tables, manifest, case cache, per-particle files and a run lock.

Layout of ``results/<study>/``::

    cases.parquet, cases.csv   one row per (scene, case), the same rows in both; the
                               columns are declared in sphconv.schema
    manifest.json              schema version, config text and hash, git commit,
                               versions, machine, times
    cache/cases.jsonl          one line per finished case, each with a checksum
    particles/<case_id>.parquet  per-particle values, for cases asked with --particles
    .lock                      held by a running ``sphconv run``

Every table is written to a temporary file and renamed into place
(:func:`atomic_write`, the one writer of every table under results/), so a crash
never leaves a half-written table.  A cache line whose checksum does not match
is reported and its case recomputed, never used.

Versions
--------
The manifest records ``schema_version`` (:data:`sphconv.schema.SCHEMA_VERSION`).
:func:`read_cases`, the one reader of a cases table, upgrades a table of an older
version as it reads it (``sphconv.schema.upgrade``), so ``plot``, ``check`` and
``matrix`` read results written by older code.  A run into a folder of an older
version rewrites its tables in the current version; its cached cases cannot be
reused (their keys hash the old case fields), so they are computed again.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import socket
from pathlib import Path

from .errors import UserError
from .machine import machine_info
from .schema import READABLE_VERSIONS, SCHEMA_VERSION, infer_version, upgrade

__all__ = ["Store", "SCHEMA_VERSION", "read_cases", "read_manifest", "machine_info",
           "atomic_write", "write_table", "manifest_version"]



def atomic_write(path: Path, write):
    """Write ``path`` through ``write(tmp)`` on a temporary file renamed into place:
    readers see the old file or the new one, never a part (``os.replace`` is atomic
    within a folder).  The temporary file is removed if ``write`` raises."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _row_sha(row: dict) -> str:
    return hashlib.sha256(json.dumps(row, sort_keys=True).encode()).hexdigest()[:16]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class Store:
    """A results folder (see the module docstring)."""

    def __init__(self, root):
        self.root = Path(root)
        self.cache_path = self.root / "cache" / "cases.jsonl"
        self.lock_path = self.root / ".lock"
        self._locked = False
        #: The schema version of the folder's tables when ``prepare`` found an older one.
        self.older_version = None

    # ---------------------------------------------------------- safety checks
    def prepare(self):
        """Create the folder, check it is writable and of a format this code writes or
        upgrades (an older version sets ``older_version``; a run rewrites its tables)."""
        if self.root.exists() and not self.root.is_dir():
            raise UserError(f"output folder {self.root} exists and is not a folder; choose another --out")
        try:
            (self.root / "cache").mkdir(parents=True, exist_ok=True)
            probe = self.root / f".write-test-{os.getpid()}"
            probe.write_text("ok")
            probe.unlink()
        except OSError as e:
            raise UserError(f"cannot write to the output folder {self.root}: {e.strerror or e}; "
                            "choose a writable --out") from None
        self.older_version = None
        manifest = self.root / "manifest.json"
        if manifest.exists():
            try:
                fmt = manifest_version(json.loads(manifest.read_text()))
            except (OSError, ValueError, AttributeError):
                fmt = "unreadable"
            if fmt in READABLE_VERSIONS and fmt != SCHEMA_VERSION:
                self.older_version = fmt  # run_study says that it rewrites the tables
            elif fmt != SCHEMA_VERSION:
                raise UserError(
                    f"{self.root} holds results of an incompatible sphconv format ({fmt!r}, this "
                    f"version writes {SCHEMA_VERSION} and reads {READABLE_VERSIONS[0]} to "
                    f"{SCHEMA_VERSION}); use another --out or delete that folder")

    def acquire(self):
        """Take the run lock, or raise UserError naming the run that holds it."""
        me = f"{os.getpid()} {socket.gethostname()} {_dt.datetime.now().isoformat(timespec='seconds')}"
        for _ in range(2):
            try:
                fd = os.open(self.lock_path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    pid_s, host, started = (self.lock_path.read_text().split() + ["?", "?", "?"])[:3]
                    pid = int(pid_s)
                except (OSError, ValueError):
                    pid, host, started = -1, "?", "?"
                if host == socket.gethostname() and pid > 0 and not _pid_alive(pid):
                    self.lock_path.unlink(missing_ok=True)  # stale: its process is gone
                    continue
                raise UserError(
                    f"another sphconv run (pid {pid} on {host}, started {started}) is writing to "
                    f"{self.root}; wait for it to finish, use another --out, or delete "
                    f"{self.lock_path} if that run is dead") from None
            with os.fdopen(fd, "w") as fh:
                fh.write(me)
            self._locked = True
            return
        raise UserError(f"could not take the lock {self.lock_path}")  # pragma: no cover

    def release(self):
        self.sync()
        if self._locked:
            self.lock_path.unlink(missing_ok=True)
            self._locked = False

    def __enter__(self):
        self.prepare()
        self.acquire()
        return self

    def __exit__(self, *exc):
        self.release()

    # ------------------------------------------------------------------ cache
    def load_cache(self):
        """Return ``(rows by case key, number of corrupt lines)``."""
        rows, bad = {}, 0
        if not self.cache_path.exists():
            return rows, 0
        with open(self.cache_path, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                line = line.strip()
                if not line:
                    continue
                try:
                    entry = json.loads(line)
                    row = entry["row"]
                    if entry["sha"] != _row_sha(row):
                        raise ValueError("checksum mismatch")
                    rows[entry["key"]] = row
                except (ValueError, KeyError, TypeError):
                    bad += 1
        return rows, bad

    def append_cache(self, key: str, row: dict):
        """Append one finished case.  The line reaches the OS before this returns, so a
        killed process loses nothing; an fsync per case (against an OS crash) would cost
        more than a small case itself, so ``sync`` does it once at the end of a run."""
        line = json.dumps({"key": key, "row": row, "sha": _row_sha(row)}) + "\n"
        with open(self.cache_path, "a", encoding="utf-8") as fh:
            fh.write(line)

    def sync(self):
        if self.cache_path.exists():
            with open(self.cache_path, "a", encoding="utf-8") as fh:
                os.fsync(fh.fileno())

    # ----------------------------------------------------------------- tables
    def particles_path(self, key: str) -> Path:
        return self.root / "particles" / f"{key}.parquet"

    def write_particles(self, key, x, vol, f, exact, res):
        import pandas as pd

        (self.root / "particles").mkdir(exist_ok=True)
        df = pd.DataFrame({"x": x, "volume": vol, "f": f, "exact": exact, "gradient": res.grad,
                           "error": res.grad - exact, "cond": res.cond, "flag": res.flag,
                           "n_neighbours": res.n_neighbours})
        atomic_write(self.particles_path(key), lambda p: df.to_parquet(p, index=False))

    def write_tables(self, rows: list[dict], study, extra: dict | None = None):
        """Write cases.parquet, cases.csv (one row per dict of ``rows``) and the manifest."""
        import pandas as pd

        df = pd.DataFrame(rows)
        write_table(df, self.root, "cases")
        manifest = {
            "schema_version": SCHEMA_VERSION,
            "study": study.name,
            "description": study.description,
            "config_path": study.path,
            "config_hash": study.config_hash,
            "config_text": study.text,
            "n_rows": len(df),
            "scenes": [{"name": s.name, "title": s.title, "description": s.description,
                        "figures": list(s.figures), "expect": list(s.expect)} for s in study.scenes],
            **machine_info(),
            **(extra or {}),
            "written": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        }
        atomic_write(self.root / "manifest.json",
                      lambda p: p.write_text(json.dumps(manifest, indent=2, default=str)))


def write_table(df, root, stem: str) -> list[Path]:
    """Write ``df`` as ``<root>/<stem>.parquet`` and ``.csv`` (atomically); return the paths."""
    out = []
    for suffix, write in ((".parquet", lambda p: df.to_parquet(p, index=False)),
                          (".csv", lambda p: df.to_csv(p, index=False))):
        path = Path(root) / f"{stem}{suffix}"
        atomic_write(path, write)
        out.append(path)
    return out


def manifest_version(manifest: dict):
    """The schema version a manifest records (``format_version`` before version 2)."""
    return manifest.get("schema_version", manifest.get("format_version"))


def read_cases(results_dir, manifest: dict | None = None):
    """The cases table of a results folder, in the current schema.

    ``manifest`` is the folder's manifest when the caller has already read it.

    Reads cases.parquet (cases.csv if there is no parquet file), fills a missing
    ``message`` with "" and a missing ``status`` with "ok", and upgrades a table of an
    older schema version: the version the manifest records, else the one its columns
    show (``sphconv.schema.infer_version``).  Raises UserError, saying what to do, when
    the table is missing, unreadable, or of a version this code cannot read.
    """
    import pandas as pd

    root = Path(results_dir)
    path = root / "cases.parquet"
    if not path.exists():
        path = root / "cases.csv"
    if not path.exists():
        raise UserError(f"no cases.parquet or cases.csv in {root}; run `sphconv run CONFIG` first")
    try:
        df = pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)
    except Exception as e:  # pyarrow and pandas raise several types for a damaged file
        raise UserError(f"{path} is unreadable ({e}); run `sphconv run CONFIG` again to "
                        "rewrite it from the cache") from None
    if manifest is None and (root / "manifest.json").exists():
        manifest = read_manifest(root)
    version = manifest_version(manifest) if manifest is not None else None
    if version is None:  # no manifest, or one that records no version (written by hand)
        version = infer_version(df.columns)
    try:
        df = upgrade(df, version)
    except ValueError as e:
        raise UserError(f"{path} cannot be read by this sphconv ({e}); run `sphconv run "
                        "CONFIG` again to rewrite it, or use the sphconv that wrote it") from None
    if "message" in df.columns:
        df["message"] = df["message"].astype(object).where(df["message"].notna(), "").astype(str)
    if "status" in df.columns:
        df["status"] = df["status"].fillna("ok").astype(str)
    return df


def read_manifest(results_dir) -> dict:
    """The manifest of a results folder; UserError when it is missing or unreadable."""
    path = Path(results_dir) / "manifest.json"
    if not path.exists():
        raise UserError(f"no manifest.json in {results_dir}; run `sphconv run CONFIG` first")
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise UserError(f"{path} is unreadable ({e}); run `sphconv run CONFIG` again") from None
