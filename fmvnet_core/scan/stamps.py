"""Header stamps (``builtin_interfaces/Time``: ``sec``, ``nanosec``) as integer nanoseconds and back,
written once for every message type (rosbags', rclpy's and the node's own headers)."""

from __future__ import annotations

from typing import Any

NS_PER_S = 1_000_000_000


def stamp_ns(header: Any) -> int:
    """Integer nanoseconds of ``header.stamp`` (any object with ``sec`` and ``nanosec`` there)."""
    return int(header.stamp.sec) * NS_PER_S + int(header.stamp.nanosec)


def sec_nanosec(ns: int) -> tuple[int, int]:
    """Integer nanoseconds -> (sec, nanosec) of a ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return sec, nanosec
