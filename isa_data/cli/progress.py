"""Progress on stderr for long commands: a live line on a terminal, few lines otherwise."""

from __future__ import annotations

import time
from typing import TextIO


class StageProgress:
    """Callable ``progress(stage, done, total)`` that reports on a stream.

    On a terminal it redraws one line; in a log (not a tty) it writes a line per
    stage change, the line that ends a stage (done = total), and at most one every 5
    seconds between, so logs stay short and the last line of a stage says it finished.
    """

    def __init__(self, stream: TextIO, min_interval: float = 5.0) -> None:
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.min_interval = min_interval
        self._stage = ""
        self._ended: tuple[str, int, int] | None = None
        self._last = 0.0
        self._start = time.perf_counter()

    def __call__(self, stage: str, done: int, total: int) -> None:
        now = time.perf_counter()
        changed = stage != self._stage
        finished = total > 0 and done >= total
        if not self.tty and not changed and not finished and now - self._last < self.min_interval:
            return
        if not self.tty and not changed and finished and self._ended == (stage, done, total):
            return  # the same end reported twice
        self._ended = (stage, done, total) if finished else None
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
