"""Pre-processing latency per scan, stage by stage (tab:time_consumed), on real KITTI scans.

    python -m fmvnet_core.benchmarks.preprocess --kitti SEQUENCE_DIR [--widths 512,1024,2048]
        [--repeats 50] [--scans A-B] [--json] [--cpu-time]

Stages at each width: ``rings`` (RIG, Alg. 1), ``su_image`` (SU++ LUT + range image, reusing
RIG's azimuths as the pipeline does),
``knni`` (KNNI-A), ``tensor`` (normalised 6-channel input), their sum ``su_total`` (what a
ring-less KITTI scan costs before inference; target <= 3 ms at 64x2048), ``pipeline`` (the
same through :class:`~fmvnet_core.pipeline.Pipeline`), ``sp_image`` (SP LUT + range image,
for comparison) and ``nla`` (7x7 NLA back-projection; target <= 5 ms). Each figure is the
median over all scans and repetitions. Pin it to one core (``taskset -c 1 python -m ...``).

The stage functions and :func:`time_call` / :func:`format_table` are reused by ``fmvnet bench``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Callable

import numpy as np

from ..config import dataset_config
from ..datasets.semantickitti import SemanticKittiSequence
from ..pipeline import Pipeline, PipelineConfig
from ..postprocess import nla_pixels
from ..projection import scan_unfolding, spherical_projection
from ..range_image import build_range_image, knni, network_input
from ..readers import DataError
from ..rings import ring_indices

#: Stages whose sum is the SU++ pre-processing of a scan without a ring field.
SU_STAGES = ("rings", "su_image", "knni", "tensor")
TARGETS_MS = {("su_total", 2048): 3.0, ("nla", 2048): 5.0}


Clock = Callable[[], float]


def time_call(fn: Callable[[], Any], repeats: int, clock: Clock = time.perf_counter) -> list[float]:
    """Milliseconds of ``repeats`` calls of ``fn`` (after one untimed warm-up call).

    ``clock`` is wall time by default; ``time.process_time`` counts only this process's CPU
    time, which leaves out the time a shared, overloaded machine spends running others.
    """
    fn()
    times = []
    for _ in range(repeats):
        start = clock()
        fn()
        times.append((clock() - start) * 1e3)
    return times


def stage_times(
    points: np.ndarray, config: PipelineConfig, repeats: int, clock: Clock = time.perf_counter
) -> dict[str, list[float]]:
    """Per-stage times (ms) of one scan under ``config`` (its width, normalisation, windows)."""
    height, width = config.height, config.width
    rings = ring_indices(points, max_rings=height)
    projection = scan_unfolding(points, rings.ring_index, height, width, rings.azimuth)
    image = build_range_image(points, projection)
    filled = knni(image, config.knni_window, "A")
    pipeline = Pipeline(config)
    times = {
        "rings": time_call(lambda: ring_indices(points, max_rings=height), repeats, clock),
        "su_image": time_call(
            lambda: build_range_image(
                points, scan_unfolding(points, rings.ring_index, height, width, rings.azimuth)
            ),
            repeats,
            clock,
        ),
        # Copies the image (inplace=False) so that every repetition starts unfilled; the
        # pipeline fills in place and saves that copy, so su_total slightly overstates it.
        "knni": time_call(lambda: knni(image, config.knni_window, "A"), repeats, clock),
        "tensor": time_call(lambda: network_input(filled, config.normalization), repeats, clock),
        "pipeline": time_call(lambda: pipeline.preprocess(points), repeats, clock),
        "sp_image": time_call(
            lambda: build_range_image(
                points, spherical_projection(points, height, width, config.fov_up_deg, config.fov_down_deg)
            ),
            repeats,
            clock,
        ),
        "nla": time_call(
            lambda: nla_pixels(filled.values[0], projection.point_range, projection, config.nla_window),
            repeats,
            clock,
        ),
    }
    times["su_total"] = list(np.sum([times[s] for s in SU_STAGES], axis=0))
    return times


def run_benchmark(
    scans: list[np.ndarray],
    widths: list[int],
    repeats: int,
    dataset: str = "semantickitti",
    clock: Clock = time.perf_counter,
) -> dict[int, dict[str, float]]:
    """Median ms per stage and width over all scans and repetitions."""
    results = {}
    for width in widths:
        config = PipelineConfig.from_dataset(dataset, width=width)
        collected: dict[str, list[float]] = {}
        for points in scans:
            for stage, times in stage_times(points, config, repeats, clock).items():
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
    lines.append("targets at 64x2048: su_total <= 3 ms, nla <= 5 ms (ok / !! = met / missed)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmvnet_core.benchmarks.preprocess", description=__doc__.splitlines()[0])
    parser.add_argument("--kitti", required=True, help="SemanticKITTI sequence folder")
    parser.add_argument("--scans", help="scan range A-B, default all")
    parser.add_argument("--widths", default="512,1024,2048")
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--json", action="store_true", help="print the medians as JSON")
    parser.add_argument(
        "--cpu-time", action="store_true", help="time with this process's CPU time instead of wall time"
    )
    args = parser.parse_args(argv)
    try:
        widths = [int(w) for w in args.widths.split(",")]
        sequence = SemanticKittiSequence(args.kitti, scans=args.scans)
        scans = [sequence[i].points for i in range(len(sequence))]
    except (DataError, ValueError) as err:
        print(f"benchmark: {err}", file=sys.stderr)
        return 1
    clock = time.process_time if args.cpu_time else time.perf_counter
    results = run_benchmark(scans, widths, args.repeats, sequence.dataset, clock)
    if args.json:
        print(json.dumps({str(w): r for w, r in results.items()}, indent=2))
    else:
        height = dataset_config(sequence.dataset).sensor.num_rings
        kind = "CPU time" if args.cpu_time else "wall time"
        print(f"{len(scans)} scans x {args.repeats} repetitions, median per scan ({kind})")
        print(format_table(results, height))
    return 0


if __name__ == "__main__":
    sys.exit(main())
