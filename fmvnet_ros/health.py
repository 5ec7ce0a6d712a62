"""Counters and the health verdict behind the node's ``/diagnostics`` status (no ROS here).

Every scan the sensor sent ends in exactly one counter: never arrived (``lost in transit``),
or arrived (``received``) and then ``processed``, ``dropped`` (a newer scan overtook it before
the worker took it), ``rejected`` (malformed, by kind) or ``idle`` (nothing subscribes).
Arrivals are counted by the subscription callback; losses come from two sources that see
different things, and the larger one counts: the middleware's message-lost QoS event (what
DDS noticed: sequence numbers that never came) and the gaps between consecutive header stamps
measured in scan periods (what the sensor sent: also scans DDS dropped without noticing, e.g.
best-effort fragments that never completed).

Thread-safe: the callbacks count, a timer takes a :class:`HealthReport` once per period (which
starts a new window; totals are kept since start-up).
"""

from __future__ import annotations

import threading
from collections import Counter
from dataclasses import dataclass

import numpy as np

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels

#: A stamp gap longer than this many scan periods is a pause of the sensor (or a replayed bag
#: starting over), not lost scans.
MAX_GAP_PERIODS = 100
#: Latencies outside this window (ms) mean the header stamps come from another clock (the
#: sensor's own, not the ROS host's): no median latency is reported then, only the offset.
PLAUSIBLE_LATENCY_MS = (-1_000.0, 3_600_000.0)

# The counters; ``/diagnostics`` shows each per window under WINDOW_KEYS and since start-up as
# ``total <counter>``. The first four add up to the scans sent; the soak benchmark reads them.
RECEIVED, PROCESSED, DROPPED, LOST = "received", "processed", "dropped", "lost in transit"
#: The two estimates behind LOST, the larger of which it is.
LOST_REPORTED, LOST_FROM_STAMPS = "lost in transit: reported by DDS", "lost in transit: stamp gaps"
REJECTED, IDLE = "rejected", "idle"
COUNTERS = (RECEIVED, PROCESSED, DROPPED, LOST, LOST_REPORTED, LOST_FROM_STAMPS, REJECTED, IDLE)
WINDOW_KEYS = {
    **{counter: counter for counter in COUNTERS},
    DROPPED: "dropped (newer scan arrived first)",
    REJECTED: "malformed",
    IDLE: "idle (no subscribers)",
}


def total_key(counter: str) -> str:
    """The ``/diagnostics`` key of a counter's total since start-up."""
    return f"total {counter}"


@dataclass(frozen=True)
class HealthReport:
    level: int
    message: str
    values: dict[str, str]


def missed_scans(previous_ns: int, stamp_ns: int, scan_period_s: float) -> int:
    """Scans the sensor stamped between two consecutive received ones: the gap in whole scan
    periods less one; 0 for a gap under 1.5 periods, a stamp going back, or a pause longer than
    :data:`MAX_GAP_PERIODS`."""
    periods = (stamp_ns - previous_ns) * 1e-9 / scan_period_s
    if periods <= 0 or periods > MAX_GAP_PERIODS:
        return 0
    return max(int(round(periods)) - 1, 0)


class HealthMonitor:
    """Per-period counts of every scan's fate, and their verdict."""

    def __init__(self, max_processing_ms: float, max_drop_ratio: float, scan_period_s: float) -> None:
        if scan_period_s <= 0:
            raise ValueError(f"HealthMonitor: scan_period_s is {scan_period_s}; it must be positive")
        self.max_processing_ms = max_processing_ms
        self.max_drop_ratio = max_drop_ratio
        self.scan_period_s = scan_period_s
        self._lock = threading.Lock()
        self._totals: Counter[str] = Counter()
        self._rejected_totals: Counter[str] = Counter()
        self._last_stamp_ns: int | None = None
        self._reset_window()

    def _reset_window(self) -> None:
        self._window: Counter[str] = Counter()
        self._processing_ms: list[float] = []
        self._latency_ms: list[float] = []

    def _count(self, key: str, count: int = 1) -> None:
        self._window[key] += count
        self._totals[key] += count

    def received(self, stamp_ns: int | None) -> None:
        """A scan reached the subscription; ``stamp_ns`` is its header stamp (None when the
        message is too malformed to hold one), compared with the previous one for missed scans."""
        with self._lock:
            self._count(RECEIVED)
            if stamp_ns is None:
                return
            if self._last_stamp_ns is not None:
                self._count(LOST_FROM_STAMPS, missed_scans(self._last_stamp_ns, stamp_ns, self.scan_period_s))
            self._last_stamp_ns = stamp_ns

    def lost_in_transit(self, count: int) -> None:
        """DDS reported ``count`` more lost messages (rclpy's message-lost event,
        ``total_count_change``)."""
        with self._lock:
            self._count(LOST_REPORTED, count)

    def dropped(self) -> None:
        """A scan was replaced by a newer one before the worker took it."""
        with self._lock:
            self._count(DROPPED)

    def idle(self) -> None:
        """A scan was ignored because nothing subscribes to any output."""
        with self._lock:
            self._count(IDLE)

    def rejected(self, kind: str) -> None:
        with self._lock:
            self._count(REJECTED)
            self._rejected_totals[kind] += 1

    def processed(self, processing_ms: float, latency_ms: float) -> None:
        with self._lock:
            self._count(PROCESSED)
            self._processing_ms.append(processing_ms)
            self._latency_ms.append(latency_ms)

    def report(self) -> HealthReport:
        """The verdict on the period since the last report; starts the next period."""
        with self._lock:
            window = self._window
            processing, latency = self._processing_ms, self._latency_ms
            totals, rejected_totals = Counter(self._totals), Counter(self._rejected_totals)
            self._reset_window()
        for counts in (window, totals):
            counts[LOST] = max(counts[LOST_REPORTED], counts[LOST_FROM_STAMPS])
        level, problems = OK, []
        received, lost = window[RECEIVED], window[LOST]
        if received == 0:
            level, problems = WARN, ["no input scans"]
        elif window[IDLE] == received:
            problems = ["idle: nothing subscribes to any output"]
        median = float(np.median(processing)) if processing else None
        if median is not None:
            if median > 2 * self.max_processing_ms:
                level = ERROR
                problems.append(f"median processing {median:.1f} ms > 2 x budget {self.max_processing_ms:g} ms")
            elif median > self.max_processing_ms:
                level = max(level, WARN)
                problems.append(f"median processing {median:.1f} ms > budget {self.max_processing_ms:g} ms")
        sent = received + lost
        if sent and (window[DROPPED] + window[REJECTED] + lost) / sent > self.max_drop_ratio:
            level = max(level, ERROR if window[PROCESSED] == 0 else WARN)
            problems.append(
                f"{window[DROPPED]} dropped, {window[REJECTED]} malformed and {lost} lost in transit of "
                f"{sent} scans sent"
            )
        latency_text = "-"
        if latency:
            median_latency = float(np.median(latency))
            low, high = PLAUSIBLE_LATENCY_MS
            if low <= median_latency <= high:
                latency_text = f"{median_latency:.2f}"
            else:
                latency_text = f"stamps from another clock (offset {median_latency * 1e-3:.6g} s)"
                problems.append(latency_text)
        values = {WINDOW_KEYS[counter]: str(window[counter]) for counter in COUNTERS}
        values.update({
            "median processing ms": f"{median:.2f}" if median is not None else "-",
            "max processing ms": f"{max(processing):.2f}" if processing else "-",
            "median latency ms": latency_text,
            "processing budget ms": f"{self.max_processing_ms:g}",
        })
        values.update({total_key(counter): str(totals[counter]) for counter in COUNTERS})
        values.update({f"{WINDOW_KEYS[REJECTED]}: {k}": str(v) for k, v in sorted(rejected_totals.items())})
        return HealthReport(level, "; ".join(problems) if problems else "ok", values)
