"""The sweep's progress printer: runs done, movements per second and time left."""

from __future__ import annotations

import math
import time
from typing import TextIO

__all__ = ["Progress", "fmt_time"]


def fmt_time(seconds: float) -> str:
    """``H:MM:SS`` of a duration [s]; ``--:--`` if it is not finite."""
    if not math.isfinite(seconds):
        return "--:--"
    s = round(seconds)
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"


class Progress:
    """Runs done, movements per second and time left: one redrawn line on a terminal, else a
    line every ``every_s`` seconds.

    Parameters
    ----------
    stream : text stream, optional
        Where to print (None: print nothing, count only).
    runs_total, movements_total, movements_done : int
        The sweep's runs and movements, and the movements already in the ledger.
    every_s : float
        Seconds between lines when ``stream`` is not a terminal [s].
    """

    def __init__(self, stream: TextIO | None, runs_total: int, movements_total: int,
                 movements_done: int, every_s: float = 10.0) -> None:
        self.stream, self.every_s = stream, every_s
        self.runs_total, self.total = runs_total, movements_total
        self.done0 = self.done = movements_done
        self.t0 = self._last = time.monotonic()
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())

    def rate(self) -> float:
        """Movements per second of this session [1/s]."""
        dt = time.monotonic() - self.t0
        return (self.done - self.done0) / dt if dt > 0 else 0.0

    def update(self, movements: int, runs_done: int, force: bool = False) -> None:
        """Count ``movements`` more; print a line if it is time to (or ``force``)."""
        self.done += movements
        now = time.monotonic()
        if self.stream is None or not (force or self.tty or now - self._last >= self.every_s):
            return
        self._last = now
        rate = self.rate()
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        width = 24
        filled = round(width * self.done / max(self.total, 1))
        line = (f"[{'#' * filled}{'-' * (width - filled)}] runs {runs_done}/{self.runs_total}"
                f"  movements {self.done}/{self.total}  {rate:.1f} movements/s"
                f"  left {fmt_time(left)}")
        if self.tty:
            print("\r" + line, end="", file=self.stream, flush=True)
        else:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        """End the redrawn line on a terminal."""
        if self.tty:
            print(file=self.stream, flush=True)
