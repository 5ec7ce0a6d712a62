"""A plain-text progress bar on stderr (no dependency): ``label [#####.....] 3/6  1.2 s``."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """Redraws one line per :meth:`update`; on a non-terminal stream it writes only the last line."""

    def __init__(self, total: int, label: str, stream: TextIO | None = None, width: int = 30):
        self.total = max(total, 1)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.start = time.perf_counter()
        self._interactive = bool(getattr(self.stream, "isatty", lambda: False)())

    def line(self, done: int) -> str:
        filled = self.width * min(done, self.total) // self.total
        elapsed = time.perf_counter() - self.start
        return f"{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {done}/{self.total}  {elapsed:.1f} s"

    def update(self, done: int) -> None:
        if self._interactive:
            self.stream.write("\r" + self.line(done))
            if done >= self.total:
                self.stream.write("\n")
        elif done >= self.total:
            self.stream.write(self.line(done) + "\n")
        self.stream.flush()
