"""``fmvnet bench``: per-scan latency of every stage, over real scans or the clouds of a bag.

Two tables, each stage as min / median / p90 / p99 / max over scans x ``--repeat``:

* **pre-processing** (the paper's Table XIV, side by side): ``sp`` (spherical
  projection + network input), ``su++`` (RIG + scan unfolding + network input) and
  ``su++_knni`` (the same with KNNI-A), with the stages of
  :mod:`fmvnet_core.benchmarks.preprocess` (``rings``, ``su_lut``, ``knni``, ``tensor``,
  ``sp_lut``: the pipelines' own timings) and ``nla`` (7x7 back-projection), at ``--height`` x
  ``--width``; the three totals and ``nla`` are wall time around the calls;
* **node path** (with a model): the ROS node's own per-scan work on each PointCloud2, as
  ``fmvnet replay`` runs it without ROS: ``convert`` (decode the buffer), ``project``,
  ``knni``, ``inference``, ``nla``, ``publish`` (encode the labelled cloud) and ``total``
  (end to end), at the model's image size.

Without a model (``--model``, else the shipped one if present), or with ``--no-inference``, only
pre- and post-processing are timed and the output says that inference was not. ``--png``
draws (matplotlib) a histogram of the end-to-end (or, without a model, the SU++ +KNNI
pre-processing) latency with its median, p90 and p99 marked, and beside it
(``NAME_stages.png``) the per-stage breakdown: each stage's median and p90. Like the node,
the process keeps freed memory for the next scan (``--default-allocator``: glibc's defaults).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from fmvnet_core.data.bags import (
    CLOUD_TYPE,
    bag_cloud_message,
    cloud_from_message,
    deserialize,
    read_raw_messages,
)
from fmvnet_core.support.allocator import retain_freed_memory
from fmvnet_core.data.bag_scans import kitti_clouds
from fmvnet_core.benchmarks.preprocess import PREPROCESSINGS, STAGES, stage_times
from fmvnet_core.inference.engine import PRECISION_CHOICES, ModelError
from fmvnet_core.projection.pipeline import PipelineConfig
from fmvnet_core.support.plots import latency_histogram, stage_breakdown
from fmvnet_core.errors import DataError
from fmvnet_core.support.timing import cpu_description, stats
# The node's own per-scan path (numpy + onnxruntime; these modules import no rclpy).
from fmvnet_ros.offline import OfflineLabeller, input_topic, node_parameters, parse_overrides, resolve_model
from fmvnet_ros.scan_input import ScanRejected, valid_returns


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--kitti", type=Path, help="KITTI / SemanticKITTI sequence folder")
    source.add_argument("--bag", type=Path, help="bag with PointCloud2 clouds (e.g. from fmvnet kitti2bag)")
    parser.add_argument("--scans", help="--kitti: inclusive scan range A-B")
    parser.add_argument("--topic", help="--bag: cloud topic (default: its only one)")
    parser.add_argument("--height", type=int, help="pre-processing image height (default: the model's, else the sensor's rings)")
    parser.add_argument("--width", type=int, help="pre-processing image width (default: the model's, else the sensor's)")
    parser.add_argument("--model", help="ONNX model to time inference with (default: the shipped one, if present)")
    parser.add_argument("--no-inference", action="store_true", help="time pre- and post-processing only, even with a model")
    parser.add_argument("--providers", nargs="+", help="ONNX Runtime providers in order, e.g. cuda cpu")
    parser.add_argument("--precision", choices=PRECISION_CHOICES, default="auto",
                        help="inference precision (default auto, as the node)")
    parser.add_argument("--threads", type=int, default=0, help="inference threads (0 = the runtime's default)")
    parser.add_argument("--repeat", type=int, default=3, help="times each scan is processed (default 3)")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE", help="node parameter override")
    parser.add_argument("--default-allocator", action="store_true",
                        help="leave glibc's allocator settings as they are (default: keep freed memory, as the node)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--png", type=Path, help="write a latency histogram PNG here, and the stage chart beside it (NAME_stages.png)")


def _kitti_clouds(path: Path, scans: str | None) -> list:
    """PointCloud2 messages of :func:`kitti_clouds`."""
    return [bag_cloud_message(cloud, stamp_ns, "velodyne") for stamp_ns, cloud in kitti_clouds(path, scans)]


def _bag_clouds(bag: Path, topic: str | None) -> list:
    """The clouds of ``--topic``, else of the bag's only input topic (as ``fmvnet replay`` picks it)."""
    return [deserialize(m.data, CLOUD_TYPE) for m in read_raw_messages(bag, [input_topic(bag, topic)])]


def _points(msg) -> np.ndarray:
    """(N, 4) float32 x, y, z, intensity of the returns of a cloud (no NaN, no (0, 0, 0))."""
    cloud = cloud_from_message(msg)
    points = np.stack([cloud[n] for n in ("x", "y", "z", "intensity")], axis=1).astype(np.float32)
    return points[valid_returns(points)]


def run_bench(args: argparse.Namespace) -> dict:
    messages = _kitti_clouds(args.kitti, args.scans) if args.kitti else _bag_clouds(args.bag, args.topic)
    if not messages:
        raise DataError("no clouds to time")
    if args.repeat < 1:
        raise DataError(f"--repeat must be >= 1, got {args.repeat}")
    model, why = None, "--no-inference"
    if not args.no_inference:
        try:
            model = resolve_model(args.model)
        except ModelError as err:
            if args.model is not None:
                raise
            why = str(err)
    labeller = None
    if model is not None:
        overrides = parse_overrides(args.param)
        if args.providers:
            overrides["providers"] = list(args.providers)
        overrides["threads"] = args.threads
        overrides["precision"] = args.precision
        labeller = OfflineLabeller(model, node_parameters(None, overrides))
        config = labeller.pipeline.config
    else:
        config = PipelineConfig.from_dataset("semantickitti")
    if args.height or args.width:
        config = dataclasses.replace(config, height=args.height or config.height, width=args.width or config.width)

    allocator = "glibc defaults" if args.default_allocator else retain_freed_memory()
    pre: dict[str, list[float]] = {}
    node: dict[str, list[float]] = {}
    scans = [_points(m) for m in messages]
    for points in scans:  # all repeats of a scan in one call: it builds and warms the pipelines
        for stage, times in stage_times(points, config, args.repeat).items():
            pre.setdefault(stage, []).extend(times)
    if labeller is not None:
        for _ in range(args.repeat):
            for msg in messages:
                try:
                    _, timings = labeller.label(msg)
                except ScanRejected as err:
                    raise DataError(f"the node would skip this scan: [{err.kind}] {err}") from err
                for stage, value in timings.items():
                    node.setdefault(stage, []).append(value)
    result = {
        "cpu": cpu_description(),
        "scans": len(messages),
        "repeat": args.repeat,
        "points_median": int(np.median([len(p) for p in scans])),
        "preprocess_size": f"{config.height}x{config.width}",
        "allocator": allocator,
        "preprocess": {name: stats(pre[name]) for name in PREPROCESSINGS},
        "preprocess_stages": {s: stats(pre[s]) for s in STAGES},
        "inference_timed": labeller is not None,
    }
    if labeller is not None:
        model_config = labeller.pipeline.config
        result["model"] = str(model)
        result["model_size"] = f"{model_config.height}x{model_config.width}"
        result["providers"] = labeller.engine.providers
        result["provider"] = labeller.engine.provider
        result["precision"] = labeller.engine.precision
        result["node"] = {stage: stats(v) for stage, v in node.items()}
    else:
        result["inference_not_timed_because"] = why
    if args.png is not None:
        if labeller is not None:
            values, stages = node["total"], result["node"]
            what, per_stage = f"node path at {result['model_size']}, end to end", f"node path at {result['model_size']}"
        else:
            values, stages = pre["su++_knni"], result["preprocess_stages"]
            what = f"SU++ +KNNI pre-processing at {result['preprocess_size']}"
            per_stage = f"pre-/post-processing at {result['preprocess_size']}"
        result["png"] = str(latency_histogram(values, args.png, what))
        stages_png = args.png.with_name(f"{args.png.stem}_stages{args.png.suffix}")
        result["png_stages"] = str(stage_breakdown(stages, stages_png, f"{per_stage}, per stage"))
    return result


def format_report(result: dict) -> str:
    def table(title: str, rows: dict[str, dict[str, float]]) -> list[str]:
        lines = [title, f"  {'stage':<12}{'min':>9}{'median':>9}{'p90':>9}{'p99':>9}{'max':>9}"]
        for name, s in rows.items():
            lines.append(f"  {name:<12}" + "".join(f"{s[k]:9.2f}" for k in ("min", "median", "p90", "p99", "max")))
        return lines

    lines = [f"{result['scans']} scans x {result['repeat']} (median {result['points_median']} points), ms per scan, "
             f"CPU {result['cpu']}"]
    lines += table(f"pre-processing at {result['preprocess_size']} (Table XIV; {result['allocator']})",
                   result["preprocess"])
    lines += table("pre-/post-processing stages", result["preprocess_stages"])
    if result["inference_timed"]:
        lines += table(f"node path at {result['model_size']} on {result['provider']} in {result['precision']} "
                       f"({result['model']})",
                       result["node"])
    else:
        lines.append(f"inference NOT timed: {result['inference_not_timed_because']}")
    if "png" in result:
        lines.append(f"histogram: {result['png']}")
        lines.append(f"stage chart: {result['png_stages']}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    result = run_bench(args)
    print(json.dumps(result, indent=2) if args.json else format_report(result))
    return 0
