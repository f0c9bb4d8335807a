"""A small progress bar for long work (replay, analyze), on stderr when it is a terminal."""

from __future__ import annotations

import sys
import time


class ProgressBar:
    """``update(done)`` redraws at most 10 times a second; ``close()`` ends the line.

    Draws nothing when the stream is not a terminal (logs and pipes stay clean)
    unless ``force`` is given.
    """

    def __init__(self, total: float, label: str = "", stream=None, force: bool = False) -> None:
        self.total = max(float(total), 1.0)
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = force or bool(getattr(self.stream, "isatty", lambda: False)())
        self.start = time.monotonic()
        self._last = 0.0
        self.done = 0.0

    def update(self, done: float, extra: str = "") -> None:
        self.done = done
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < 0.1 and done < self.total:
            return
        self._last = now
        frac = min(done / self.total, 1.0)
        width = 30
        fill = int(round(frac * width))
        elapsed = now - self.start
        eta = elapsed * (1 - frac) / frac if frac > 0 else 0.0
        self.stream.write(
            f"\r{self.label} [{'#' * fill}{'.' * (width - fill)}] {frac * 100:5.1f}% "
            f"{elapsed:5.1f}s eta {eta:4.0f}s {extra}\033[K"
        )
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.update(self.total)
            self.stream.write("\n")
            self.stream.flush()
