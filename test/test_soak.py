"""The soak benchmark (``python -m fmvnet_ros.benchmarks.soak``): its arithmetic, and a short run against
the installed node whose printed counters must account for every scan sent."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from fmvnet_core.runtime import health
from fmvnet_ros.benchmarks.soak import SoakResult, minute_medians, report, rss_slope

from ros_helpers import domain_id


def test_rss_slope_is_least_squares_after_warm_up():
    # 100 MiB growing 0.5 MiB/min after a warm-up jump of 50 MiB in the first minute.
    samples = [(t, 100.0 + (50.0 if t >= 30 else 0.0) + 0.5 * t / 60) for t in range(0, 300, 2)]
    slope, used = rss_slope(samples, 60.0)
    assert slope == pytest.approx(0.5) and used == 120
    assert rss_slope(samples[:31], 60.0) is None  # nothing after the first minute


def test_latency_medians_are_per_minute_published():
    latency = [(1.0, 10.0), (59.0, 30.0), (61.0, 100.0), (62.0, 200.0), (130.0, 5.0), (60.5, 300.0)]
    assert minute_medians(latency) == [(1, 20.0, 2), (2, 200.0, 3), (3, 5.0, 1)]


def _result(sent: int, **totals: int) -> SoakResult:
    counts = dict.fromkeys(health.COUNTERS, 0)
    counts.update({getattr(health, key.upper()): value for key, value in totals.items()})
    return SoakResult(rate_hz=10.0, seconds=300.0, reliable=False, sent=sent, labelled=5, totals=counts,
                      latency=[(1.0, 150.0)], rss=[(float(t), 400.0 + t / 600) for t in range(0, 300, 2)])


def test_the_report_says_whether_the_counters_add_up_and_what_is_unaccounted():
    text = report(_result(100, received=60, processed=40, dropped=20, lost=40, lost_from_stamps=40, stamp_jump=2))
    assert "received + lost in transit = 100 = sent: adds up" in text
    assert "idle 0; stamp jumps 2 (counted beside, not as losses)" in text
    assert "processed + dropped + rejected + idle = 60 of 60 received: adds up" in text
    assert "slope after the first 60 s: +0.100 MiB/min (least squares over 120 samples)" in text
    result = _result(100, received=60, processed=40, dropped=19, lost=37, lost_from_stamps=37)
    result.labelled_span = (2, 98)
    text = report(result)
    assert "= 97 of 100 sent: adds up but for 3 lost at the edges, among the 3 scans sent before the first (scan 2)" in text
    assert "59 of 60 received: 1 still in the node" in text
    result.labelled_span = (1, 99)
    assert "97 of 100 sent: does NOT add up (3 unaccounted, more than the 1 scans at the edges)" in report(result)


def _count(text: str, pattern: str) -> int:
    found = re.search(pattern, text)
    assert found, f"{pattern!r} not in:\n{text}"
    return int(found.group(1))


@pytest.mark.ros
@pytest.mark.slow
def test_a_short_soak_prints_counters_that_account_for_every_scan(kitti_sequence):
    run = subprocess.run(
        [sys.executable, "-m", "fmvnet_ros.benchmarks.soak", "--minutes", "0.1", "--kitti", str(kitti_sequence),
         "--domain-id", str(domain_id())],
        capture_output=True, text=True, timeout=240,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    text = run.stdout
    sent = _count(text, r"soak: (\d+) real SemanticKITTI scans sent at 10 Hz")
    received, processed = _count(text, r"received (\d+), processed"), _count(text, r"processed (\d+), dropped")
    dropped, lost = _count(text, r"dropped (\d+) \(newer"), _count(text, r"lost in transit (\d+) \(DDS")
    rejected, idle = _count(text, r"rejected (\d+), idle"), _count(text, r"idle (\d+)")
    assert sent == 60 and processed >= 1 and rejected == 0 and idle == 0
    assert _count(text, r"stamp jumps (\d+) \(counted beside") == 0  # stamps a scan period apart
    # Every scan that arrived has its fate counted once the node reported after the last one.
    assert processed + dropped + rejected + idle == received and "received: adds up" in text
    # The stamp gaps count what best effort lost on the way; only losses before the first or
    # after the last scan received show in no gap.
    assert received + lost <= sent and "does NOT add up" not in text, text
    assert "= sent: adds up" in text or "lost at the edges, among the" in text
    assert _count(text, r"labelled clouds back: (\d+)") == processed
    assert re.search(r"min 1: [\d.]+ ms \(\d+ scans\)", text) and re.search(r"slope after the first 3 s: [+-][\d.]+ MiB/min", text)
