"""The one paced sender (``fmvnet replay --live``, ``fmvnet demo``, the live-node benchmarks):
each scan built and published once it is due, its publish time kept by stamp."""

from __future__ import annotations

import time

import pytest

from fmvnet_core.runtime.pacing import PacedSender, as_recorded, at_rate


def test_schedules_give_the_offsets_of_a_sensor_and_of_a_recording():
    assert [at_rate(10.0)(i) for i in range(3)] == [0.0, 0.1, 0.2]
    recorded = as_recorded([5_000_000_000, 5_100_000_000, 5_400_000_000], rate=2.0)
    assert [recorded(i) for i in range(3)] == pytest.approx([0.0, 0.05, 0.2])


def test_each_scan_is_built_and_published_once_due_and_its_time_kept_by_stamp():
    published: list[str] = []
    built_at: list[float] = []
    sender = PacedSender(published.append, at_rate(50.0))

    def scan(index: int) -> tuple[int, str]:
        built_at.append(time.perf_counter() - sender.start)
        return 1000 + index, f"scan {index}"

    stamps = list(sender.send(3, scan))
    assert stamps == [1000, 1001, 1002] and published == ["scan 0", "scan 1", "scan 2"] and sender.sent == 3
    assert all(at >= index / 50.0 for index, at in enumerate(built_at))
    assert list(sender.published_at) == stamps
    assert all(sender.published_at[1000 + i] - sender.start >= built_at[i] for i in range(3))


def test_without_a_schedule_the_caller_sets_the_pace_between_scans():
    published: list[int] = []
    sender = PacedSender(published.append)
    for stamp in sender.send(2, lambda index: (index, index)):
        assert published[-1] == stamp and sender.sent == stamp + 1  # published before the caller waits
    assert published == [0, 1]
    sender.send_all(2, lambda index: (10 + index, 10 + index))
    assert published == [0, 1, 10, 11] and sender.sent == 4 and list(sender.published_at) == [0, 1, 10, 11]
