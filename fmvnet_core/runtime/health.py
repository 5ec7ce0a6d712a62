"""Counters and the health verdict behind the node's ``/diagnostics`` status (no ROS here).

Every scan the sensor sent ends in exactly one counter: never arrived (``lost in transit``),
or arrived (``received``) and then ``processed``, ``dropped`` (a newer scan overtook it before
the worker took it), ``rejected`` (malformed, by kind) or ``idle`` (nothing subscribes).
Arrivals are counted by the subscription callback; losses come from two sources that see
different things, and the larger one counts: the middleware's message-lost QoS event (what
DDS noticed: sequence numbers that never came) and the gaps between consecutive header stamps
measured in scan periods (what the sensor sent: also scans DDS dropped without noticing, e.g.
best-effort fragments that never completed).

A step between consecutive header stamps that no sensor running at its scan period can make is
a ``stamp jump``, counted on its own and never as lost scans (:func:`missed_scans`): a stamp
going back (a looped bag starting over, a simulator's clock reset), one more than
:data:`MAX_GAP_PERIODS` scan periods ahead (a sensor paused or restarted), or one that ran
ahead of the node's own clock by more than :data:`MAX_AHEAD_PERIODS` periods since the
previous scan arrived (a clock set forward). A stamp that jumped away and the next one that
continues the stamps from before it are a stray stamp and the return from it: two jumps, and
no losses where the stray scan took its place. A jump is no scan's fate: the scan that jumped is ``received`` like any other, so the counters above
still add up to the scans sent.

Thread-safe: the callbacks count, a timer takes a :class:`HealthReport` once per period (which
starts a new window; totals are kept since start-up).
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels

#: A stamp more than this many scan periods (10 s at 10 Hz) after the previous one is a stamp
#: jump (the sensor paused, its driver restarted), not lost scans.
MAX_GAP_PERIODS = 100
#: A stamp step that exceeds the time the node's clock saw pass between the two arrivals by more
#: than this many scan periods (1 s at 10 Hz) is a stamp jump: a sensor cannot have sent scans
#: in time that did not pass. The margin covers scans that queued up and arrive together.
MAX_AHEAD_PERIODS = 10
#: At most one log line about stamp jumps per this many seconds (the others are counted).
JUMP_LOG_PERIOD_S = 10.0
#: Latencies outside this window (ms) mean the header stamps come from another clock (the
#: sensor's own, not the ROS host's): no median latency is reported then, only the offset.
PLAUSIBLE_LATENCY_MS = (-1_000.0, 3_600_000.0)

# The counters; ``/diagnostics`` shows each per window under WINDOW_KEYS and since start-up as
# ``total <counter>``. Received + lost add up to the scans sent, and processed + dropped +
# rejected + idle to received; stamp jumps are counted beside them. The soak benchmark reads them.
RECEIVED, PROCESSED, DROPPED, LOST = "received", "processed", "dropped", "lost in transit"
#: The two estimates behind LOST, the larger of which it is.
LOST_REPORTED, LOST_FROM_STAMPS = "lost in transit: reported by DDS", "lost in transit: stamp gaps"
REJECTED, IDLE = "rejected", "idle"
STAMP_JUMP = "stamp jump"
COUNTERS = (RECEIVED, PROCESSED, DROPPED, LOST, LOST_REPORTED, LOST_FROM_STAMPS, REJECTED, IDLE, STAMP_JUMP)
#: What becomes of each received scan: these add up to RECEIVED.
HANDLED = (PROCESSED, DROPPED, REJECTED, IDLE)
WINDOW_KEYS = {
    **{counter: counter for counter in COUNTERS},
    DROPPED: "dropped (newer scan arrived first)",
    REJECTED: "malformed",
    IDLE: "idle (no subscribers)",
}
#: The ``/diagnostics`` key of the size of the latest stamp jump, in seconds (negative: back).
LAST_JUMP_KEY = "last stamp jump s"


def total_key(counter: str) -> str:
    """The ``/diagnostics`` key of a counter's total since start-up."""
    return f"total {counter}"


@dataclass(frozen=True)
class HealthReport:
    level: int
    message: str
    values: dict[str, str]


@dataclass(frozen=True)
class StampJump:
    """Two consecutive header stamps that no sensor running at its scan period gives."""

    previous_ns: int
    stamp_ns: int
    scan_period_s: float

    @property
    def seconds(self) -> float:
        return (self.stamp_ns - self.previous_ns) * 1e-9

    def describe(self) -> str:
        seconds = self.seconds
        way = "back" if seconds < 0 else "ahead"
        return (f"header stamp jumped {way} by {abs(seconds):.9g} s ({abs(seconds) / self.scan_period_s:.4g} scan "
                f"periods of {self.scan_period_s:g} s), from {_stamp_text(self.previous_ns)} to "
                f"{_stamp_text(self.stamp_ns)}")


def _stamp_text(ns: int) -> str:
    sec, nanosec = divmod(abs(ns), 1_000_000_000)
    return f"{'-' if ns < 0 else ''}{sec}.{nanosec:09d}"


def missed_scans(previous_ns: int, stamp_ns: int, scan_period_s: float, elapsed_ns: int | None = None) -> int | None:
    """Scans the sensor stamped between two consecutive received ones: the gap in whole scan
    periods less one, 0 for a gap under 1.5 periods (jitter) or a repeated stamp; None when the
    step is a stamp jump: back, more than :data:`MAX_GAP_PERIODS` ahead, or, with ``elapsed_ns``
    (the node's clock between the two arrivals), ahead of that time by more than
    :data:`MAX_AHEAD_PERIODS` periods."""
    periods = (stamp_ns - previous_ns) * 1e-9 / scan_period_s
    if periods < 0 or periods > MAX_GAP_PERIODS:
        return None
    if elapsed_ns is not None and periods > elapsed_ns * 1e-9 / scan_period_s + MAX_AHEAD_PERIODS:
        return None
    return max(int(round(periods)) - 1, 0)


class JumpLog:
    """Logs a stamp jump with its size, at most one line per ``period_s``: a line says how many
    jumps went unlogged since the previous one (all are counted in ``/diagnostics``)."""

    def __init__(self, log: Callable[[str], object], period_s: float = JUMP_LOG_PERIOD_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._log, self._period_s, self._clock = log, period_s, clock
        self._last: float | None = None
        self._unlogged = 0

    def __call__(self, jump: StampJump) -> None:
        now = self._clock()
        if self._last is not None and now - self._last < self._period_s:
            self._unlogged += 1
            return
        since = f"; {self._unlogged} more since the last such line" if self._unlogged else ""
        self._log(f"{jump.describe()}: counted as a stamp jump, not as lost scans (a looped bag, a clock reset, a "
                  f"restarted driver){since}; at most one such line per {self._period_s:g} s, every jump is "
                  "counted in /diagnostics")
        self._last, self._unlogged = now, 0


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
        self._last_arrival_ns: int | None = None
        self._unstamped = 0  # scans received since the last stamped one without a readable stamp
        self._last_jump: StampJump | None = None
        # (stamp, arrival, unstamped scans before it) of the scan before a jump, while the jump is
        # the latest stamp: the next one may return to that stream.
        self._before_jump: tuple[int, int | None, int] | None = None
        self._reset_window()

    def _reset_window(self) -> None:
        self._window: Counter[str] = Counter()
        self._processing_ms: list[float] = []
        self._latency_ms: list[float] = []

    def _count(self, key: str, count: int = 1) -> None:
        self._window[key] += count
        self._totals[key] += count

    def received(self, stamp_ns: int | None, arrival_ns: int | None = None) -> StampJump | None:
        """A scan reached the subscription; ``stamp_ns`` is its header stamp (None when the
        message is too malformed to hold one), compared with the previous one for missed scans
        and stamp jumps (:func:`missed_scans`); ``arrival_ns`` is the node's clock now, if known.
        Returns the jump, if this stamp made one.

        A stamp that jumped and the next one that continues the stamps from before the jump are
        a stray stamp and the return from it: two jumps, and the scans missed are counted in the
        stream it strayed from (where the stray scan took one place)."""
        with self._lock:
            self._count(RECEIVED)
            if stamp_ns is None:
                self._unstamped += 1  # it took a stamp's place: the next gap shows it, not a loss
                return None
            jump, before_jump = None, None
            if self._last_stamp_ns is not None:
                previous = (self._last_stamp_ns, self._last_arrival_ns)
                missed = self._missed(previous, stamp_ns, arrival_ns)
                if missed is not None:
                    missed = max(missed - self._unstamped, 0)
                if self._before_jump is not None:  # the previous stamp jumped: a stray one, if this returns
                    earlier_stamp, earlier_arrival, earlier_unstamped = self._before_jump
                    returned = self._missed((earlier_stamp, earlier_arrival), stamp_ns, arrival_ns)
                    # The stray scan took one place in the stream; the reading with fewer losses wins.
                    if returned is not None:
                        returned = max(returned - earlier_unstamped - 1 - self._unstamped, 0)
                        if missed is None or returned < missed:
                            missed, jump = returned, StampJump(self._last_stamp_ns, stamp_ns, self.scan_period_s)
                if missed is None:
                    jump = StampJump(self._last_stamp_ns, stamp_ns, self.scan_period_s)
                    before_jump = (*previous, self._unstamped)
                else:
                    self._count(LOST_FROM_STAMPS, missed)
                if jump is not None:
                    self._last_jump = jump
                    self._count(STAMP_JUMP)
            self._last_stamp_ns, self._last_arrival_ns, self._unstamped = stamp_ns, arrival_ns, 0
            self._before_jump = before_jump
            return jump

    def _missed(self, previous: tuple[int, int | None], stamp_ns: int, arrival_ns: int | None) -> int | None:
        previous_stamp, previous_arrival = previous
        elapsed = None if arrival_ns is None or previous_arrival is None else arrival_ns - previous_arrival
        return missed_scans(previous_stamp, stamp_ns, self.scan_period_s, elapsed)

    def set_thresholds(self, max_processing_ms: float, max_drop_ratio: float) -> None:
        """New thresholds (live parameters), from the next report on."""
        with self._lock:
            self.max_processing_ms, self.max_drop_ratio = max_processing_ms, max_drop_ratio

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
            max_processing_ms, max_drop_ratio, last_jump = self.max_processing_ms, self.max_drop_ratio, self._last_jump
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
            if median > 2 * max_processing_ms:
                level = ERROR
                problems.append(f"median processing {median:.1f} ms > 2 x budget {max_processing_ms:g} ms")
            elif median > max_processing_ms:
                level = max(level, WARN)
                problems.append(f"median processing {median:.1f} ms > budget {max_processing_ms:g} ms")
        sent = received + lost
        if sent and (window[DROPPED] + window[REJECTED] + lost) / sent > max_drop_ratio:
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
            "processing budget ms": f"{max_processing_ms:g}",
            "max drop ratio": f"{max_drop_ratio:g}",
            LAST_JUMP_KEY: f"{last_jump.seconds:+.9g}" if last_jump is not None else "-",
        })
        values.update({total_key(counter): str(totals[counter]) for counter in COUNTERS})
        values.update({f"{WINDOW_KEYS[REJECTED]}: {k}": str(v) for k, v in sorted(rejected_totals.items())})
        return HealthReport(level, "; ".join(problems) if problems else "ok", values)
