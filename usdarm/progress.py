"""A progress bar on a terminal, silence elsewhere (logs and farms stay clean)."""

from __future__ import annotations

import sys
import time


class ProgressBar:
    """``with ProgressBar(n, label="bake") as bar: ... bar.advance()`` draws on stderr when it is a TTY."""

    def __init__(self, total: int, *, label: str, enabled: bool = True, stream=None):
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.done = 0
        self._start = time.monotonic()

    def __enter__(self) -> "ProgressBar":
        try:
            self._draw()
            return self
        except BaseException:  # a signal while the first line is drawn: end it, as __exit__ would
            self.__exit__()
            raise

    def __exit__(self, *exc) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()

    def advance(self, steps: int = 1) -> None:
        self.done = min(self.done + steps, self.total)
        self._draw()

    def _draw(self) -> None:
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / self.total)
        elapsed = time.monotonic() - self._start
        rate = self.done / elapsed if elapsed > 0 and self.done else 0.0
        eta = (self.total - self.done) / rate if rate else 0.0
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total}"
            f" {elapsed:5.1f}s elapsed, {eta:5.1f}s left"
        )
        self.stream.flush()
