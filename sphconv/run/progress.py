"""The progress display of ``sphconv run``, on stderr.

``Progress(stream)`` is the ``progress(done, total, label)`` callback of
``sphconv.run.runner.run_study``: the runner calls it before the first case (so the display
is there before anything compiles), when a case starts (``label`` names it) and when
one finishes.  On a terminal one line is redrawn in place::

    [ 12/264]   5%  rk2 eta=3 dx=0.000977 N=2049   0:04 elapsed, ETA 0:41

elsewhere (a log file, CI) a line is written every 5% of the cases and at the end.
Compile notes (``sphconv.compilenote``) go through ``note``, which clears the line,
writes the note and draws the line again.

ETA: the time per finished case so far, without the seconds spent compiling (one-off
costs that later cases do not pay), times the cases left.
"""
from __future__ import annotations

import sys
import time

__all__ = ["Progress", "format_duration"]


def format_duration(seconds: float) -> str:
    """``m:ss`` (or ``h:mm:ss``) of a non-negative number of seconds."""
    s = int(round(max(0.0, seconds)))
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """Progress of a run on ``stream`` (default stderr); see the module docstring."""

    def __init__(self, stream=None, tty: bool | None = None, clock=time.monotonic,
                  one_off_s=None):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.clock = clock
        self.started = clock()
        # seconds of one-off costs so far (default: sphconv.compilenote's first calls)
        if one_off_s is None:
            from sphconv.compilenote import first_call_seconds as one_off_s
        self.one_off_s = one_off_s
        self._one_off_at_start = one_off_s()
        self.done = self.total = 0
        self.label = ""
        self._shown = False
        self._last_logged = -1

    def eta_s(self) -> float | None:
        """Seconds left by the rate of the finished cases (compiling excluded)."""
        if self.done == 0:
            return None
        one_off = self.one_off_s() - self._one_off_at_start
        work = max(0.0, self.clock() - self.started - one_off)
        return work / self.done * (self.total - self.done)

    def line(self) -> str:
        width = len(str(self.total))
        pct = 100.0 * self.done / self.total if self.total else 100.0
        eta = self.eta_s()
        tail = f"{format_duration(self.clock() - self.started)} elapsed"
        tail += f", ETA {format_duration(eta)}" if eta is not None else ""
        return f"[{self.done:>{width}}/{self.total}] {pct:3.0f}%  {self.label}   {tail}"

    def __call__(self, done: int, total: int, label: str) -> None:
        self.done, self.total, self.label = done, total, label
        if self.tty:
            self.stream.write("\r\033[K" + self.line())
            self.stream.flush()
            self._shown = True
            return
        step = max(1, total // 20)
        if done != self._last_logged and (done == total or done % step == 0):
            self._last_logged = done
            self.stream.write(self.line() + "\n")
            self.stream.flush()

    def note(self, message: str) -> None:
        """Write ``message`` on a line of its own, keeping the progress line below it."""
        if self.tty and self._shown:
            self.stream.write("\r\033[K" + message + "\n" + self.line())
        else:
            self.stream.write(message + "\n")
        self.stream.flush()

    def finish(self) -> None:
        if self.tty and self._shown:
            self.stream.write("\n")
            self.stream.flush()
