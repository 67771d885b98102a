"""Progress on stderr for long commands: a live line on a terminal, few lines otherwise."""

from __future__ import annotations

import time
from typing import TextIO


class StageProgress:
    """Callable ``progress(stage, done, total)`` that reports on a stream.

    On a terminal it redraws one line; in a log (not a tty) it writes a line per
    stage change and at most one every 5 seconds, so logs stay short.
    """

    def __init__(self, stream: TextIO, min_interval: float = 5.0) -> None:
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.min_interval = min_interval
        self._stage = ""
        self._last = 0.0
        self._start = time.perf_counter()

    def __call__(self, stage: str, done: int, total: int) -> None:
        now = time.perf_counter()
        changed = stage != self._stage
        if not self.tty and not changed and now - self._last < self.min_interval:
            return
        self._stage, self._last = stage, now
        text = f"{stage}: {done}/{total}  ({now - self._start:.1f} s)"
        if self.tty:
            self.stream.write("\r" + text.ljust(60))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the live line."""
        if self.tty and self._stage:
            self.stream.write("\n")
            self.stream.flush()
