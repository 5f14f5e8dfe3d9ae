"""The run lock of a results folder: one ``sphconv run`` writes a folder at a time.

Contract
--------
``RunLock(path).acquire()`` takes the lock or raises :class:`LockHeld` (a UserError,
exit 2) naming the pid, host and start time of the run that holds it;
``release()`` gives it back.  Exactly one of any number of processes racing for a
lock gets it, whatever the lock file held before.

How: the lock is an exclusive ``fcntl.flock`` on the open lock file, kept open for
the whole run.  The kernel grants it to one open file at a time and drops it when
its process ends, however it ends (``kill -9`` included).  So a lock file left
behind by a dead run is simply not locked: an empty, unreadable or garbled lock file,
or one naming a dead process, is taken like a missing one, and there is no
staleness to guess.  The holder then writes its pid, host and start time into the
file (JSON), for the message a loser prints.  Releasing removes the file before
closing it; a process that opened the file just before the removal and locks it after
finds that the path no longer names the file it locked, and tries again on a new one.
flock works across machines on NFS (Linux maps it to NFS byte-range locks).

A lock file of the old format (``PID HOST STARTED``, written by a sphconv before this
scheme, which took no flock) that names a live process on this host is respected.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import socket
import time
from pathlib import Path

from sphconv.errors import UserError
from sphconv.results.fileio import write_error

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX (Windows): acquire says so
    fcntl = None

__all__ = ["RunLock", "LockHeld"]

#: Times ``acquire`` tries again when the lock file is replaced under it (a holder
#: releasing at that moment); more would mean a pathological stream of runs.
_ATTEMPTS = 50


class LockHeld(UserError):
    """Another live run holds the lock; the message names it (exit 2)."""


class RunLock:
    """An exclusive lock on the file ``path`` (see the module docstring)."""

    def __init__(self, path):
        self.path = Path(path)
        self._fd = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self):
        """Take the lock, or raise LockHeld naming its holder (a failure to create or
        write the lock file is :func:`sphconv.results.fileio.write_error`'s error)."""
        if self._fd is not None:
            return
        if fcntl is None:  # pragma: no cover
            raise UserError("the run lock needs a POSIX system (fcntl.flock)")
        for _ in range(_ATTEMPTS):
            fd = self._open()
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise LockHeld(self._held_message(self._holder())) from None
            except OSError as e:  # e.g. ENOLCK: a file system without locks
                os.close(fd)
                raise write_error(self.path, e, "use a results folder on a local disk") from None
            if not self._names(fd):  # released and removed meanwhile: lock the new file
                os.close(fd)
                continue
            legacy = _legacy_holder(os.pread(fd, 4096, 0))
            if legacy is not None:
                os.close(fd)
                raise LockHeld(self._held_message(legacy, legacy=True))
            try:
                self._write_holder(fd)
            except OSError as e:
                os.close(fd)
                raise write_error(self.path, e) from None
            self._fd = fd
            return
        raise LockHeld(f"could not take the lock {self.path}: it was replaced {_ATTEMPTS} times "
                       "while trying; other runs keep starting on this folder")

    def release(self):
        """Give the lock back and remove the lock file (nothing if not held)."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            if self._names(fd):
                self.path.unlink()
        except OSError:  # a lock file left behind is not locked: the next run takes it
            pass
        finally:
            os.close(fd)  # drops the flock

    def __enter__(self):
        self.acquire()
        return self

    def __exit__(self, *exc):
        self.release()

    # ------------------------------------------------------------------ parts
    def _open(self) -> int:
        try:
            return os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except IsADirectoryError:
            raise UserError(f"{self.path} is a folder where sphconv keeps its run lock file; "
                            "move it away or choose another --out") from None
        except OSError as e:
            raise write_error(self.path, e) from None

    def _names(self, fd: int) -> bool:
        """Whether ``self.path`` still names the file open as ``fd``."""
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            return False
        mine = os.fstat(fd)
        return (st.st_dev, st.st_ino) == (mine.st_dev, mine.st_ino)

    def _write_holder(self, fd: int):
        me = {"pid": os.getpid(), "host": socket.gethostname(),
              "started": _dt.datetime.now().astimezone().isoformat(timespec="seconds")}
        data = json.dumps(me).encode()
        os.ftruncate(fd, 0)
        view = memoryview(data)
        offset = 0
        while offset < len(data):
            offset += os.pwrite(fd, view[offset:], offset)

    def _holder(self) -> dict:
        """The holder's record.  The instant after the holder took the lock, the file
        may still be empty or hold what a dead run left, so such a record is read again
        for a moment (then given as it is)."""
        rec = {}
        for _ in range(20):
            try:
                text = self.path.read_bytes()
            except OSError:
                text = b""
            rec = _record(text)
            if rec and not _dead_here(rec):
                return rec
            time.sleep(0.01)
        return rec

    def _held_message(self, rec: dict, legacy: bool = False) -> str:
        who = (f"pid {rec.get('pid', '?')} on {rec.get('host', '?')}, started "
               f"{rec.get('started', '?')}")
        text = f"another sphconv run ({who}) is writing to {self.path.parent}; wait for it to " \
               "finish or use another --out"
        if legacy:
            text += (f" (the lock file {self.path} was written by an older sphconv; delete it "
                     "if that run is dead)")
        return text


def _record(text: bytes) -> dict:
    """The holder record in a lock file's text: the JSON object, else the old format's
    three fields, else {}."""
    try:
        rec = json.loads(text)
        if isinstance(rec, dict):
            return rec
    except ValueError:
        pass
    return _legacy_holder(text, respected_only=False) or {}


def _legacy_holder(text: bytes, respected_only: bool = True):
    """The holder of an old-format lock file (``PID HOST STARTED``), if the text is one;
    with ``respected_only``, only if it may be alive (another host, or a live process
    on this one), as the old scheme judged; else None."""
    try:
        pid_s, host, started = text.decode().split()[:3]
        pid = int(pid_s)
    except (UnicodeDecodeError, ValueError):
        return None
    rec = {"pid": pid, "host": host, "started": started}
    if respected_only and (pid <= 0 or _dead_here(rec)):
        return None
    return rec


def _dead_here(rec: dict) -> bool:
    """Whether a holder record names a process of this host that is gone."""
    pid = rec.get("pid")
    return (rec.get("host") == socket.gethostname() and isinstance(pid, int)
            and not _pid_alive(pid))


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):
        return False
    except PermissionError:
        return True
    return True
