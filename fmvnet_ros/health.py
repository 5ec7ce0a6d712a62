"""Counters and the health verdict behind the node's ``/diagnostics`` status (no ROS here).

Thread-safe: the subscription callback counts arrivals and drops, the worker counts processed
and rejected scans, a timer takes a :class:`HealthReport` once per period (which starts a new
window; totals are kept since start-up).
"""

from __future__ import annotations

import threading
from collections import Counter
from dataclasses import dataclass

import numpy as np

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels


@dataclass(frozen=True)
class HealthReport:
    level: int
    message: str
    values: dict[str, str]


class HealthMonitor:
    """Per-period counts of received, processed, dropped and rejected scans, and their verdict."""

    def __init__(self, max_processing_ms: float, max_drop_ratio: float) -> None:
        self.max_processing_ms = max_processing_ms
        self.max_drop_ratio = max_drop_ratio
        self._lock = threading.Lock()
        self._totals: Counter[str] = Counter()
        self._rejected_totals: Counter[str] = Counter()
        self._reset_window()

    def _reset_window(self) -> None:
        self._window: Counter[str] = Counter()
        self._processing_ms: list[float] = []
        self._latency_ms: list[float] = []

    def _count(self, key: str) -> None:
        self._window[key] += 1
        self._totals[key] += 1

    def received(self) -> None:
        with self._lock:
            self._count("received")

    def dropped(self) -> None:
        """A scan was replaced by a newer one before the worker took it."""
        with self._lock:
            self._count("dropped")

    def idle(self) -> None:
        """A scan was ignored because nothing subscribes to any output."""
        with self._lock:
            self._count("idle")

    def rejected(self, kind: str) -> None:
        with self._lock:
            self._count("rejected")
            self._rejected_totals[kind] += 1

    def processed(self, processing_ms: float, latency_ms: float) -> None:
        with self._lock:
            self._count("processed")
            self._processing_ms.append(processing_ms)
            self._latency_ms.append(latency_ms)

    def report(self) -> HealthReport:
        """The verdict on the period since the last report; starts the next period."""
        with self._lock:
            window = self._window
            processing, latency = self._processing_ms, self._latency_ms
            totals, rejected_totals = Counter(self._totals), Counter(self._rejected_totals)
            self._reset_window()
        level, problems = OK, []
        received = window["received"]
        lost = window["dropped"] + window["rejected"]
        if received == 0:
            level, problems = WARN, ["no input scans"]
        elif window["idle"] == received:
            problems = ["idle: nothing subscribes to any output"]
        median = float(np.median(processing)) if processing else None
        if median is not None:
            if median > 2 * self.max_processing_ms:
                level = ERROR
                problems.append(f"median processing {median:.1f} ms > 2 x budget {self.max_processing_ms:g} ms")
            elif median > self.max_processing_ms:
                level = max(level, WARN)
                problems.append(f"median processing {median:.1f} ms > budget {self.max_processing_ms:g} ms")
        if received and lost / received > self.max_drop_ratio:
            level = max(level, ERROR if window["processed"] == 0 else WARN)
            problems.append(
                f"{window['dropped']} dropped and {window['rejected']} malformed of {received} scans"
            )
        values = {
            "received": str(received),
            "processed": str(window["processed"]),
            "dropped (newer scan arrived first)": str(window["dropped"]),
            "malformed": str(window["rejected"]),
            "idle (no subscribers)": str(window["idle"]),
            "median processing ms": f"{median:.2f}" if median is not None else "-",
            "max processing ms": f"{max(processing):.2f}" if processing else "-",
            "median latency ms": f"{np.median(latency):.2f}" if latency else "-",
            "processing budget ms": f"{self.max_processing_ms:g}",
        }
        values.update({f"total {k}": str(v) for k, v in sorted(totals.items())})
        values.update({f"malformed: {k}": str(v) for k, v in sorted(rejected_totals.items())})
        return HealthReport(level, "; ".join(problems) if problems else "ok", values)
