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
#: :data:`PROJECTING_STAGES`, its rings those the labeller's ``read_scan`` resolved), knni, inference, nla.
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


def cpu_name(cpuinfo: str | None = None, machine: str | None = None) -> str:
    """The CPU's name, for benchmark reports: x86's ``model name``; on ARM (whose kernel prints
    none) its kinds of core named by part number, in the order listed (``Cortex-A76 + Cortex-A55``).
    ``cpuinfo`` (default: ``/proc/cpuinfo``) and ``machine`` (default: ``platform.machine()``)."""
    fields, machine = _cpuinfo_fields(cpuinfo), machine or platform.machine()
    if machine not in ARM_MACHINES:
        return next(iter(fields.get("model name", ())), "") or platform.processor() or f"{machine} CPU"
    parts = [(int(implementer, 16), int(part, 16))
             for implementer, part in zip(fields.get("CPU implementer", ()), fields.get("CPU part", ()), strict=False)]
    names = [ARM_PARTS.get(p, f"ARM part {p[0]:#x}/{p[1]:#x}") for p in dict.fromkeys(parts)]
    return " + ".join(names) or f"{machine} CPU"


#: The instruction sets that decide which inference kernels run (``/proc/cpuinfo`` flags):
#: fp32 FMA width, int8 dot products and bf16 / AMX tiles.
ISA_FLAGS = (("AVX2", ("avx2",)), ("AVX-512", ("avx512f",)), ("VNNI", ("avx512_vnni", "avx_vnni")),
             ("AVX512-BF16", ("avx512_bf16",)), ("AMX", ("amx_bf16", "amx_int8", "amx_tile")))
#: Their ARM counterparts (``/proc/cpuinfo`` Features): 128-bit SIMD, fp16 arithmetic, int8 dot
#: products and matrix multiply, bf16, scalable vectors.
ARM_ISA_FLAGS = (("NEON", ("asimd",)), ("FP16", ("asimdhp",)), ("DOTPROD", ("asimddp",)), ("I8MM", ("i8mm",)),
                 ("BF16", ("bf16",)), ("SVE", ("sve",)))
#: ``platform.machine()`` of 64-bit ARM (Linux, macOS).
ARM_MACHINES = ("aarch64", "arm64")
#: (CPU implementer, CPU part) of the cores of the robots' boards and ARM servers: Arm Ltd's.
ARM_PARTS = {(0x41, 0xD03): "Cortex-A53", (0x41, 0xD05): "Cortex-A55", (0x41, 0xD08): "Cortex-A72",
             (0x41, 0xD0B): "Cortex-A76", (0x41, 0xD0C): "Neoverse-N1", (0x41, 0xD40): "Neoverse-V1",
             (0x41, 0xD42): "Cortex-A78AE", (0x41, 0xD4F): "Neoverse-V2"}


def isa_features(flags: set[str] | None = None, machine: str | None = None) -> tuple[list[str], list[str]]:
    """(present, absent) of :data:`ISA_FLAGS` (:data:`ARM_ISA_FLAGS` on an ARM ``machine``,
    default ``platform.machine()``) among ``flags`` (default: this CPU's)."""
    arm = (machine or platform.machine()) in ARM_MACHINES
    if flags is None:
        flags = set(" ".join(_cpuinfo_fields(None).get("Features" if arm else "flags", ())).split())
    table = ARM_ISA_FLAGS if arm else ISA_FLAGS
    present = [name for name, names in table if flags & set(names)]
    return present, [name for name, _ in table if name not in present]


def cpu_description(cpuinfo: str | None = None, machine: str | None = None) -> str:
    """Name, cores and the instruction sets that matter, as benchmarks print them:
    ``AMD EPYC, 2 cores (AVX2; no AVX-512, VNNI, AVX512-BF16, AMX)``,
    ``Cortex-A76, 4 cores (NEON, FP16, DOTPROD; no I8MM, BF16, SVE)``. ``cpuinfo`` (default:
    ``/proc/cpuinfo``) and ``machine`` (default: ``platform.machine()``) describe another CPU."""
    machine = machine or platform.machine()
    arm = machine in ARM_MACHINES
    fields = _cpuinfo_fields(cpuinfo)
    key = "Features" if arm else "flags"
    if key not in fields:  # qemu-user shows the host's /proc/cpuinfo; containers may hide it
        return f"{cpu_name(cpuinfo, machine)}, {os.cpu_count()} cores (no /proc/cpuinfo {key})"
    present, absent = isa_features(set(fields[key][0].split()), machine)
    isa = "; ".join(part for part in (", ".join(present), "no " + ", ".join(absent) if absent else "") if part)
    return f"{cpu_name(cpuinfo, machine)}, {os.cpu_count()} cores ({isa})"


def _cpuinfo_fields(text: str | None) -> dict[str, list[str]]:
    """key -> its values, one per processor, of ``/proc/cpuinfo`` (``text`` instead, where given)."""
    if text is None:
        try:
            text = Path("/proc/cpuinfo").read_text()
        except OSError:
            text = ""
    fields: dict[str, list[str]] = {}
    for line in text.splitlines():
        key, colon, value = line.partition(":")
        if colon:
            fields.setdefault(key.strip(), []).append(value.strip())
    return fields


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
