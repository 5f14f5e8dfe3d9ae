"""Every write under a results folder, and what a failed read or write tells the user.

Contract
--------
* :func:`atomic_write` writes a file through a temporary file renamed into place:
  a reader sees the old file or the new one, never a part, and a failure leaves the
  old file as it was and no temporary file behind.  Tables, the manifest, figures,
  reports and the README's generated blocks are all written this way.
* :func:`append_line` appends one line to a line file (the case cache).  A failed
  append is cut back to where it started, and a last line without its newline (a
  write cut mid-line by an earlier crash) is cut off before the next append, so no
  line is ever glued onto a torn one.
* Every failure is raised as a :class:`~sphconv.errors.UserError` naming the file and
  the cause, never as a bare OSError: :func:`write_error` classifies it.

Exit codes (``sphconv`` prints the message, no traceback):

* 3 (:class:`WriteError`): the system refused a write: the disk is full, a file-size
  limit, a read-only file system, permission denied, an I/O error.  Nothing written
  before is lost: tables and reports are replaced whole or not at all, finished cases
  stay in the cache, and the run lock is released.
* 2 (:class:`~sphconv.errors.UserError`): the path is wrong as given: its folder does
  not exist, a file stands where a folder is needed or the other way round.
"""
from __future__ import annotations

import errno
import os
from pathlib import Path

from sphconv.errors import UserError

__all__ = ["WriteError", "EXIT_WRITE", "atomic_write", "atomic_write_text", "append_line",
           "make_dirs", "write_error", "os_error", "read_error", "read_text", "os_error_text"]

#: Exit code of a write the system refused (see the module docstring).
EXIT_WRITE = 3

#: errno values that mean "the path is wrong as given" (exit 2, not 3).
_PATH_ERRNOS = {errno.ENOENT, errno.ENOTDIR, errno.EISDIR, errno.EEXIST, errno.ENAMETOOLONG,
                errno.ELOOP}

#: What to do about each common cause (beyond its strerror).
_HINTS = {
    errno.ENOSPC: "free some space",
    errno.EDQUOT: "free some space or raise the quota",
    errno.EFBIG: "a file-size limit is set (see `ulimit -f`): raise it",
    errno.EACCES: "make it writable",
    errno.EIO: "check the disk",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.EISDIR: "a folder stands where the file should be; move it away",
}


class WriteError(UserError):
    """The system refused a write (disk full, file-size limit, read-only, permission,
    I/O error): the CLI prints the message and exits with :data:`EXIT_WRITE`."""

    exit_code = EXIT_WRITE


def os_error_text(exc: OSError) -> str:
    """The cause of ``exc`` in words, with its errno name, e.g. "No space left on device
    (ENOSPC)"; the text of an OSError without an errno (pyarrow raises some) as it is."""
    code = exc.errno
    if code is None:
        return str(exc) or type(exc).__name__
    name = errno.errorcode.get(code, str(code))
    return f"{exc.strerror or os.strerror(code)} ({name})"


def write_error(path, exc: OSError, remedy: str = "", what: str = "") -> UserError:
    """The error to raise when writing ``path`` failed with ``exc``: a message naming the
    path (after ``what``, e.g. "to the output folder"), the cause and what to do
    (``remedy`` is appended); a :class:`WriteError` (exit 3) unless the path is wrong as
    given (exit 2, see the module docstring)."""
    path = Path(path)
    code = exc.errno
    if code == errno.ENOENT:
        hint = f"its folder {path.parent} does not exist; create it or choose another path"
    else:
        hint = _HINTS.get(code, "")
    text = f"cannot write {what + ' ' if what else ''}{path}: {os_error_text(exc)}"
    text += "".join(f"; {h}" for h in (hint, remedy) if h)
    return (UserError if code in _PATH_ERRNOS else WriteError)(text)


def os_error(exc: OSError) -> UserError:
    """A UserError for an OSError that no read or write site turned into one (the CLI's
    last resort): the file, the cause and a hint; exit 3 or 2 as :func:`write_error`."""
    where = f"{exc.filename}: " if exc.filename else ""
    hint = _HINTS.get(exc.errno, "")
    text = f"{where}{os_error_text(exc)}" + (f"; {hint}" if hint else "")
    return (UserError if exc.errno in _PATH_ERRNOS else WriteError)(text)


def read_error(path, exc: BaseException, remedy: str) -> UserError:
    """A UserError (exit 2) for a file that exists but cannot be read as what it should
    be: ``"<path> is unreadable (<cause>); <remedy>"``."""
    cause = os_error_text(exc) if isinstance(exc, OSError) else f"{type(exc).__name__}: {exc}"
    return UserError(f"{path} is unreadable ({cause}); {remedy}")


def read_text(path, remedy: str = "write it again") -> str:
    """The UTF-8 text of ``path``; UserError naming it when it is missing, a folder or
    unreadable."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise read_error(path, e, remedy) from None


def make_dirs(path, remedy: str = "") -> Path:
    """Create the folder ``path`` and its parents (present already is fine); a failure is
    :func:`write_error`'s error."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        if isinstance(e, FileExistsError):
            raise UserError(f"{path} is a file where a folder should be; move it away or "
                            "choose another path") from None
        raise write_error(path, e, remedy) from None
    return path


def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def atomic_write(path, write, remedy: str = ""):
    """Write ``path`` through ``write(tmp)`` on a temporary file beside it, renamed into
    place: readers see the old file or the new one, never a part (``os.replace`` is
    atomic within a folder).  If ``write`` or the rename fails, the temporary file is
    removed, ``path`` is left as it was, and the OSError is raised as
    :func:`write_error`'s error (``remedy`` appended to its message)."""
    path = Path(path)
    tmp = _tmp_name(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as e:
        raise write_error(path, e, remedy) from None
    finally:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:  # pragma: no cover - a folder that refuses even this
            pass


def atomic_write_text(path, text: str, remedy: str = ""):
    """:func:`atomic_write` of ``text`` (UTF-8)."""
    atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"), remedy)


def _write_all(fd: int, data: bytes):
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _last_newline_end(fd: int, size: int) -> int:
    """The offset just after the last b"\\n" of the open file (0 if none)."""
    end = size
    while end > 0:
        start = max(0, end - 65536)
        chunk = os.pread(fd, end - start, start)
        i = chunk.rfind(b"\n")
        if i >= 0:
            return start + i + 1
        end = start
    return 0


def append_line(path, line: bytes, remedy: str = ""):
    """Append ``line`` (one line, ending with b"\\n") to the file ``path``, creating it.

    A last line of the file without its newline (torn by an earlier crash or failure)
    is cut off first; if this write fails part-way, the file is cut back to its length
    before it, so the file always ends with a whole line.  The line reaches the OS
    before this returns (no buffering), so a killed process loses nothing appended.
    A failure is :func:`write_error`'s error.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as e:
        raise write_error(path, e, remedy) from None
    try:
        size = os.fstat(fd).st_size
        if size and os.pread(fd, 1, size - 1) != b"\n":
            size = _last_newline_end(fd, size)
            os.ftruncate(fd, size)
        try:
            _write_all(fd, line)
        except OSError:
            try:
                os.ftruncate(fd, size)
            except OSError:  # the next append cuts the torn line instead
                pass
            raise
    except OSError as e:
        raise write_error(path, e, remedy) from None
    finally:
        os.close(fd)
