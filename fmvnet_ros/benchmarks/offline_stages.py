"""What ``fmvnet bench`` measures: per-scan latency of every stage, over real scans or the clouds of a bag.

Two tables, each stage as min / median / p90 / p99 / max over scans x ``repeat``:

* **pre-processing** (the paper's Table XIV, side by side): ``sp`` (spherical
  projection + network input), ``su++`` (RIG + scan unfolding + network input) and
  ``su++_knni`` (the same with KNNI-A), with the stages of
  :mod:`fmvnet_core.benchmarks.preprocess` (``rings``, ``su_lut``, ``knni``, ``tensor``,
  ``sp_lut``: the pipelines' own timings) and ``nla`` (7x7 back-projection), at ``height`` x
  ``width``; the three totals and ``nla`` are wall time around the calls;
* **node path** (with a model): the ROS node's own per-scan work on each PointCloud2, as
  ``fmvnet replay`` runs it without ROS: ``convert`` (decode the buffer), ``project``,
  ``knni``, ``inference``, ``nla``, ``publish`` (encode the labelled cloud) and ``total``
  (end to end), at the model's image size.

Without a model (``model``, else the shipped one if present), or with ``no_inference``, only
pre- and post-processing are timed and the output says that inference was not. ``png``
draws (matplotlib) a histogram of the end-to-end (or, without a model, the SU++ +KNNI
pre-processing) latency with its median, p90 and p99 marked, and beside it
(``NAME_stages.png``) the per-stage breakdown: each stage's median and p90. Like the node,
the process keeps freed memory for the next scan (``default_allocator``: glibc's defaults).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fmvnet_core.benchmarks.preprocess import PREPROCESSINGS, STAGES, stage_times
from fmvnet_core.data.bag_scans import kitti_clouds
from fmvnet_core.data.bags import (
    CLOUD_TYPE,
    bag_cloud_message,
    cloud_from_message,
    deserialize,
    read_raw_messages,
)
from fmvnet_core.errors import DataError
from fmvnet_core.inference.metadata import ModelError
from fmvnet_core.projection.pipeline import PipelineConfig

# The node's own per-scan path (numpy + onnxruntime; these modules import no rclpy).
from fmvnet_core.runtime.offline import OfflineLabeller, input_topic, node_parameters, parse_overrides, resolve_model
from fmvnet_core.runtime.scan_input import ScanRejected, valid_returns
from fmvnet_core.support.allocator import retain_freed_memory
from fmvnet_core.support.plots import latency_histogram, stage_breakdown
from fmvnet_core.support.timing import cpu_description, stats


@dataclass(frozen=True)
class StageBench:
    """What to time: the clouds of the KITTI sequence ``kitti`` (``scans``: an inclusive range
    A-B) or of ``bag`` (its ``topic``), each ``repeat`` times; pre-processing at ``height`` x
    ``width`` (default: the model's, else the sensor's); the node path with ``model`` (default:
    the shipped one, if present; none with ``no_inference``), its parameter overrides ``params``
    (``NAME:=VALUE``), ``providers``, ``precision`` and ``threads``; ``png``: where the latency
    histogram goes."""

    kitti: Path | None = None
    bag: Path | None = None
    scans: str | None = None
    topic: str | None = None
    height: int | None = None
    width: int | None = None
    model: str | None = None
    no_inference: bool = False
    providers: list[str] | None = None
    precision: str = "auto"
    threads: int = 0
    repeat: int = 3
    params: list[str] = field(default_factory=list)
    default_allocator: bool = False
    png: Path | None = None


def _kitti_clouds(path: Path, scans: str | None) -> list[Any]:
    """PointCloud2 messages of :func:`kitti_clouds`."""
    return [bag_cloud_message(cloud, stamp_ns, "velodyne") for stamp_ns, cloud in kitti_clouds(path, scans)]


def _bag_clouds(bag: Path, topic: str | None) -> list[Any]:
    """The clouds of ``topic``, else of the bag's only input topic (as ``fmvnet replay`` picks it)."""
    return [deserialize(m.data, CLOUD_TYPE) for m in read_raw_messages(bag, [input_topic(bag, topic)])]


def _points(msg: Any) -> np.ndarray[Any, np.dtype[np.float32]]:
    """(N, 4) float32 x, y, z, intensity of the returns of a cloud (no NaN, no (0, 0, 0))."""
    cloud = cloud_from_message(msg)
    points: np.ndarray[Any, np.dtype[np.float32]] = np.stack(
        [cloud[n] for n in ("x", "y", "z", "intensity")], axis=1).astype(np.float32)
    returns: np.ndarray[Any, np.dtype[np.float32]] = points[valid_returns(points)]
    return returns


def _labeller(bench: StageBench) -> tuple[OfflineLabeller | None, Path | None, str]:
    """The node's per-scan path with the model to time (or None, and why not)."""
    if bench.no_inference:
        return None, None, "--no-inference"
    try:
        model = resolve_model(bench.model)
    except ModelError as err:
        if bench.model is not None:
            raise
        return None, None, str(err)
    overrides = parse_overrides(bench.params)
    if bench.providers:
        overrides["providers"] = list(bench.providers)
    overrides["threads"] = bench.threads
    overrides["precision"] = bench.precision
    return OfflineLabeller(model, node_parameters(None, overrides)), model, ""


def _node_times(labeller: OfflineLabeller, messages: list[Any], repeat: int) -> dict[str, list[float]]:
    """Each stage's time (ms) of the node path on every message, ``repeat`` times over."""
    node: dict[str, list[float]] = {}
    for _ in range(repeat):
        for msg in messages:
            try:
                _, timings = labeller.label(msg)
            except ScanRejected as err:
                raise DataError(f"the node would skip this scan: [{err.kind}] {err}") from err
            for stage, value in timings.items():
                node.setdefault(stage, []).append(value)
    return node


def run_bench(bench: StageBench) -> dict[str, Any]:
    """The figures of :class:`StageBench` ``bench`` (see the module doc), as ``fmvnet bench --json`` prints them."""
    if bench.kitti is not None:
        messages = _kitti_clouds(bench.kitti, bench.scans)
    elif bench.bag is not None:
        messages = _bag_clouds(bench.bag, bench.topic)
    else:
        raise DataError("no clouds to time: neither a KITTI sequence nor a bag given")
    if not messages:
        raise DataError("no clouds to time")
    if bench.repeat < 1:
        raise DataError(f"--repeat must be >= 1, got {bench.repeat}")
    # Before the model's warm-up, so that its scan-sized blocks stay in the heap (as the node does).
    allocator = "glibc defaults" if bench.default_allocator else retain_freed_memory()
    labeller, model, why = _labeller(bench)
    config = labeller.pipeline.config if labeller is not None else PipelineConfig.from_dataset("semantickitti")
    if bench.height or bench.width:
        config = dataclasses.replace(config, height=bench.height or config.height, width=bench.width or config.width)
    pre: dict[str, list[float]] = {}
    scans = [_points(m) for m in messages]
    for points in scans:  # all repeats of a scan in one call: it builds and warms the pipelines
        for stage, times in stage_times(points, config, bench.repeat).items():
            pre.setdefault(stage, []).extend(times)
    node = _node_times(labeller, messages, bench.repeat) if labeller is not None else {}
    result: dict[str, Any] = {
        "cpu": cpu_description(),
        "scans": len(messages),
        "repeat": bench.repeat,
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
    if bench.png is not None:
        _draw(result, node["total"] if labeller is not None else pre["su++_knni"], bench.png)
    return result


def _draw(result: dict[str, Any], values: list[float], png: Path) -> None:
    """The latency histogram of ``values`` (end to end, or without a model the SU++ +KNNI
    pre-processing) at ``png`` and the per-stage chart beside it; their paths go into ``result``."""
    if result["inference_timed"]:
        stages = result["node"]
        what, per_stage = f"node path at {result['model_size']}, end to end", f"node path at {result['model_size']}"
    else:
        stages = result["preprocess_stages"]
        what = f"SU++ +KNNI pre-processing at {result['preprocess_size']}"
        per_stage = f"pre-/post-processing at {result['preprocess_size']}"
    result["png"] = str(latency_histogram(values, png, what))
    stages_png = png.with_name(f"{png.stem}_stages{png.suffix}")
    result["png_stages"] = str(stage_breakdown(stages, stages_png, f"{per_stage}, per stage"))

def format_report(result: dict[str, Any]) -> str:
    """The figures of :func:`run_bench` as tables, as ``fmvnet bench`` prints them."""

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
