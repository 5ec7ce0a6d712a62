"""The node's counters and health verdict (fmvnet_core.runtime.health): every scan sent ends in one of
received (then processed, dropped, rejected or idle) or lost in transit, which is the larger of
what DDS reported and what the header-stamp gaps show; a step of the stamps no sensor makes
(back, far ahead, ahead of the node's clock) is a stamp jump, never lost scans. A property test
(hypothesis, derandomized) sends streams with losses, unreadable stamps and every kind of jump
and checks that the counters add up to what was sent."""

from __future__ import annotations

import threading

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fmvnet_core.runtime import health

PERIOD_S = 0.1
PERIOD_NS = 100_000_000
START_NS = 1_700_000_000 * 10**9


def _monitor() -> health.HealthMonitor:
    return health.HealthMonitor(max_processing_ms=50.0, max_drop_ratio=0.2, scan_period_s=PERIOD_S)


def test_health_levels():
    monitor = _monitor()
    assert monitor.report().level == health.WARN  # no input
    stamps = iter(range(START_NS, START_NS + 100 * PERIOD_NS, PERIOD_NS))
    for _ in range(10):
        monitor.received(next(stamps))
        monitor.processed(30.0, 40.0)
    report = monitor.report()
    assert report.level == health.OK and report.message == "ok" and report.values["processed"] == "10"
    assert report.values["median latency ms"] == "40.00"
    for _ in range(10):
        monitor.received(next(stamps))
        monitor.processed(70.0, 80.0)
    assert monitor.report().level == health.WARN
    for _ in range(10):
        monitor.received(next(stamps))
        monitor.processed(120.0, 130.0)
    assert monitor.report().level == health.ERROR
    for _ in range(10):
        monitor.received(next(stamps))
        monitor.rejected("size")
    report = monitor.report()
    assert report.level == health.ERROR and report.values["malformed: size"] == "10"
    assert report.values["total processed"] == "30" and report.values["total received"] == "40"
    assert report.values["total lost in transit"] == "0"


def test_lost_in_transit_is_the_larger_of_dds_reports_and_stamp_gaps_and_counts_against_the_drop_ratio():
    monitor = _monitor()
    # 20 scans sent, every other one arrives: 10 received, 9 gaps of 2 periods = 9 missed
    # (the 20th was never followed, so no gap shows it); DDS noticed only 4.
    for index in range(0, 20, 2):
        monitor.received(START_NS + index * PERIOD_NS)
        monitor.processed(10.0, 20.0)
    monitor.lost_in_transit(4)
    report = monitor.report()
    values = report.values
    assert (values["received"], values["processed"], values["dropped (newer scan arrived first)"]) == ("10", "10", "0")
    assert values["lost in transit: reported by DDS"] == "4" and values["lost in transit: stamp gaps"] == "9"
    assert values["lost in transit"] == "9" and values["total lost in transit"] == "9"
    # 9 lost of 19 sent is over max_drop_ratio 0.2, though nothing was dropped after arriving.
    assert report.level == health.WARN and "0 dropped, 0 malformed and 9 lost in transit of 19 scans sent" in report.message
    # The next scan shows the 20th missing; DDS reporting more in this window wins.
    monitor.received(START_NS + 20 * PERIOD_NS)
    monitor.lost_in_transit(6)
    values = monitor.report().values
    assert values["lost in transit"] == "6" and values["total lost in transit"] == "10"
    assert values["total lost in transit: reported by DDS"] == "10" and values["total lost in transit: stamp gaps"] == "10"


@pytest.mark.parametrize(("gap_periods", "missed"), [(1.0, 0), (1.4, 0), (1.6, 1), (3.0, 2), (0.0, 0), (-5.0, None),
                                                     (-1e-8, None), (health.MAX_GAP_PERIODS, health.MAX_GAP_PERIODS - 1),
                                                     (health.MAX_GAP_PERIODS + 1, None)])
def test_missed_scans_counts_whole_periods_and_calls_rewinds_and_pauses_jumps(gap_periods, missed):
    assert health.missed_scans(START_NS, START_NS + int(gap_periods * PERIOD_NS), PERIOD_S) == missed


@pytest.mark.parametrize(("gap_periods", "elapsed_periods", "missed"), [
    (20.0, 20.0, 19),  # 19 scans lost while 2 s passed
    (20.0, 1.0, None),  # the stamps moved 2 s in 0.1 s: a jump
    (15.0, 5.0, 14),  # ahead of the clock by MAX_AHEAD_PERIODS: scans that queued up, still losses
    (16.0, 5.0, None),
    (3.0, 0.0, 2),  # a burst of queued scans with one missing
    (3.0, -50.0, None),  # the node's (simulated) clock went back, the stamps forward
])
def test_a_stamp_step_ahead_of_the_nodes_clock_is_a_jump(gap_periods, elapsed_periods, missed):
    assert health.missed_scans(START_NS, START_NS + int(gap_periods * PERIOD_NS), PERIOD_S,
                               int(elapsed_periods * PERIOD_NS)) == missed


def test_a_looped_bag_counts_a_stamp_jump_per_restart_and_no_lost_scans():
    monitor = _monitor()
    arrival = 0
    for loop in range(3):
        for index in range(6):
            jump = monitor.received(START_NS + index * PERIOD_NS, arrival)
            arrival += PERIOD_NS
            assert (jump is not None) == (loop > 0 and index == 0)
            monitor.processed(10.0, 20.0)
    values = monitor.report().values
    assert (values["total received"], values["total lost in transit"], values["total stamp jump"]) == ("18", "0", "2")
    assert values["stamp jump"] == "2" and values[health.LAST_JUMP_KEY] == "-0.5"
    assert "0 dropped" not in monitor.report().message


def _issue_stream() -> list[int]:
    """165 stamps, 10 Hz, with zero, negative and far-future ones among the valid ones (issue 20's case)."""
    stamps = []
    for index in range(150):
        stamps.append(index * PERIOD_NS)  # a simulator's clock, from 0
        if index % 10 == 5:
            stamps.append((0, -3 * 10**9, 4 * 10**18)[index // 10 % 3])
    return stamps


def test_zero_negative_and_far_future_stamps_among_valid_ones_are_jumps_not_losses():
    monitor = _monitor()
    stamps = _issue_stream()
    assert len(stamps) == 165
    for arrival, stamp in enumerate(stamps):
        monitor.received(stamp, arrival * PERIOD_NS)
    values = monitor.report().values
    assert values["total received"] == "165" and values["total lost in transit: stamp gaps"] == "0"
    assert values["total lost in transit"] == "0" and values["total stamp jump"] == "30"  # out and back again


def test_without_the_nodes_clock_a_step_ahead_within_the_bound_is_lost_scans():
    # A clock set 5 s forward: as far as the stamps alone can tell, 49 scans were lost; the
    # node's clock shows that no time passed for them.
    stamps = (0, PERIOD_NS, 50 * PERIOD_NS, 51 * PERIOD_NS)
    for arrivals, lost, jumps in ((None, "48", "0"), (range(0, 4 * PERIOD_NS, PERIOD_NS), "0", "1")):
        monitor = _monitor()
        for index, stamp in enumerate(stamps):
            monitor.received(stamp, None if arrivals is None else arrivals[index])
        values = monitor.report().values
        assert (values["lost in transit: stamp gaps"], values["stamp jump"]) == (lost, jumps)


def test_jump_log_names_the_size_once_per_period_and_counts_the_rest():
    lines: list[str] = []
    now = [0.0]
    log = health.JumpLog(lines.append, period_s=10.0, clock=lambda: now[0])
    back = health.StampJump(START_NS + 5 * PERIOD_NS, START_NS, PERIOD_S)
    for seconds in (0.0, 1.0, 2.0, 12.0):
        now[0] = seconds
        log(back)
    assert len(lines) == 2
    assert lines[0].startswith("header stamp jumped back by 0.5 s (5 scan periods of 0.1 s), from "
                               "1700000000.500000000 to 1700000000.000000000: counted as a stamp jump, not as lost scans")
    assert "; 2 more since the last such line;" in lines[1] and "more since" not in lines[0]


# --- the counters add up, whatever the stamps do (property test) ------------------------------

# (kind, size): how the next stretch of stamps starts after the previous one, each a stamp jump.
_JUMPS = st.one_of(
    st.tuples(st.just("back"), st.integers(1, 10**12)),  # a looped bag, a clock reset: any size back
    st.tuples(st.just("pause"), st.integers(0, 10**12)),  # a sensor silent for > MAX_GAP_PERIODS
    st.tuples(st.just("clock"), st.integers(0, 80 * PERIOD_NS)),  # a clock set forward within MAX_GAP_PERIODS
    st.tuples(st.sampled_from(("zero", "negative", "far_future", "epoch")), st.integers(0, 10**9)),
)
_ABSOLUTE = {"zero": 0, "negative": -10**11, "far_future": 4 * 10**18, "epoch": START_NS}
# A scan of a stretch: (arrives, its stamp readable, its fate once received, stamp jitter, latency jitter).
_SCANS = st.tuples(st.integers(0, 4).map(lambda x: x > 0), st.integers(0, 9).map(lambda x: x > 0),
                   st.sampled_from(("processed", "dropped", "rejected", "idle")),
                   st.integers(-PERIOD_NS // 5, PERIOD_NS // 5), st.integers(0, PERIOD_NS // 2))


@settings(max_examples=300, deadline=None, derandomize=True, database=None)
@given(stretches=st.lists(st.tuples(_JUMPS, st.lists(_SCANS, min_size=1, max_size=30)), min_size=1, max_size=6),
       dds_share=st.floats(0.0, 1.0), reports=st.sets(st.integers(0, 200), max_size=5))
def test_counters_add_up_to_the_scans_sent_whatever_the_stamps_do(stretches, dds_share, reports):
    monitor = _monitor()
    sent = lost = 0
    clock = 0  # when the sensor sent the scan, on the node's clock
    last = None  # the last stamp of the previous stretch
    before = None  # the last stamp before a stretch of one scan (a stray stamp)
    last_jump = None
    for (kind, size), scans in stretches:
        # A stretch holds up to 30 scans: one that starts back starts far enough back that none
        # of its stamps could read as the stream before it going on.
        clear = 31 * PERIOD_NS
        if last is None:
            base = START_NS
        elif kind == "back":
            base = last - clear - size
        elif kind == "pause":
            base = last + (health.MAX_GAP_PERIODS + 2) * PERIOD_NS + size
            clock += base - last  # the pause takes as long on the node's clock
        elif kind == "clock":
            base = last + (health.MAX_AHEAD_PERIODS + 3) * PERIOD_NS + size
        else:
            base = _ABSOLUTE[kind] + size
            if abs(base - last) <= (health.MAX_GAP_PERIODS + 2) * PERIOD_NS:
                base = last - clear  # too near the previous stretch to be a jump by itself: one back
        if before is not None and -clear <= base - before <= (health.MAX_GAP_PERIODS + 2) * PERIOD_NS:
            base = min(before, last) - clear  # not a return from a stray stamp: a jump back from both
        if last is not None:
            last_jump = base - last
        before = last if len(scans) == 1 else None
        for position, (arrives, readable, fate, jitter, latency) in enumerate(scans):
            edge = position in (0, len(scans) - 1)  # every stretch starts and ends with a scan received
            stamp = base + position * PERIOD_NS + (0 if position == 0 else jitter)
            sent += 1
            if arrives or edge:
                monitor.received(stamp if readable or edge else None, clock + latency)
                getattr(monitor, fate)(*((10.0, 20.0) if fate == "processed" else ("size",) if fate == "rejected" else ()))
            else:
                lost += 1
            clock += PERIOD_NS
            last = stamp
            if sent in reports:
                monitor.report()
    monitor.lost_in_transit(int(lost * dds_share))  # DDS noticed some of them, never more
    values = monitor.report().values

    def total(counter: str) -> int:
        return int(values[health.total_key(counter)])

    assert total(health.LOST_FROM_STAMPS) == lost and total(health.LOST) == lost
    assert total(health.RECEIVED) + total(health.LOST) == sent
    assert sum(total(c) for c in health.HANDLED) == total(health.RECEIVED)
    assert total(health.STAMP_JUMP) == len(stretches) - 1
    assert values[health.LAST_JUMP_KEY] == ("-" if last_jump is None else f"{last_jump * 1e-9:+.9g}")


def test_a_message_without_a_readable_stamp_counts_as_received_without_a_gap():
    monitor = _monitor()
    monitor.received(START_NS)
    monitor.received(None)
    monitor.received(START_NS + PERIOD_NS)
    values = monitor.report().values
    assert values["received"] == "3" and values["lost in transit"] == "0"


def test_stamps_from_another_clock_report_the_offset_instead_of_a_latency():
    monitor = _monitor()
    monitor.received(START_NS)
    monitor.processed(10.0, 1.8e12)  # a sensor clock counting from 1970 on a host that does not
    report = monitor.report()
    assert report.values["median latency ms"] == "stamps from another clock (offset 1.8e+09 s)"
    assert report.message == "stamps from another clock (offset 1.8e+09 s)" and report.level == health.OK
    monitor.received(START_NS + PERIOD_NS)
    monitor.processed(10.0, -5_000.0)
    assert monitor.report().values["median latency ms"] == "stamps from another clock (offset -5 s)"


def test_counters_are_exact_under_concurrent_callbacks():
    monitor = _monitor()
    threads = [threading.Thread(target=lambda: [(monitor.received(None), monitor.dropped(), monitor.lost_in_transit(1))
                                                for _ in range(5000)]) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    values = monitor.report().values
    assert (values["total received"], values["total dropped"], values["total lost in transit"]) == ("20000",) * 3


def test_a_non_positive_scan_period_is_refused():
    with pytest.raises(ValueError, match="scan_period_s is 0; it must be positive"):
        health.HealthMonitor(50.0, 0.2, 0)
