"""A small progress bar on stderr: trials done, success so far, rate and the
time to go.  On a terminal it redraws one line; otherwise (a log file, CI)
it prints a line every ``interval`` seconds."""

from __future__ import annotations

import sys
import time


def _hms(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "--:--"
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    def __init__(self, stream=None, width: int = 28, interval: float | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.width = width
        self.interval = interval if interval is not None else (0.2 if self.tty else 10.0)
        self.total = self.done = self.successes = self.new = 0
        self.t0 = self._last = 0.0

    def start(self, total: int, done: int = 0, successes: int = 0) -> None:
        self.total, self.done, self.successes, self.new = total, done, successes, 0
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._draw(force=True)

    def update(self, success: bool | None) -> None:
        """One more trial stored (``success``), or None for a duplicate result."""
        if success is not None:
            self.done += 1
            self.new += 1
            self.successes += int(success)
        self._draw()

    def line(self) -> str:
        elapsed = time.perf_counter() - self.t0
        rate = self.new / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = left / rate if rate > 0 else float("inf")
        frac = self.done / self.total if self.total else 1.0
        fill = int(round(frac * self.width))
        bar = "#" * fill + "-" * (self.width - fill)
        succ = f"{100.0 * self.successes / self.done:5.1f}%" if self.done else "  -  "
        return (
            f"[{bar}] {self.done}/{self.total} trials ({100 * frac:.1f}%)  success {succ}  "
            f"{60 * rate:.1f}/min  elapsed {_hms(elapsed)}  to go {_hms(eta) if left else '00:00'}"
        )

    def _draw(self, force: bool = False) -> None:
        now = time.perf_counter()
        state = (self.done, self.successes)
        if force and not self.tty and state == getattr(self, "_drawn", None):
            return  # (a log gets no repeated line)
        if not force and now - self._last < self.interval and self.done < self.total:
            return
        self._last = now
        self._drawn = state
        if self.tty:
            self.stream.write("\r" + self.line() + "\x1b[K")
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def finish(self) -> None:
        self._draw(force=True)
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
