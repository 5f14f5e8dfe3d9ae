"""Results folder: tables, manifest, case cache, per-particle files and a run lock.

Layout of ``results/<study>/``::

    cases.parquet, cases.csv   one row per (scene, case), the same rows in both
    manifest.json              config text and hash, git commit, versions, machine, times
    cache/cases.jsonl          one line per finished case, each with a checksum
    particles/<case_id>.parquet  per-particle values, for cases asked with --particles
    .lock                      held by a running ``sphconv run``

Every table is written to a temporary file and renamed into place, so a crash
never leaves a half-written table.  A cache line whose checksum does not match
is reported and its case recomputed, never used.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import platform
import socket
import subprocess
import sys
from pathlib import Path

from .errors import UserError

__all__ = ["Store", "FORMAT_VERSION", "read_cases", "read_manifest", "machine_info"]

FORMAT_VERSION = 1


def _atomic_write(path: Path, write):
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

    # ---------------------------------------------------------- safety checks
    def prepare(self):
        """Create the folder, check it is writable and of a compatible format."""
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
        manifest = self.root / "manifest.json"
        if manifest.exists():
            try:
                fmt = json.loads(manifest.read_text()).get("format_version")
            except (OSError, ValueError):
                fmt = "unreadable"
            if fmt != FORMAT_VERSION:
                raise UserError(
                    f"{self.root} holds results of an incompatible sphconv format ({fmt!r}, this "
                    f"version writes {FORMAT_VERSION}); use another --out or delete that folder")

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
        _atomic_write(self.particles_path(key), lambda p: df.to_parquet(p, index=False))

    def write_tables(self, rows: list[dict], study, extra: dict | None = None):
        import pandas as pd

        df = pd.DataFrame(rows)
        _atomic_write(self.root / "cases.parquet", lambda p: df.to_parquet(p, index=False))
        _atomic_write(self.root / "cases.csv", lambda p: df.to_csv(p, index=False))
        manifest = {
            "format_version": FORMAT_VERSION,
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
        _atomic_write(self.root / "manifest.json",
                      lambda p: p.write_text(json.dumps(manifest, indent=2, default=str)))


def _git_info():
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                                text=True, timeout=10).stdout.strip() or None
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--", "."], cwd=here.parent,
                                    capture_output=True, text=True, timeout=10).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        commit, dirty = None, None
    return commit, dirty


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict:
    """Versions, machine and thread count, as recorded in every manifest."""
    import llvmlite
    import numba
    import numpy
    import pandas
    import pyarrow

    from . import __version__

    commit, dirty = _git_info()
    return {
        "sphconv_version": __version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "python": sys.version.split()[0],
        "numpy": numpy.__version__,
        "numba": numba.__version__,
        "llvmlite": llvmlite.__version__,
        "pandas": pandas.__version__,
        "pyarrow": pyarrow.__version__,
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "threads": numba.get_num_threads(),
        "threading_layer": _threading_layer(),
        "host": socket.gethostname(),
        "platform": platform.platform(),
    }


def _threading_layer():
    import numba

    try:
        return numba.threading_layer()
    except ValueError:  # no parallel function has run yet
        return None


def read_cases(results_dir):
    """Read cases.parquet, with a clear error when it is missing or unreadable."""
    import pandas as pd

    path = Path(results_dir) / "cases.parquet"
    if not path.exists():
        raise UserError(f"no cases.parquet in {results_dir}; run `sphconv run CONFIG` first")
    try:
        return pd.read_parquet(path)
    except Exception as e:  # pyarrow raises several types for a damaged file
        raise UserError(f"{path} is unreadable ({e}); run `sphconv run CONFIG` again to rewrite it") from None


def read_manifest(results_dir) -> dict:
    path = Path(results_dir) / "manifest.json"
    if not path.exists():
        raise UserError(f"no manifest.json in {results_dir}; run `sphconv run CONFIG` first")
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise UserError(f"{path} is unreadable ({e}); run `sphconv run CONFIG` again") from None
