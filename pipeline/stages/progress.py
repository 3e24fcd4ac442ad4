"""Plain stderr progress bars (no dependency): ``with Progress("video", total) as bar: bar.update()``.

On a terminal the bar redraws in place; otherwise (logs, CI) it prints a line
at every quarter and at the end.  ``RACEPATH_QUIET=1`` silences it.
"""

from __future__ import annotations

import os
import sys
import time


class Progress:
    def __init__(self, label: str, total: int, stream=None, width: int = 28):
        self.label, self.total, self.width = label, max(int(total), 1), width
        self.stream = stream if stream is not None else sys.stderr
        self.done = 0
        self.start = time.perf_counter()
        self.quiet = bool(os.environ.get("RACEPATH_QUIET"))
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._quarter = 0

    def update(self, n: int = 1, note: str = "") -> None:
        self.done = min(self.done + n, self.total)
        if self.quiet:
            return
        frac = self.done / self.total
        if self.tty:
            self._draw(frac, note, end="")
        elif int(frac * 4) > self._quarter or self.done == self.total:
            self._quarter = int(frac * 4)
            self._draw(frac, note, end="\n")

    def _draw(self, frac: float, note: str, end: str) -> None:
        filled = int(round(frac * self.width))
        bar = "#" * filled + "." * (self.width - filled)
        elapsed = time.perf_counter() - self.start
        text = f"{self.label:<10} [{bar}] {self.done}/{self.total} {elapsed:6.1f} s {note}"
        self.stream.write(("\r" if self.tty else "") + text[:110] + end)
        self.stream.flush()

    def close(self) -> None:
        if self.tty and not self.quiet:
            self.stream.write("\n")
            self.stream.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def stage(label: str) -> None:
    """One line announcing a stage (stderr)."""
    if not os.environ.get("RACEPATH_QUIET"):
        print(f"racepath: {label}", file=sys.stderr, flush=True)
