"""Summaries of latencies, and the CPU they were measured on (its name and instruction sets)."""

from __future__ import annotations

import os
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
    value = _cpuinfo("model name")
    return value or platform.processor() or "unknown CPU"


#: The instruction sets that decide which inference kernels run (``/proc/cpuinfo`` flags):
#: fp32 FMA width, int8 dot products and bf16 / AMX tiles.
ISA_FLAGS = (("AVX2", ("avx2",)), ("AVX-512", ("avx512f",)), ("VNNI", ("avx512_vnni", "avx_vnni")),
             ("AVX512-BF16", ("avx512_bf16",)), ("AMX", ("amx_bf16", "amx_int8", "amx_tile")))


def isa_features(flags: set[str] | None = None) -> tuple[list[str], list[str]]:
    """(present, absent) of :data:`ISA_FLAGS` among ``flags`` (default: this CPU's)."""
    if flags is None:
        flags = set(_cpuinfo("flags").split())
    present = [name for name, names in ISA_FLAGS if flags & set(names)]
    return present, [name for name, _ in ISA_FLAGS if name not in present]


def cpu_description() -> str:
    """Model name, cores and the instruction sets that matter, as benchmarks print them:
    ``AMD EPYC, 2 cores (AVX2; no AVX-512, VNNI, AVX512-BF16, AMX)``."""
    present, absent = isa_features()
    isa = "; ".join(part for part in (", ".join(present), "no " + ", ".join(absent) if absent else "") if part)
    return f"{cpu_name()}, {os.cpu_count()} cores ({isa or 'no /proc/cpuinfo flags'})"


def _cpuinfo(key: str) -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.split(":", 1)[0].strip() == key:
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return ""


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
