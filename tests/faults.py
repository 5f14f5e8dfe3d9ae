"""Fault injection shared by test_faults, test_damaged and test_lock.

``TINY`` is a study of four cases of a few dozen particles (about 0.3 s a run), with
one claim and the default figure, so that every command has something to read and
write.  ``tiny_config(folder)`` writes it as ``folder/tiny.toml``.

:class:`WriteFaults` fails writes under one folder as the operating system would:
every *write event* (a file opened for writing, a rename into place, a folder made)
is seen through a Python audit hook (``sys.addaudithook``), so the enumeration covers
every write site of every command, including those of pandas and matplotlib, without
naming them.  ``faults.count()`` lists the events of a clean command;
``faults.fail(k, code)`` makes the k-th event raise ``OSError(code)`` (and, with
``sticky``, every later one too: a full disk stays full).  The audit hook cannot be
removed once added; it is added on first use and does nothing while no
``WriteFaults`` is active.

The tests run as root, for whom permission bits do not stop a write, so EROFS and
EACCES are injected the same way; a real file-size limit (``RLIMIT_FSIZE``) is
applied to a subprocess in test_faults.
"""
from __future__ import annotations

import errno
import os
import re
import sys
from pathlib import Path

import pandas as pd
from click.testing import CliRunner

from sphconv.cli.main import main
from sphconv.results.schema import columns_of

TINY = """\
[study]
name = "tiny"
description = "four tiny cases, for fault injection"

[defaults]
domain = [0.0, 2.0]
layout = "nodes"
kernel = "cubic_spline"
timing = { budget_s = 0.0, min_repeats = 1, max_repeats = 1 }

[[scenes]]
name = "q"
title = "quadratic"
functions = [{ name = "power", p = 2 }]
methods = ["sph", "rk2"]
eta = [2.0]
dx = [0.1, 0.05]
expect = [{ kind = "exact", claim = "rk2 is exact", select = { method = "rk2" } }]
"""

#: The errno values a write failure is injected with, in turn: disk full, quota,
#: file-size limit, read-only file system, permission denied, I/O error.
CODES = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EIO)

#: Columns that differ between two runs of the same cases (timings and where they ran).
VOLATILE = set(columns_of("timing")) | {"host"}

_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC
_TMP = re.compile(r"^\.(.+)\.tmp-\d+$")


def tiny_config(folder: Path, name: str = "tiny", text: str = TINY) -> Path:
    path = Path(folder) / f"{name}.toml"
    path.write_text(text)
    return path


def invoke(*args):
    """``sphconv ARGS`` in this process; a traceback would show as ``res.exception``
    being something other than SystemExit."""
    return CliRunner().invoke(main, [str(a) for a in args])


def assert_no_traceback(res):
    assert res.exception is None or isinstance(res.exception, SystemExit), \
        (res.output, repr(res.exception))
    assert "Traceback" not in res.output, res.output


def stable_table(root: Path) -> pd.DataFrame:
    """The cases table without the columns that differ between runs, in a fixed order."""
    df = pd.read_parquet(Path(root) / "cases.parquet")
    df = df[[c for c in df.columns if c not in VOLATILE]]
    return df.sort_values(["scene", "case_id"]).reset_index(drop=True)


def leftovers(root: Path) -> list[str]:
    """Temporary files a write left behind (none may be)."""
    return sorted(p.name for p in Path(root).rglob(".*")
                  if _TMP.match(p.name) or p.name.startswith(".write-test"))


def target_of(path: str) -> Path:
    """The file a write event is for: the final name of a temporary file."""
    p = Path(path)
    m = _TMP.match(p.name)
    return p.with_name(m.group(1)) if m else p


class WriteFaults:
    """Sees, or fails, the write events under ``root`` (see the module docstring)."""

    _active: WriteFaults | None = None
    _installed = False

    def __init__(self, root):
        self.root = os.path.abspath(root)
        self.events: list[tuple[str, str]] = []
        self.fail_at, self.code, self.sticky = None, errno.ENOSPC, False
        if not WriteFaults._installed:
            sys.addaudithook(_hook)
            WriteFaults._installed = True

    def count(self):
        """Record the events, fail none (a context manager)."""
        self.fail_at = None
        return self

    def fail(self, k: int, code: int, sticky: bool = False):
        """Fail the k-th event (0-based) with ``code`` (``sticky``: and every later one)."""
        self.fail_at, self.code, self.sticky = k, code, sticky
        return self

    def __enter__(self):
        self.events = []
        WriteFaults._active = self
        return self

    def __exit__(self, *exc):
        WriteFaults._active = None

    def _see(self, event, path):
        if path != self.root and not path.startswith(self.root + os.sep):
            return
        k = len(self.events)
        self.events.append((event, path))
        if self.fail_at is not None and (k == self.fail_at or (self.sticky and k > self.fail_at)):
            raise OSError(self.code, os.strerror(self.code), path)


def _hook(event, args):
    faults = WriteFaults._active
    if faults is None:
        return
    if event == "open":
        path, mode, flags = args
        if isinstance(path, (str, os.PathLike)) and (flags or 0) & _WRITE_FLAGS:
            faults._see(event, os.path.abspath(path))
    elif event in ("os.rename", "os.mkdir"):
        path = args[1] if event == "os.rename" else args[0]
        if isinstance(path, (str, os.PathLike)):
            faults._see(event, os.path.abspath(path))
