"""``fmvnet replay``: run a bag's clouds through the segmentation, offline or live through the node.

Offline (default): every cloud of the bag goes through the node's own per-scan path
(:func:`fmvnet_ros.scan_io.read_scan`, :class:`fmvnet_core.pipeline.Pipeline` and
:class:`fmvnet_core.engine.InferenceEngine` configured from the model metadata,
:func:`fmvnet_ros.scan_io.write_labelled`) without any ROS graph.

``--live``: starts ``fmvnet_node`` as its own process (the installed executable beside
``sys.executable``, ``config/fmvnet_node.yaml`` plus reliable QoS overrides), publishes the
bag's clouds with rclpy at the recorded rate (``--rate`` scales it; ``--lockstep`` sends each
scan once the previous result came back, so a slow CPU drops nothing), records what the
node publishes and reports received / dropped scans and the end-to-end latency (receive time
minus publish time of each scan, matched by header stamp).

Both write ``--out``: a bag with every message of the input bag plus the labelled clouds on
``/fmvnet_node/output/labels`` (the node's ``~/output/labels`` layout: input fields, then
``rgb``, ``confidence``, ``label`` = train id). A labelled cloud is logged at its input's log
time, so the bag keeps the recording's clock and order (live latencies are in the summary).

Exit status: 0 when every cloud came back labelled, 3 when some were dropped or skipped
(the labelled bag is still written), 1 on bad input or when the node cannot start.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np
import yaml

from fmvnet_core import bags
from fmvnet_core.config import config_dir
from fmvnet_core.engine import ModelError
from fmvnet_core.progress import Progress
from fmvnet_core.readers import DataError
from fmvnet_ros.parameters import PARAMETERS, SHIPPED_MODEL
from fmvnet_ros.labeller import NODE_NAME, ScanLabeller, StartupError, resolve_model_path
from fmvnet_ros.scan_io import ScanRejected, write_labelled

INPUT_TOPIC = f"/{NODE_NAME}/input/points"
OUTPUT_TOPIC = f"/{NODE_NAME}/output/labels"
STAGE_TOPIC = f"/{NODE_NAME}/debug/processing_time/"
NODE_PARAMS_FILE = "fmvnet_node.yaml"
#: The node must come up (load the model, warm up, match topics) within this many seconds.
STARTUP_TIMEOUT_S = 120.0
#: After the last labelled cloud, how long to wait for the node's last per-stage timings.
STAGE_WAIT_S = 3.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="input bag with sensor_msgs/PointCloud2 clouds")
    parser.add_argument("--out", type=Path, help="labelled bag to write (default: BAG_labelled)")
    parser.add_argument("--model", help=f"ONNX model from `fmvnet export` (default: the shipped {SHIPPED_MODEL})")
    parser.add_argument("--topic", help="cloud topic of the bag (default: its only PointCloud2 topic)")
    parser.add_argument("--live", action="store_true", help="replay through a running fmvnet_node process")
    parser.add_argument("--rate", type=float, default=1.0, help="--live: playback speed factor (default 1 = recorded rate)")
    parser.add_argument("--lockstep", action="store_true", help="--live: publish each scan once the previous result arrived")
    parser.add_argument("--params-file", type=Path, help=f"node parameter file (default config/{NODE_PARAMS_FILE})")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                        help="node parameter override (both modes), e.g. -p max_points:=200000; repeatable")
    parser.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID for --live (default: $ROS_DOMAIN_ID or 0)")
    parser.add_argument("--timeout", type=float, default=30.0, help="--live: seconds to wait for a result before counting it lost")
    parser.add_argument("--storage", choices=bags.STORAGES, default="mcap", help="storage of the output bag")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


# --- the node's parameters, shared by both modes ---------------------------------------------


def params_file(path: Path | None = None) -> Path:
    return path if path is not None else config_dir() / NODE_PARAMS_FILE


def node_parameters(path: Path | None = None, overrides: dict | None = None) -> dict[str, object]:
    """The node's parameter values: its defaults, then the parameter file, then ``overrides``."""
    values = {spec.name: spec.default for spec in PARAMETERS}
    file = params_file(path)
    if file.is_file():
        data = yaml.safe_load(file.read_text()) or {}
        section = data.get(NODE_NAME, data.get("/**", {})).get("ros__parameters", {})

        def flatten(prefix: str, tree: dict) -> None:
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
    return values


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


# --- offline ---------------------------------------------------------------------------------


class OfflineLabeller:
    """The node's per-scan path (:class:`ScanLabeller` + the labelled layout) on bag messages."""

    def __init__(self, model: Path, values: dict[str, object]):
        self.labeller = ScanLabeller({**values, "model_path": str(model)}, logging.getLogger("fmvnet.replay"))
        self.pipeline = self.labeller.pipeline
        self.engine = self.labeller.engine

    def label(self, msg) -> tuple[object, dict[str, float]]:
        """A deserialised PointCloud2 -> (labelled PointCloud2 message, stage timings in ms)."""
        start = time.perf_counter()
        result = self.labeller.label(
            msg.data, bags.message_fields(msg), msg.width, msg.height, msg.point_step, msg.row_step, msg.is_bigendian
        )
        assigned = time.perf_counter()
        layout, buffer = write_labelled(result.scan, result.labels, result.confidence, self.labeller.packed_colors)
        out = bags.point_cloud2(msg.header, layout.fields, layout.point_step, buffer, msg.width, msg.height,
                                msg.is_dense)
        done = time.perf_counter()
        timings = dict(result.timings_ms)
        timings["publish"] = (done - assigned) * 1e3
        timings["total"] = (done - start) * 1e3
        return out, timings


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

    def as_dict(self) -> dict:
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


def input_topic(bag: Path, topic: str | None) -> str:
    """``--topic``, else the bag's only cloud topic other than the node's labelled output."""
    return bags.resolve_cloud_topic(bag, topic, exclude=(OUTPUT_TOPIC,))


def replay_offline(bag: Path, out: Path, model: Path, values: dict, topic: str | None = None, storage: str = "mcap") -> ReplaySummary:
    topic = input_topic(bag, topic)
    labeller = OfflineLabeller(model, values)
    messages = bags.read_raw_messages(bag)
    clouds = [m for m in messages if m.topic == topic]
    summary = ReplaySummary(mode="offline", published=len(clouds), received=0, out=str(out))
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
    bags.write_raw_bag(out, sorted(messages + labelled, key=lambda m: m.log_time_ns), storage)
    return summary


# --- live --------------------------------------------------------------------------------------


def node_executable() -> Path:
    exe = Path(sys.executable).parent / "fmvnet_node"
    if not exe.is_file():
        raise FileNotFoundError(f"{exe}: the fmvnet_node executable is not installed beside {sys.executable} (pip install -e .)")
    return exe


def node_command(model: Path, params: Path | None, overrides: dict[str, object] | None = None) -> list[str]:
    """The node's command line: parameter file, model, reliable QoS both ways (replay must not lose scans)."""
    command = [str(node_executable()), "--ros-args"]
    file = params_file(params)
    if file.is_file():
        command += ["--params-file", str(file)]
    for assignment in (
        f"model_path:={model}",
        "qos.input.reliability:=reliable",
        "qos.output.reliability:=reliable",
        "qos.output.depth:=10",
        *(f"{name}:={json.dumps(value)}" for name, value in (overrides or {}).items()),
    ):
        command += ["-p", assignment]
    return command


class _Recorder:
    """rclpy side of a live replay: publishes raw clouds, records raw outputs (or, without
    ``keep_outputs``, only when each arrived) and stage timings."""

    def __init__(self, node, reliable_qos, keep_outputs: bool = True):
        from sensor_msgs.msg import PointCloud2
        from std_msgs.msg import Float64

        self.node = node
        self.keep_outputs = keep_outputs
        self.lock = threading.Condition()
        self.outputs: dict[int, tuple[float, bytes]] = {}  # header stamp -> (receive time, raw)
        self.stages: dict[str, list[float]] = {}
        self.publisher = node.create_publisher(PointCloud2, INPUT_TOPIC, reliable_qos)
        self.subscription = node.create_subscription(PointCloud2, OUTPUT_TOPIC, self._on_output, reliable_qos, raw=True)
        self.float_type = Float64
        from fmvnet_ros.node import STAGES

        self.stage_names = STAGES
        for stage in STAGES:
            node.create_subscription(Float64, STAGE_TOPIC + f"{stage}_ms", self._stage_callback(stage), 50)

    def _on_output(self, raw: bytes) -> None:
        now = time.perf_counter()
        with self.lock:
            self.outputs[bags.header_stamp_ns(raw)] = (now, bytes(raw) if self.keep_outputs else b"")
            self.lock.notify_all()

    def _stage_callback(self, stage: str):
        def record(msg) -> None:
            with self.lock:
                self.stages.setdefault(stage, []).append(float(msg.data))
                self.lock.notify_all()

        return record

    def ready(self) -> bool:
        return self.publisher.get_subscription_count() > 0 and self.subscription.get_publisher_count() > 0

    def wait_for_stages(self, timeout: float) -> None:
        """Wait until every stage topic has one figure per labelled cloud received (or timeout)."""
        deadline = time.perf_counter() + timeout
        with self.lock:
            while any(len(self.stages.get(s, ())) < len(self.outputs) for s in self.stage_names):
                left = deadline - time.perf_counter()
                if left <= 0:
                    return
                self.lock.wait(min(left, 0.05))

    def wait_for(self, stamp: int, timeout: float) -> bool:
        deadline = time.perf_counter() + timeout
        with self.lock:
            while stamp not in self.outputs:
                left = deadline - time.perf_counter()
                if left <= 0:
                    return False
                self.lock.wait(left)
        return True


@contextmanager
def live_node(
    model: Path,
    params: Path | None,
    overrides: dict[str, object] | None,
    domain: int,
    node_log: Path,
    peer_name: str = "fmvnet_replay",
    keep_outputs: bool = True,
) -> Iterator[tuple[_Recorder, subprocess.Popen]]:
    """``fmvnet_node`` (:func:`node_command`) in its own process on ROS domain ``domain``,
    writing to ``node_log``, and an rclpy peer node ``peer_name`` with a :class:`_Recorder`
    spun in a thread (``keep_outputs``: whether it keeps the labelled clouds). Yields (recorder, process) once the node's input and output topics are
    matched (a RuntimeError if the node exits or takes over :data:`STARTUP_TIMEOUT_S`); stops
    the node (SIGINT) and the peer on the way out."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    command = node_command(model, params, overrides)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
    node = rclpy.create_node(peer_name, context=context)
    recorder = _Recorder(node, qos, keep_outputs)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    process = None
    try:
        with node_log.open("w") as log_file:
            process = subprocess.Popen(command, env=env, stdout=log_file, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not recorder.ready():
            if process.poll() is not None:
                raise RuntimeError(f"fmvnet_node exited with code {process.returncode} at start-up:\n{node_log.read_text()[-3000:]}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"fmvnet_node did not come up within {STARTUP_TIMEOUT_S:.0f} s (log: {node_log})")
            time.sleep(0.05)
        yield recorder, process
    finally:
        if process is not None and process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        spinner.join(timeout=5)


def replay_live(
    bag: Path,
    out: Path,
    model: Path,
    topic: str | None = None,
    rate: float = 1.0,
    lockstep: bool = False,
    params: Path | None = None,
    domain_id: int | None = None,
    timeout: float = 30.0,
    storage: str = "mcap",
    log_dir: Path | None = None,
    overrides: dict[str, object] | None = None,
) -> ReplaySummary:
    if rate <= 0:
        raise ValueError(f"--rate must be > 0, got {rate}")
    topic = input_topic(bag, topic)
    messages = bags.read_raw_messages(bag)
    clouds = [m for m in messages if m.topic == topic]
    domain = domain_id if domain_id is not None else int(os.environ.get("ROS_DOMAIN_ID", "0"))
    log_dir = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp(prefix="fmvnet-replay-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    node_log = log_dir / "fmvnet_node.log"
    summary = ReplaySummary(mode="live", published=0, received=0, out=str(out), node_log=str(node_log))

    published_at: dict[int, float] = {}
    with live_node(model, params, overrides, domain, node_log) as (recorder, process):
        progress = Progress(len(clouds), f"replay --live {bag.name}")
        start_wall = time.perf_counter()
        first_log = clouds[0].log_time_ns if clouds else 0
        for index, message in enumerate(clouds):
            if not lockstep:
                due = start_wall + (message.log_time_ns - first_log) * 1e-9 / rate
                time.sleep(max(0.0, due - time.perf_counter()))
            stamp = bags.header_stamp_ns(message.data)
            published_at[stamp] = time.perf_counter()
            recorder.publisher.publish(message.data)
            summary.published += 1
            if lockstep and not recorder.wait_for(stamp, timeout) and process.poll() is not None:
                raise RuntimeError(f"fmvnet_node exited with code {process.returncode} during the replay:\n"
                                   f"{node_log.read_text()[-3000:]}")
            with recorder.lock:
                progress.update(len(recorder.outputs))
        if clouds:  # the last results may still be on their way
            last = bags.header_stamp_ns(clouds[-1].data)
            recorder.wait_for(last, timeout)
        recorder.wait_for_stages(STAGE_WAIT_S)  # the node publishes its timings after the labels
        with recorder.lock:
            outputs = dict(recorder.outputs)
            summary.stage_ms = {k: list(v) for k, v in recorder.stages.items()}

    log_times = {bags.header_stamp_ns(m.data): m.log_time_ns for m in clouds}
    labelled = []
    for stamp, (received, raw) in sorted(outputs.items()):
        if stamp not in published_at:
            continue
        latency = received - published_at[stamp]
        summary.latency_ms.append(latency * 1e3)
        labelled.append(bags.RawMessage(OUTPUT_TOPIC, bags.CLOUD_TYPE, log_times[stamp], raw))
    summary.received = len(labelled)
    bags.write_raw_bag(out, sorted(messages + labelled, key=lambda m: m.log_time_ns), storage)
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


def run(args: argparse.Namespace) -> int:
    out = args.out if args.out is not None else args.bag.with_name(args.bag.name + "_labelled")
    try:
        model = resolve_model(args.model)
        overrides = parse_overrides(args.param)
        if args.live:
            summary = replay_live(args.bag, out, model, args.topic, args.rate, args.lockstep, args.params_file,
                                  args.domain_id, args.timeout, args.storage, overrides=overrides)
        else:
            values = node_parameters(args.params_file, overrides)
            summary = replay_offline(args.bag, out, model, values, args.topic, args.storage)
    except (ModelError, DataError, bags.BagError, RuntimeError, FileNotFoundError) as err:
        print(f"fmvnet replay: {err}", file=sys.stderr)
        return 1
    print_summary(summary, args.json)
    return 0 if summary.received == summary.published else 3
