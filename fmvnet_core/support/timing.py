"""Summaries of latencies, and the name of the CPU they were measured on."""

from __future__ import annotations

import platform
from pathlib import Path

import numpy as np

#: What the labeller times per scan: convert (message -> points), project (rings, SU++ or SP look-up
#: table, tensor), knni, inference, nla.
LABELLER_STAGES = ("convert", "project", "knni", "inference", "nla")
#: The node's stages, each published as ``~/debug/processing_time/<stage>_ms``: the labeller's,
#: then publish and the total.
SCAN_STAGES = (*LABELLER_STAGES, "publish", "total")


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo``), for benchmark reports."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def stats(values: list[float]) -> dict[str, float]:
    """min / median / p90 / p99 / max of a list of milliseconds (empty -> {})."""
    if not values:
        return {}
    v = np.asarray(values, dtype=np.float64)
    return {
        "n": int(v.size),
        "min": float(v.min()),
        "median": float(np.median(v)),
        "p90": float(np.percentile(v, 90)),
        "p99": float(np.percentile(v, 99)),
        "max": float(v.max()),
    }
