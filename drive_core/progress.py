"""A small text progress bar for long CLI jobs (stderr; one line per 10% when not a terminal)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """`with Progress(total, "Rendering") as bar: ... bar.advance()`."""

    def __init__(self, total: int, label: str, stream: TextIO | None = None, enabled: bool = True):
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.done = 0
        self._start = time.perf_counter()
        self._last_decile = -1
        self._tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def __enter__(self) -> "Progress":
        self._draw()
        return self

    def advance(self, steps: int = 1) -> None:
        self.done = min(self.total, self.done + steps)
        self._draw()

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.enabled and self._tty:
            self.stream.write("\n")
            self.stream.flush()

    def _draw(self) -> None:
        if not self.enabled:
            return
        fraction = self.done / self.total
        elapsed = time.perf_counter() - self._start
        eta = elapsed / fraction - elapsed if fraction > 0 else 0.0
        if self._tty:
            filled = int(30 * fraction)
            self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] "
                              f"{self.done}/{self.total} {elapsed:5.1f}s eta {eta:5.1f}s")
        else:
            decile = int(10 * fraction)
            if decile == self._last_decile:
                return
            self._last_decile = decile
            self.stream.write(f"{self.label}: {self.done}/{self.total} ({100 * fraction:.0f}%) {elapsed:.1f}s\n")
        self.stream.flush()
