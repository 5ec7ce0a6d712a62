"""The node's per-scan path without a ROS graph: its parameters (defaults, parameter file,
``NAME:=VALUE`` overrides), its model file, and a bag labelled offline (``fmvnet replay``,
``fmvnet bench``).

Every cloud of the bag goes through the node's own per-scan path
(:func:`fmvnet_core.runtime.scan_input.read_scan`, :class:`fmvnet_core.projection.pipeline.Pipeline` and
:class:`fmvnet_core.inference.engine.InferenceEngine` configured from the model metadata,
:func:`fmvnet_core.runtime.scan_io.write_labelled`) and is recorded on the node's
:data:`~fmvnet_core.runtime.topics.OUTPUT_TOPIC`. Imports neither rclpy nor torch.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from fmvnet_core.config import config_dir
from fmvnet_core.data import bags
from fmvnet_core.errors import DataError
from fmvnet_core.inference.metadata import ModelError
from fmvnet_core.runtime.labeller import ScanLabeller, StartupError, resolve_model_path
from fmvnet_core.runtime.parameters import NODE_NAME, SHIPPED_MODEL, NodeSettings
from fmvnet_core.runtime.scan_input import ScanRejected
from fmvnet_core.runtime.topics import OUTPUT_TOPIC
from fmvnet_core.support.progress import Progress
from fmvnet_core.support.timing import scan_timings, stats

NODE_PARAMS_FILE = "fmvnet_node.yaml"
_LOG = logging.getLogger("fmvnet")


def params_file(path: Path | None = None) -> Path:
    return path if path is not None else config_dir() / NODE_PARAMS_FILE


def node_parameters(path: Path | None = None, overrides: dict[str, object] | None = None,
                    warn: Callable[[str], object] = _LOG.warning) -> NodeSettings:
    """The node's settings from its defaults, then the parameter file, then ``overrides``,
    validated by the node's own :meth:`NodeSettings.from_values`."""
    values: dict[str, object] = {}
    file = params_file(path)
    if file.is_file():
        try:
            data = yaml.safe_load(file.read_text()) or {}
            section = data.get(NODE_NAME, data.get("/**", {})).get("ros__parameters", {})
        except (yaml.YAMLError, AttributeError) as err:  # AttributeError: not the mapping a ROS parameter file is
            raise DataError(
                f"{file}: not a ROS 2 parameter file ({NODE_NAME}: ros__parameters: NAME: VALUE): {err}"
            ) from err

        def flatten(prefix: str, tree: dict[str, Any]) -> None:
            for key, value in tree.items():
                name = f"{prefix}{key}"
                if isinstance(value, dict):
                    flatten(name + ".", value)
                else:
                    values[name] = value

        flatten("", section)
    elif path is not None:
        raise DataError(f"{path}: no such parameter file")
    values.update(overrides or {})
    return NodeSettings.from_values(values, warn)


def parse_overrides(assignments: list[str]) -> dict[str, object]:
    """``NAME:=VALUE`` strings -> {name: value}, values parsed as YAML (as ``ros2 run -p`` does)."""
    overrides = {}
    for assignment in assignments:
        name, sep, value = assignment.partition(":=")
        if not sep or not name:
            raise DataError(f"parameter override {assignment!r} is not NAME:=VALUE")
        overrides[name] = yaml.safe_load(value)
    return overrides


def resolve_model(model: str | None) -> Path:
    """The model file as the node finds it: ``--model``, else the shipped model."""
    setting = "--model" if model else "the shipped model"
    try:
        return resolve_model_path(model or SHIPPED_MODEL, setting, "pass --model FILE.onnx")
    except StartupError as err:
        raise ModelError(str(err)) from err


class OfflineLabeller:
    """The node's per-scan path (:class:`ScanLabeller` + the labelled layout) on bag messages."""

    def __init__(self, model: Path, settings: NodeSettings):
        self.labeller = ScanLabeller(settings.with_model(str(model)), logging.getLogger("fmvnet.replay"))
        self.pipeline = self.labeller.pipeline
        self.engine = self.labeller.engine

    def label(self, msg: Any) -> tuple[Any, dict[str, float]]:
        """A deserialised (rosbags) PointCloud2 -> (labelled PointCloud2 message, stage timings in ms)."""
        start = time.perf_counter()
        result = self.labeller.label(bags.message_buffer(msg))
        labelled = time.perf_counter()
        out = bags.point_cloud2(msg.header, self.labeller.labelled_cloud(result))
        return out, scan_timings(result.timings_ms, start, labelled, time.perf_counter())


@dataclass
class ReplaySummary:
    mode: str
    published: int
    received: int
    rejected: dict[str, int] = field(default_factory=dict)
    latency_ms: list[float] = field(default_factory=list)
    stage_ms: dict[str, list[float]] = field(default_factory=dict)
    out: str = ""
    node_log: str = ""

    @property
    def dropped(self) -> int:
        return self.published - self.received

    def as_dict(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "published": self.published,
            "received": self.received,
            "dropped": self.dropped,
            "rejected": self.rejected,
            "latency_ms": stats(self.latency_ms),
            "stage_ms": {stage: stats(v) for stage, v in self.stage_ms.items()},
            "out": self.out,
            "node_log": self.node_log,
        }


def input_topic(bag: Path, topic: str | None) -> str:
    """``--topic``, else the bag's only cloud topic other than the node's labelled output."""
    return bags.resolve_cloud_topic(bag, topic, exclude=(OUTPUT_TOPIC,))


def replay_offline(bag: Path, out: Path, model: Path, settings: NodeSettings, topic: str | None = None, storage: str = "mcap") -> ReplaySummary:
    """Label every cloud of ``bag``'s input topic as the node would and write ``out``: the bag's
    messages plus the labelled clouds. ``out`` is opened before the model is loaded, so an
    output path that cannot be written fails at once, and an interrupted replay leaves nothing
    (:func:`fmvnet_core.data.bags.open_bag_writer`)."""
    topic = input_topic(bag, topic)
    messages = bags.read_raw_messages(bag)
    clouds = [m for m in messages if m.topic == topic]
    summary = ReplaySummary(mode="offline", published=len(clouds), received=0, out=str(out))

    def with_labels() -> Iterator[bags.RawMessage]:
        labeller = OfflineLabeller(model, settings)
        progress = Progress(len(clouds), f"replay {bag.name}")
        labelled: list[bags.RawMessage] = []
        for message in clouds:
            msg = bags.deserialize(message.data, message.msgtype)
            try:
                out_msg, timings = labeller.label(msg)
            except ScanRejected as err:
                summary.rejected[err.kind] = summary.rejected.get(err.kind, 0) + 1
                print(f"skipped cloud at {message.log_time_ns} ns: [{err.kind}] {err}", file=sys.stderr)
            else:
                data = bags.typestore().serialize_cdr(out_msg, bags.CLOUD_TYPE)
                labelled.append(bags.RawMessage(OUTPUT_TOPIC, bags.CLOUD_TYPE, message.log_time_ns, bytes(data)))
                summary.received += 1
                for stage, value in timings.items():
                    summary.stage_ms.setdefault(stage, []).append(value)
            progress.update(summary.received + sum(summary.rejected.values()))
        yield from sorted(messages + labelled, key=lambda m: m.log_time_ns)

    bags.write_raw_bag(out, with_labels(), storage)
    return summary


def print_summary(summary: ReplaySummary, as_json: bool = False) -> None:
    data = summary.as_dict()
    if as_json:
        print(json.dumps(data, indent=2))
        return
    print(f"{summary.mode} replay: {summary.published} scans published, {summary.received} labelled, {summary.dropped} dropped"
          + (f" (rejected: {summary.rejected})" if summary.rejected else ""))
    rows = ([("end-to-end", data["latency_ms"])] if data["latency_ms"] else []) + [
        (stage, values) for stage, values in data["stage_ms"].items()
    ]
    if rows:
        print(f"{'latency ms':<14}{'n':>5}{'min':>10}{'median':>10}{'p90':>10}{'max':>10}")
        for name, s in rows:
            print(f"{name:<14}{s['n']:>5}{s['min']:>10.1f}{s['median']:>10.1f}{s['p90']:>10.1f}{s['max']:>10.1f}")
    print(f"labelled bag: {summary.out}")
    if summary.node_log:
        print(f"node log: {summary.node_log}")
