"""Progress on stderr with tqdm, told the count done so far: ``Progress(total, label).update(done)``.

On a terminal tqdm redraws its bar (with the status given to :meth:`Progress.update` after it);
on anything else (a log file, a pipe, CI) the bar is off and one plain line is written when the
work is done (``label: 6/6 in 1.2 s``), and with ``every=N`` also one at every N-th count
(``label: 4/24 STATUS``), so logs do not fill with redraws. tqdm is imported only when a bar is
made: the node never makes one.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """A tqdm bar over ``total`` steps, updated with absolute counts (``on_scan(count)`` callbacks).

    ``initial``: the count already done when the bar starts (work resumed part-way);
    ``every``: off a terminal, also write a line at every multiple of this count (0: only at the end).
    """

    def __init__(
        self, total: int, label: str, stream: TextIO | None = None, *, initial: int = 0, every: int = 0
    ) -> None:
        from tqdm import tqdm

        self.total = max(total, 1)
        self.label = label
        self.every = every
        self.stream = stream if stream is not None else sys.stderr
        self.start = time.perf_counter()
        interactive = bool(getattr(self.stream, "isatty", lambda: False)())
        self._bar = tqdm(total=self.total, desc=label, file=self.stream, disable=not interactive, leave=True,
                         dynamic_ncols=True, initial=min(initial, self.total))

    def update(self, done: int, status: str = "") -> None:
        """``done`` of ``total`` finished; ``status`` (e.g. the current loss) shown beside the count."""
        if self._bar.disable:
            if done >= self.total or (self.every and done % self.every == 0):
                line = f"{self.label}: {done}/{self.total}" + (f" {status}" if status else "")
                if done >= self.total:
                    line += f" in {time.perf_counter() - self.start:.1f} s"
                self.stream.write(line + "\n")
                self.stream.flush()
            return
        if status:
            self._bar.set_postfix_str(status, refresh=False)
        self._bar.update(min(done, self.total) - self._bar.n)
        if done >= self.total:
            self._bar.close()

    def close(self) -> None:
        """End the bar where it stands (work stopped before ``total``), so later lines start on their own."""
        self._bar.close()
