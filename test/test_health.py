"""The node's counters and health verdict (fmvnet_ros.health): every scan sent ends in one of
received (then processed, dropped, rejected or idle) or lost in transit, which is the larger of
what DDS reported and what the header-stamp gaps show."""

from __future__ import annotations

import threading

import pytest

from fmvnet_ros import health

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


@pytest.mark.parametrize(("gap_periods", "missed"), [(1.0, 0), (1.4, 0), (1.6, 1), (3.0, 2), (-5.0, 0), (0.0, 0),
                                                     (health.MAX_GAP_PERIODS + 1, 0)])
def test_missed_scans_counts_whole_periods_and_ignores_jitter_rewinds_and_pauses(gap_periods, missed):
    assert health.missed_scans(START_NS, START_NS + int(gap_periods * PERIOD_NS), PERIOD_S) == missed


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
