"""``fmvnet_node`` as its own process, fed and recorded by an rclpy peer (``fmvnet replay --live``,
``fmvnet demo``, the live-node benchmarks of :mod:`fmvnet_ros.benchmarks`).

:func:`live_node` starts the node (the installed executable beside ``sys.executable``,
``config/fmvnet_node.yaml`` plus reliable QoS overrides) and a :class:`Recorder` that publishes
raw clouds and records what the node publishes; :func:`replay_live` publishes a bag's clouds
(:class:`~fmvnet_core.runtime.pacing.PacedSender`) at the recorded rate (``rate`` scales it;
``lockstep`` sends each scan once the previous result came back, so a slow CPU drops nothing)
and reports received / dropped scans and the end-to-end latency (receive time minus publish time of each scan, matched by header stamp).
rclpy is imported only when a node is started.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fmvnet_core.data import bags
from fmvnet_core.errors import DataError, FmvnetError
from fmvnet_core.runtime import health
from fmvnet_core.runtime.offline import ReplaySummary, input_topic, params_file
from fmvnet_core.runtime.pacing import PacedSender, as_recorded
from fmvnet_core.runtime.parameters import NODE_NAME
from fmvnet_core.runtime.topics import DIAGNOSTICS, INPUT_TOPIC, OUTPUT_TOPIC, qualified, stage_time
from fmvnet_core.scan.cdr import header_stamp_ns
from fmvnet_core.support.progress import Progress
from fmvnet_core.support.timing import SCAN_STAGES

#: The node must come up (load the model, warm up, match topics) within this many seconds.
STARTUP_TIMEOUT_S = 120.0
#: After the last labelled cloud, how long to wait for the node's last per-stage timings.
STAGE_WAIT_S = 3.0


class NodeProcessError(FmvnetError, RuntimeError):
    """``fmvnet_node`` is not installed, did not come up, or exited; the message says which."""


def node_executable() -> Path:
    exe = Path(sys.executable).parent / "fmvnet_node"
    if not exe.is_file():
        raise NodeProcessError(f"{exe}: the fmvnet_node executable is not installed beside {sys.executable} (pip install -e .)")
    return exe


def node_command(model: Path | str, params: Path | None, overrides: dict[str, object] | None = None) -> list[str]:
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


class Recorder:
    """rclpy side of a live replay: publishes raw clouds, records raw outputs (or, without
    ``keep_outputs``, only when each arrived) and stage timings."""

    def __init__(self, node: Any, reliable_qos: Any, keep_outputs: bool = True) -> None:  # rclpy Node, QoSProfile
        from sensor_msgs.msg import PointCloud2
        from std_msgs.msg import Float64

        self.node = node
        self.keep_outputs = keep_outputs
        self.lock = threading.Condition()
        self.outputs: dict[int, tuple[float, bytes]] = {}  # header stamp -> (receive time, raw)
        self.stages: dict[str, list[float]] = {}
        self.publisher: Any = node.create_publisher(PointCloud2, INPUT_TOPIC, reliable_qos)
        self.subscription: Any = node.create_subscription(PointCloud2, OUTPUT_TOPIC, self._on_output, reliable_qos, raw=True)

        for stage in SCAN_STAGES:
            node.create_subscription(Float64, qualified(stage_time(stage)), self._stage_callback(stage), 50)

    def _on_output(self, raw: bytes) -> None:
        now = time.perf_counter()
        with self.lock:
            self.outputs[header_stamp_ns(raw)] = (now, bytes(raw) if self.keep_outputs else b"")
            self.lock.notify_all()

    def _stage_callback(self, stage: str) -> Callable[[Any], None]:
        def record(msg: Any) -> None:  # std_msgs Float64
            with self.lock:
                self.stages.setdefault(stage, []).append(float(msg.data))
                self.lock.notify_all()

        return record

    def ready(self) -> bool:
        return bool(self.publisher.get_subscription_count() > 0 and self.subscription.get_publisher_count() > 0)

    def wait_for_stages(self, timeout: float) -> None:
        """Wait until every stage topic has one figure per labelled cloud received (or timeout)."""
        deadline = time.perf_counter() + timeout
        with self.lock:
            while any(len(self.stages.get(s, ())) < len(self.outputs) for s in SCAN_STAGES):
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


def record_diagnostics(recorder: Recorder, into: dict[str, str]) -> None:
    """Keep the latest values of the node's /diagnostics status in ``into`` (under ``recorder.lock``)."""
    from diagnostic_msgs.msg import DiagnosticArray

    def record(msg: Any) -> None:  # diagnostic_msgs DiagnosticArray
        for status in msg.status:
            if status.name.startswith(NODE_NAME):
                with recorder.lock:
                    into.update({kv.key: kv.value for kv in status.values})
                    recorder.lock.notify_all()

    recorder.node.create_subscription(DiagnosticArray, DIAGNOSTICS, record, 10)


def wait_for_totals(recorder: Recorder, diagnostics: dict[str, str], sent: int, timeout: float = 5.0) -> None:
    """Until the node's /diagnostics totals account for every scan sent, as received or lost in
    transit (or ``timeout``)."""
    deadline = time.perf_counter() + timeout
    keys = (health.total_key(health.RECEIVED), health.total_key(health.LOST))
    with recorder.lock:
        while sum(int(diagnostics.get(key, 0)) for key in keys) < sent and time.perf_counter() < deadline:
            recorder.lock.wait(0.1)


@contextmanager
def live_node(
    model: Path | str,
    params: Path | None,
    overrides: dict[str, object] | None,
    domain: int,
    node_log: Path,
    peer_name: str = "fmvnet_replay",
    keep_outputs: bool = True,
) -> Iterator[tuple[Recorder, subprocess.Popen[bytes]]]:
    """``fmvnet_node`` (:func:`node_command`) in its own process on ROS domain ``domain``,
    writing to ``node_log``, and an rclpy peer node ``peer_name`` with a :class:`Recorder`
    spun in a thread (``keep_outputs``: whether it keeps the labelled clouds). Yields (recorder, process) once the node's input and output topics are
    matched (a :class:`NodeProcessError` if the node exits or takes over :data:`STARTUP_TIMEOUT_S`); stops
    the node (SIGINT) and the peer on the way out."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.utilities import try_shutdown

    command = node_command(model, params, overrides)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0")
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
    node: Any = rclpy.create_node(peer_name, context=context)
    recorder = Recorder(node, qos, keep_outputs)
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
                raise NodeProcessError(f"fmvnet_node exited with code {process.returncode} at start-up:\n{node_log.read_text()[-3000:]}")
            if time.monotonic() > deadline:
                raise NodeProcessError(f"fmvnet_node did not come up within {STARTUP_TIMEOUT_S:.0f} s (log: {node_log})")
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
        try_shutdown(context=context)
        spinner.join(timeout=5)


@dataclass(frozen=True)
class LiveReplay:
    """What ``fmvnet replay --live`` replays and how: ``bag``'s clouds on ``topic`` (default: its
    only one) through the node with ``model`` into the bag ``out``, at ``rate`` times the recorded
    rate or, with ``lockstep``, each once the previous result came back (``timeout`` s at most);
    ``params`` / ``overrides``: the node's parameter file and overrides; ``domain_id``: the ROS
    domain (default ``$ROS_DOMAIN_ID``); ``log_dir``: where the node's log goes (default a
    temporary folder)."""

    bag: Path
    out: Path
    model: Path
    topic: str | None = None
    rate: float = 1.0
    lockstep: bool = False
    params: Path | None = None
    domain_id: int | None = None
    timeout: float = 30.0
    storage: str = "mcap"
    log_dir: Path | None = None
    overrides: dict[str, object] | None = None


def replay_live(replay: LiveReplay) -> ReplaySummary:
    """Replay the bag through the node (see :class:`LiveReplay`) and write the input and the
    labelled clouds back into ``replay.out``."""
    if replay.rate <= 0:
        raise DataError(f"--rate must be > 0, got {replay.rate}")
    topic = input_topic(replay.bag, replay.topic)
    messages = bags.read_raw_messages(replay.bag)
    clouds = [m for m in messages if m.topic == topic]
    domain = replay.domain_id if replay.domain_id is not None else int(os.environ.get("ROS_DOMAIN_ID", "0"))
    log_dir = Path(replay.log_dir) if replay.log_dir is not None else Path(tempfile.mkdtemp(prefix="fmvnet-replay-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    node_log = log_dir / "fmvnet_node.log"
    summary = ReplaySummary(mode="live", published=0, received=0, out=str(replay.out), node_log=str(node_log))

    with live_node(replay.model, replay.params, replay.overrides, domain, node_log) as (recorder, process):
        sender = _send_clouds(replay, clouds, recorder, process, node_log)
        summary.published = sender.sent
        with recorder.lock:
            outputs = dict(recorder.outputs)
            summary.stage_ms = {k: list(v) for k, v in recorder.stages.items()}

    labelled = _labelled_messages(clouds, outputs, sender.published_at, summary)
    bags.write_raw_bag(replay.out, sorted(messages + labelled, key=lambda m: m.log_time_ns), replay.storage)
    return summary


def _send_clouds(replay: LiveReplay, clouds: list[bags.RawMessage], recorder: Recorder,
                 process: subprocess.Popen[bytes], node_log: Path) -> PacedSender:
    """Publish ``clouds`` paced as ``replay`` says and wait for the last results and timings;
    returns the sender (what it sent, and when)."""
    progress = Progress(len(clouds), f"replay --live {replay.bag.name}")
    schedule = None if replay.lockstep else as_recorded([m.log_time_ns for m in clouds], replay.rate)
    sender = PacedSender(recorder.publisher.publish, schedule)
    for stamp in sender.send(len(clouds), lambda index: (header_stamp_ns(clouds[index].data), clouds[index].data)):
        if replay.lockstep and not recorder.wait_for(stamp, replay.timeout) and process.poll() is not None:
            raise NodeProcessError(f"fmvnet_node exited with code {process.returncode} during the replay:\n"
                                   f"{node_log.read_text()[-3000:]}")
        with recorder.lock:
            progress.update(len(recorder.outputs))
    if clouds:  # the last results may still be on their way
        recorder.wait_for(header_stamp_ns(clouds[-1].data), replay.timeout)
    recorder.wait_for_stages(STAGE_WAIT_S)  # the node publishes its timings after the labels
    return sender


def _labelled_messages(clouds: list[bags.RawMessage], outputs: dict[int, tuple[float, bytes]],
                       published_at: dict[int, float], summary: ReplaySummary) -> list[bags.RawMessage]:
    """The node's labelled clouds of the scans published, at their input's log time, in stamp
    order; their latencies and count go into ``summary``."""
    log_times = {header_stamp_ns(m.data): m.log_time_ns for m in clouds}
    labelled = []
    for stamp, (received, raw) in sorted(outputs.items()):
        if stamp not in published_at:
            continue
        latency = received - published_at[stamp]
        summary.latency_ms.append(latency * 1e3)
        labelled.append(bags.RawMessage(OUTPUT_TOPIC, bags.CLOUD_TYPE, log_times[stamp], raw))
    summary.received = len(labelled)
    return labelled
