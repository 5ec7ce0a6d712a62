"""Scans published on a schedule, as a sensor or a recording sends them: the one paced sender of
``fmvnet replay --live``, ``fmvnet demo`` and the live-node benchmarks (:mod:`fmvnet_ros.benchmarks`).

A :class:`PacedSender` publishes scan ``i`` once ``due_s(i)`` seconds have passed since it was
made (without a schedule: at once, for callers that wait for each result themselves) and
records when each went out, by header stamp, so that a labelled cloud coming back can be
matched to its scan. No ROS import: ``publish`` is any callable.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

#: Seconds after the sender started at which scan ``i`` is due.
Schedule = Callable[[int], float]
#: Scan ``i`` as (header stamp in ns, message to publish); called once it is due.
ScanSource = Callable[[int], tuple[int, Any]]


def at_rate(rate_hz: float) -> Schedule:
    """Scan ``i`` due ``i / rate_hz`` s after the start: a sensor's fixed rate."""
    return lambda index: index / rate_hz


def as_recorded(log_times_ns: list[int], rate: float = 1.0) -> Schedule:
    """Scan ``i`` due when it was recorded (``log_times_ns[i]``) after the first, ``rate`` times
    faster: a bag played back."""
    first = log_times_ns[0] if log_times_ns else 0
    return lambda index: (log_times_ns[index] - first) * 1e-9 / rate


class PacedSender:
    """Publishes scans at the times of ``schedule`` after it was made (``None``: one at once
    after the other); ``published_at`` maps each header stamp to when it went out
    (``time.perf_counter``), ``sent`` counts them."""

    def __init__(self, publish: Callable[[Any], object], schedule: Schedule | None = None) -> None:
        self.publish = publish
        self.schedule = schedule
        self.start = time.perf_counter()
        self.published_at: dict[int, float] = {}
        self.sent = 0

    def send(self, count: int, scan: ScanSource) -> Iterator[int]:
        """Publish scans ``0 .. count - 1`` (``scan(i)`` builds each once it is due); yields each
        one's stamp once it is published, so the caller can wait for its result before the next."""
        for index in range(count):
            if self.schedule is not None:
                time.sleep(max(0.0, self.start + self.schedule(index) - time.perf_counter()))
            stamp, message = scan(index)
            self.published_at[stamp] = time.perf_counter()
            self.publish(message)
            self.sent += 1
            yield stamp

    def send_all(self, count: int, scan: ScanSource) -> None:
        """:meth:`send` with nothing to wait for between scans: the schedule alone sets the pace."""
        for _ in self.send(count, scan):
            pass
