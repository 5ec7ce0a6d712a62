"""Pre-processing latency per scan, stage by stage (Table XIV), on real KITTI scans.

    python -m fmvnet_core.benchmarks.preprocess --kitti SEQUENCE_DIR [--widths 512,1024,2048]
        [--repeats 50] [--scans A-B] [--json] [--default-allocator]

The stages are what :class:`~fmvnet_core.projection.pipeline.Pipeline` measures of itself while it runs
(the figures the node reports); the totals are wall time around each ``Pipeline.preprocess``
call, so they hold the stages plus the little between them, and ``nla`` is wall time around
:func:`~fmvnet_core.projection.postprocess.nla_pixels`. Three pre-processings
(the paper's Table XIV): ``sp`` (spherical projection + network input),
``su++`` (RIG + scan unfolding + network input) and ``su++_knni`` (the same with KNNI-A:
what a ring-less KITTI scan costs before inference; target <= 3 ms at 64x2048). Stages of
``su++_knni``: ``rings`` (RIG, Alg. 1), ``su_lut`` (the SU++ LUT), ``knni`` (Alg. 2 on the LUT),
``tensor`` (the normalised 6-channel input and the range image, gathered from the points);
``sp_lut`` is the LUT of ``sp``, and
``nla`` the 7x7 NLA back-projection (target <= 5 ms). Each figure is the median over all
scans and repetitions. Pin it to one core (``taskset -c 1 python -m ...``).

The process keeps freed memory for the next scan as the node does
(:func:`fmvnet_core.support.allocator.retain_freed_memory`); ``--default-allocator`` measures without.
:func:`stage_times` (with :data:`PREPROCESSINGS` and :data:`STAGES`) is reused by ``fmvnet bench``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from ..config import dataset_config
from ..datasets.semantickitti import SemanticKittiSequence
from ..errors import DataError
from ..projection.pipeline import Pipeline, PipelineConfig, ProjectionKind
from ..projection.postprocess import nla_pixels
from ..projection.range_image import KnniVariant
from ..support.allocator import retain_freed_memory
from ..support.options import parse_widths
from ..support.timing import cpu_description
from .options import positive

#: The three pre-processings of Table XIV, as (projection, KNNI variant).
PREPROCESSINGS: dict[str, tuple[ProjectionKind, Literal[KnniVariant, "none"]]] = {
    "sp": ("sp", "none"), "su++": ("su++", "none"), "su++_knni": ("su++", "A")}
#: Stages of the su++_knni pipeline (its own timing names), as the benchmark calls them.
SU_STAGES = {"rings": "rings", "su_lut": "project", "knni": "knni", "tensor": "tensor"}
STAGES = (*SU_STAGES, "sp_lut", "nla")
TARGETS_MS = {("su++_knni", 2048): 3.0, ("nla", 2048): 5.0}


def time_call(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> list[float]:
    """Milliseconds of ``repeats`` calls of ``fn`` (after ``warmup`` untimed calls)."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return times


def stage_times(points: np.ndarray, config: PipelineConfig, repeats: int) -> dict[str, list[float]]:
    """ms of each of :data:`STAGES` and :data:`PREPROCESSINGS` for one scan, ``repeats`` times,
    under ``config`` (its size, normalisation, windows); each pipeline, and NLA, is warmed up
    first. Call it once per scan with all the repeats: each call builds and warms the pipelines."""
    pipelines = {
        name: Pipeline(dataclasses.replace(config, projection=projection, knni_variant=variant))
        for name, (projection, variant) in PREPROCESSINGS.items()
    }
    times: dict[str, list[float]] = {name: [] for name in (*STAGES, *PREPROCESSINGS)}
    last = {name: pipeline.preprocess(points) for name, pipeline in pipelines.items()}  # warm-up
    for _ in range(repeats):
        for name, pipeline in pipelines.items():
            start = time.perf_counter()
            prepared = last[name] = pipeline.preprocess(points)
            times[name].append((time.perf_counter() - start) * 1e3)
            if name == "su++_knni":
                for stage, own_name in SU_STAGES.items():
                    times[stage].append(prepared.timings_ms[own_name])
            elif name == "sp":
                times["sp_lut"].append(prepared.timings_ms["project"])
    filled = last["su++_knni"]  # NLA back-projects the KNNI-filled image, as the node does
    projection = filled.projection
    times["nla"] = time_call(
        lambda: nla_pixels(filled.range_image, projection, config.nla_window), repeats
    )
    return times


def run_benchmark(
    scans: list[np.ndarray], widths: list[int], repeats: int, dataset: str = "semantickitti"
) -> dict[int, dict[str, float]]:
    """Median ms per stage and width over all scans and repetitions."""
    results = {}
    for width in widths:
        config = PipelineConfig.from_dataset(dataset, width=width)
        collected: dict[str, list[float]] = {}
        for points in scans:
            for stage, times in stage_times(points, config, repeats).items():
                collected.setdefault(stage, []).extend(times)
        results[width] = {stage: float(np.median(times)) for stage, times in collected.items()}
    return results


def format_table(results: dict[int, dict[str, float]], height: int = 64) -> str:
    """Stages as rows, widths as columns, medians in ms; targets marked where they apply."""
    widths = list(results)
    stages = list(next(iter(results.values())))
    lines = [f"{'stage (median ms)':<18}" + "".join(f"{f'{height}x{w}':>12}" for w in widths)]
    for stage in stages:
        cells = []
        for width in widths:
            value = results[width][stage]
            target = TARGETS_MS.get((stage, width))
            mark = "" if target is None else (" ok" if value <= target else " !!")
            cells.append(f"{value:9.3f}{mark:3}")
        lines.append(f"{stage:<18}" + "".join(cells))
    lines.append("targets at 64x2048: su++_knni <= 3 ms, nla <= 5 ms (ok / !! = met / missed)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmvnet_core.benchmarks.preprocess", description=__doc__.splitlines()[0])
    parser.add_argument("--kitti", required=True, help="SemanticKITTI sequence folder")
    parser.add_argument("--scans", help="scan range A-B, default all")
    parser.add_argument("--widths", default="512,1024,2048")
    parser.add_argument("--repeats", type=positive, default=50)
    parser.add_argument("--json", action="store_true", help="print the medians as JSON")
    parser.add_argument(
        "--default-allocator", action="store_true", help="leave glibc's allocator settings as they are"
    )
    args = parser.parse_args(argv)
    try:
        widths = parse_widths(args.widths)
        sequence = SemanticKittiSequence(args.kitti, scans=args.scans)
        scans = [sequence[i].points for i in range(len(sequence))]
    except (DataError, ValueError) as err:
        print(f"benchmark: {err}", file=sys.stderr)
        return 1
    allocator = "allocator: glibc defaults" if args.default_allocator else retain_freed_memory()
    results = run_benchmark(scans, widths, args.repeats, sequence.dataset)
    if args.json:
        print(json.dumps({"cpu": cpu_description(), "allocator": allocator,
                          "widths": {str(w): r for w, r in results.items()}}, indent=2))
    else:
        height = dataset_config(sequence.dataset).sensor.num_rings
        print(f"{len(scans)} scans x {args.repeats} repetitions, median ms per scan (wall time); {allocator}; "
              f"CPU {cpu_description()}")
        print(format_table(results, height))
    return 0


if __name__ == "__main__":
    sys.exit(main())
