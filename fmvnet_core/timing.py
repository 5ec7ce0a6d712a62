"""Summaries of latencies."""

from __future__ import annotations

import numpy as np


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
