"""Progress on stderr with tqdm, told the count done so far: ``Progress(total, label).update(done)``.

On a terminal tqdm redraws its bar; on anything else (a log file, a pipe, CI) the bar is off and
one plain line is written when the work is done (``label: 6/6 in 1.2 s``), so logs do not fill
with redraws. tqdm is imported only when a bar is made: the node never makes one.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """A tqdm bar over ``total`` steps, updated with absolute counts (``on_scan(count)`` callbacks)."""

    def __init__(self, total: int, label: str, stream: TextIO | None = None) -> None:
        from tqdm import tqdm

        self.total = max(total, 1)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.start = time.perf_counter()
        interactive = bool(getattr(self.stream, "isatty", lambda: False)())
        self._bar = tqdm(total=self.total, desc=label, file=self.stream, disable=not interactive, leave=True,
                         dynamic_ncols=True)

    def update(self, done: int) -> None:
        if self._bar.disable:
            if done >= self.total:
                self.stream.write(f"{self.label}: {done}/{self.total} in {time.perf_counter() - self.start:.1f} s\n")
                self.stream.flush()
            return
        self._bar.update(min(done, self.total) - self._bar.n)
        if done >= self.total:
            self._bar.close()
