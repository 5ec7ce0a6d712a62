"""Summaries of latencies, and the CPU they were measured on (its name and instruction sets)."""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: What ``Pipeline.preprocess`` times (``Prepared.timings_ms``), in order: rings (RIG, or the
#: sensor's ring order), project (the SU++ or SP look-up table, and the label image of training
#: scans), knni (Alg. 2), tensor (the network input and range image, gathered from the points).
PREPROCESS_STAGES = ("rings", "project", "knni", "tensor")
#: What ``Pipeline.postprocess`` adds to ``Prepared.timings_ms`` (NLA, or KNN voting, Sec. III-D).
POSTPROCESS_STAGE = "postprocess"
#: What the labeller times per scan: convert (message -> points), project (the pipeline's
#: :data:`PROJECTING_STAGES`), knni, inference, nla.
LABELLER_STAGES = ("convert", "project", "knni", "inference", "nla")
#: The stages of ``Pipeline.preprocess`` that the labeller's ``project`` adds up.
PROJECTING_STAGES = ("rings", "project", "tensor")
#: The node's stages, each published as ``~/debug/processing_time/<stage>_ms``: the labeller's,
#: then publish and the total.
SCAN_STAGES = (*LABELLER_STAGES, "publish", "total")


def interleaved_ms(calls: Sequence[Callable[[Any], object]], inputs: Sequence[Any], rounds: int,
                   warm_rounds: int = 0) -> list[list[float]]:
    """ms of each of ``calls`` in each of ``rounds`` rounds, after ``warm_rounds`` untimed ones:
    round ``r`` runs every call on ``inputs[r % len(inputs)]`` in turn, in reversed order every
    other round. The one way this project compares runtimes or versions: these machines drift from
    minute to minute, and the call that runs second on an input finds it in the cache."""
    times: list[list[float]] = [[] for _ in calls]
    order = list(range(len(calls)))
    for round_index in range(warm_rounds + rounds):
        item = inputs[round_index % len(inputs)]
        for i in order:
            start = time.perf_counter()  # looked up each call: compare_node swaps the clock
            calls[i](item)
            if round_index >= warm_rounds:
                times[i].append((time.perf_counter() - start) * 1e3)
        order.reverse()
    return times


def stage_ms(stages: Sequence[str], instants: Sequence[float]) -> dict[str, float]:
    """{stage: ms} between consecutive ``time.perf_counter`` ``instants``, one more than ``stages``."""
    return {stage: (end - begin) * 1e3 for stage, begin, end in zip(stages, instants[:-1], instants[1:], strict=True)}


def labeller_timings(convert_ms: float, preprocess_ms: Mapping[str, float], inference_ms: float,
                     nla_ms: float) -> dict[str, float]:
    """{stage: ms} of :data:`LABELLER_STAGES` for one scan; ``preprocess_ms`` is
    ``Pipeline.preprocess``'s (:data:`PREPROCESS_STAGES`)."""
    return {
        "convert": convert_ms,
        "project": sum(preprocess_ms[s] for s in PROJECTING_STAGES),
        "knni": preprocess_ms["knni"],
        "inference": inference_ms,
        "nla": nla_ms,
    }


def scan_timings(labeller_ms: Mapping[str, float], start: float, labelled: float, done: float,
                 parsed: float | None = None) -> dict[str, float]:
    """{stage: ms} of :data:`SCAN_STAGES` for one scan: the labeller's (:func:`labeller_timings`),
    publish from ``labelled`` to ``done`` and the total from ``start``; ``convert`` also covers
    the parsing of the serialized message, from ``start`` to ``parsed``, where the caller parsed
    it (``time.perf_counter`` instants)."""
    timings = dict(labeller_ms)
    if parsed is not None:
        timings["convert"] += (parsed - start) * 1e3
    timings["publish"] = (done - labelled) * 1e3
    timings["total"] = (done - start) * 1e3
    return timings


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
