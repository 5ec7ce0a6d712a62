"""The parts both executables are built of: ``fmvnet_node`` (a plain rclpy node, brought up in its
constructor) and ``fmvnet_lifecycle_node`` (a managed one, brought up by lifecycle transitions).

- :class:`~fmvnet_ros.node_parameters.NodeParameters`: the parameters declared on the node, all
  validated at once, and every live change checked by the running :class:`Segmentation`;
- :class:`Segmentation`: one bring-up of the per-scan work on a node: the model
  (:class:`ScanLabeller`, warmed up), the outputs (:class:`~fmvnet_ros.node_outputs.NodeOutputs`),
  the health counters and the worker thread. :meth:`Segmentation.start` subscribes to the input,
  :meth:`Segmentation.pause` stops taking scans (the scan in hand is finished),
  :meth:`Segmentation.close` frees it all;
- :func:`diagnostic_status`: the node's ``/diagnostics`` status, in whatever state it is, which
  :func:`publish_diagnostics` publishes on a timer;
- :func:`run`: an executable's main loop, signals and exit codes, for either node.

Real-time behaviour: the subscription callback only keeps the newest message (a scan still
waiting when a newer one arrives is dropped and counted); one worker thread processes the
newest scan, so no backlog can build up. Nothing is computed while no output has subscribers.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

import numpy as np
import rclpy
import rclpy.logging
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy._rclpy_pybind11 import RCLError  # type: ignore[import-not-found]  # public nowhere else
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import try_shutdown
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from fmvnet_core.runtime import health, topics
from fmvnet_core.runtime.labeller import ScanLabeller, StartupError
from fmvnet_core.runtime.model_choice import open_labeller
from fmvnet_core.runtime.parameters import NODE_NAME, InputQos, NodeSettings, OutputQos, class_ids
from fmvnet_core.runtime.scan_input import ScanRejected
from fmvnet_core.scan.cdr import CdrError, header_stamp_ns
from fmvnet_core.scan.pointcloud import CloudBuffer
from fmvnet_core.scan.stamps import stamp_ns
from fmvnet_core.support.allocator import retain_freed_memory
from fmvnet_core.support.timing import scan_timings
from fmvnet_ros.messages import RawCloud, cloud_message, parse_cloud
from fmvnet_ros.node_outputs import NodeOutputs, output_filter

_LEVELS = {health.OK: DiagnosticStatus.OK, health.WARN: DiagnosticStatus.WARN, health.ERROR: DiagnosticStatus.ERROR}
#: How long :meth:`Segmentation.pause` waits for the scan in hand to be published.
SCAN_IN_HAND_TIMEOUT_S = 30.0


def qos(settings: InputQos | OutputQos) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=settings.depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if settings.reliability == "best_effort" else ReliabilityPolicy.RELIABLE,
    )


# --- the per-scan work ----------------------------------------------------------------------------

def _label_and_build_message(labeller: ScanLabeller, cloud: CloudBuffer) -> PointCloud2:
    """What one scan costs the node, for ``model_path: auto``'s timing: label it, write the
    labelled cloud and build its message (publishing aside)."""
    return cloud_message(Header(), labeller.labelled_cloud(labeller.label(cloud)))


class Segmentation:
    """One bring-up of the segmentation on ``node``: model, outputs, health counters, worker.

    ``managed``: the outputs are lifecycle publishers (``node`` is a ``LifecycleNode``), which
    publish only while the node is active. Built subscribed to nothing: :meth:`start` subscribes.
    """

    def __init__(self, node: Node, settings: NodeSettings, managed: bool = False) -> None:
        log = node.get_logger()
        self._node = node
        self.settings = settings
        self.labeller, self.model_choice = open_labeller(settings, log, _label_and_build_message)
        filtering = output_filter(settings, self.labeller.class_names)  # StartupError: a class the model lacks
        self._outputs = NodeOutputs(node, settings, self.labeller, filtering, qos(settings.output_qos), managed)
        self.health = health.HealthMonitor(settings.diagnostics.max_processing_ms, settings.diagnostics.max_drop_ratio,
                                           self.labeller.sensor.scan_period_s)
        self._log_jump = health.JumpLog(log.warning)
        self._logged_kinds: set[str] = set()
        self._twist: tuple[np.ndarray, np.ndarray] | None = None
        self._odometry = self._subscribe_odometry(settings)
        self._lock = threading.Condition()
        self._pending: bytes | None = None
        self._busy = False  # the worker has a scan in hand
        self._running = True
        self._subscription: Any = None
        self._worker = threading.Thread(target=self._work, name="fmvnet_worker", daemon=True)
        self._worker.start()

    def _subscribe_odometry(self, settings: NodeSettings) -> Any:
        """The subscription to ``skew.odometry_topic``, None when skewing is off."""
        skew = settings.skew
        if not skew.odometry_topic:
            return None
        subscription = self._node.create_subscription(Odometry, skew.odometry_topic, self._on_odometry, 10)
        self._node.get_logger().info(
            f"skewing deskewed input back with the twist of {skew.odometry_topic} "
            f"(per-point time: field '{skew.time_field}' x {skew.time_scale:g} s, "
            f"else azimuth over a {self.labeller.sensor.scan_period_s:g} s sweep)"
        )
        return subscription

    # --- life cycle -----------------------------------------------------------------------------

    def start(self) -> None:
        """Subscribe to the input: scans are taken from now on."""
        if self._subscription is not None:
            return
        settings = self.settings
        self._subscription = self._node.create_subscription(
            PointCloud2, topics.INPUT, self._on_cloud, qos(settings.input_qos), raw=True,
            # Scans DDS dropped before the callback (e.g. a best-effort cloud lost in fragments):
            # counted as lost in transit, beside the stamp gaps the health monitor sees.
            event_callbacks=SubscriptionEventCallbacks(message_lost=self._on_message_lost),
        )
        self._node.get_logger().info(
            f"listening on {self._subscription.topic_name} (QoS {settings.input_qos.reliability}, "
            f"depth {settings.input_qos.depth}); publishing {self._outputs.labels.topic_name} "
            f"(QoS {settings.output_qos.reliability})"
        )

    def pause(self) -> None:
        """Stop taking scans: unsubscribe, drop the scan waiting (counted as dropped) and wait
        until the scan in hand is published. The model stays loaded."""
        if self._subscription is not None:
            self._node.destroy_subscription(self._subscription)
            self._subscription = None
        deadline = time.monotonic() + SCAN_IN_HAND_TIMEOUT_S
        with self._lock:
            if self._pending is not None:
                self._pending = None
                self.health.dropped()
            while self._busy and time.monotonic() < deadline:
                self._lock.wait(0.1)

    def close(self) -> None:
        """:meth:`pause`, stop the worker and destroy this bring-up's publishers and
        subscriptions; the model goes with this object."""
        self.pause()
        with self._lock:
            self._running = False
            self._lock.notify()
        self._worker.join(timeout=SCAN_IN_HAND_TIMEOUT_S)
        if self._odometry is not None:
            self._node.destroy_subscription(self._odometry)
            self._odometry = None
        self._outputs.close()

    @property
    def listening(self) -> bool:
        return self._subscription is not None

    # --- live parameters ------------------------------------------------------------------------

    def check(self, settings: NodeSettings) -> None:
        """Raise :class:`ParameterValueError` if this bring-up cannot take ``settings`` (a
        filtered class the model does not have)."""
        class_ids(settings.filtered.classes, self.labeller.class_names)

    def retune(self, settings: NodeSettings) -> None:
        """Take the live parameters of ``settings`` from the next scan (and report) on."""
        self._outputs.filtering = output_filter(settings, self.labeller.class_names)
        self.labeller.retune(settings)
        self.health.set_thresholds(settings.diagnostics.max_processing_ms, settings.diagnostics.max_drop_ratio)
        self.settings = settings

    # --- callbacks --------------------------------------------------------------------------

    def _on_odometry(self, msg: Odometry) -> None:
        twist = msg.twist.twist
        self._twist = (
            np.array([twist.angular.x, twist.angular.y, twist.angular.z]),
            np.array([twist.linear.x, twist.linear.y, twist.linear.z]),
        )

    def _on_message_lost(self, info: Any) -> None:
        """rclpy's message-lost event; ``info`` is a QoSMessageLostInfo (its stub lacks the fields)."""
        self.health.lost_in_transit(int(info.total_count_change))

    def _on_cloud(self, raw: bytes) -> None:
        """Keep the newest serialized scan; the worker parses it (a view of these bytes, no copy)."""
        # The node's clock (the simulated one under use_sim_time: 0 until /clock ticks, unknown).
        arrival = self._node.get_clock().now().nanoseconds or None
        try:
            jump = self.health.received(header_stamp_ns(raw), arrival)
        except CdrError:  # the worker rejects it as kind cdr
            jump = self.health.received(None)
        if jump is not None:
            self._log_jump(jump)
        if not self._outputs.subscribed:
            self.health.idle()
            return
        with self._lock:
            if self._pending is not None:
                self.health.dropped()
            self._pending = raw
            self._lock.notify()

    def _work(self) -> None:
        while True:
            with self._lock:
                self._busy = False
                self._lock.notify_all()
                while self._running and self._pending is None:
                    self._lock.wait(0.2)
                if not self._running:
                    return
                raw, self._pending = self._pending, None
                self._busy = True
            assert raw is not None  # the wait above ends with a pending scan
            start = time.perf_counter()
            try:
                cloud = parse_cloud(raw)
            except CdrError as err:
                self._reject(None, "cdr", str(err))
                continue
            try:
                self._process(cloud, start, time.perf_counter())
            except ScanRejected as err:
                self._reject(cloud.header, err.kind, str(err))
            except Exception:  # keep serving the next scan; the first failure is shown in full
                self._reject(cloud.header, "processing_error", traceback.format_exc())

    def _reject(self, header: Header | None, kind: str, reason: str) -> None:
        self.health.rejected(kind)
        if kind not in self._logged_kinds:
            self._logged_kinds.add(kind)
            scan = "scan" if header is None else (
                f"scan (stamp {stamp_ns(header) * 1e-9:.6f}, frame '{header.frame_id}')")
            self._node.get_logger().error(
                f"skipped {scan}: [{kind}] {reason} "
                f"-- later scans with this problem are only counted in /diagnostics"
            )

    def _process(self, cloud: RawCloud, start: float, parsed: float) -> None:
        result = self.labeller.label(cloud.buffer, self._twist)
        labelled = time.perf_counter()
        self._outputs.publish(cloud, result)
        timings = scan_timings(result.timings_ms, start, labelled, time.perf_counter(), parsed)
        latency_ms = (self._node.get_clock().now().nanoseconds - stamp_ns(cloud.header)) * 1e-6
        self.health.processed(timings["total"], latency_ms)
        self._outputs.publish_timings(timings, latency_ms)


# --- /diagnostics ---------------------------------------------------------------------------------

#: The ``/diagnostics`` key of a managed node's lifecycle state.
STATE_KEY = "lifecycle state"


def diagnostic_status(node: Node, segmentation: Segmentation | None, state: str | None = None,
                      problem: str | None = None) -> DiagnosticArray:
    """The node's status: the health report of ``segmentation`` (None: no model loaded) and, for a
    managed node, its lifecycle ``state``; ``problem`` (why configure failed) makes it an error."""
    values: list[KeyValue] = []
    if state is not None:
        values.append(KeyValue(key=STATE_KEY, value=state))
    if segmentation is not None:
        report = segmentation.health.report()
        level, message = _LEVELS[report.level], report.message
        if state is not None and state != "active":
            level, message = DiagnosticStatus.OK, f"{state}: model loaded, not taking scans"
        values += [KeyValue(key=k, value=v) for k, v in report.values.items()]
        engine = segmentation.labeller.engine
        values += [KeyValue(key="model", value=str(segmentation.labeller.model_path)),
                   KeyValue(key="execution provider", value=engine.provider),
                   KeyValue(key="inference precision", value=engine.precision),
                   KeyValue(key="runtimes timed at start-up", value="; ".join(t.describe() for t in engine.timings))]
        if segmentation.model_choice is not None:
            values.append(KeyValue(key="model chosen at start-up (model_path auto)",
                                   value=segmentation.model_choice.summary()))
        hardware_id = segmentation.labeller.model_path.name
    else:
        level, message = DiagnosticStatus.OK, f"{state}: no model loaded"
        hardware_id = str(node.get_parameter("model_path").value).rsplit("/", 1)[-1]
    if problem is not None:
        level, message = DiagnosticStatus.ERROR, f"{message}; {problem}"
    status = DiagnosticStatus(level=level, name=f"{node.get_name()}: segmentation", message=message,
                              hardware_id=hardware_id, values=values)
    diagnostics = DiagnosticArray(status=[status])
    diagnostics.header.stamp = node.get_clock().now().to_msg()
    return diagnostics


def publish_diagnostics(node: Node, period_s: float, status: Callable[[], DiagnosticArray]) -> None:
    """Publish ``status()`` on ``/diagnostics`` every ``period_s`` seconds, from a plain publisher
    (a managed node reports in every state, unconfigured included)."""
    publisher = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
    node.create_timer(period_s, lambda: publisher.publish(status()))


# --- the executables ------------------------------------------------------------------------------

def run(make_node: Callable[[], Node], executable: str, args: list[str] | None = None) -> int:
    """Main loop of ``executable``: 0 after SIGINT/SIGTERM (the scan in hand is finished and
    published first) or once the node is ``finished``, 1 when it cannot start (the reason in the
    ROS log), 2 for ROS arguments rcl cannot parse."""
    try:
        # Our own handlers, not rclpy's: rclpy's shut the context down at once, so a scan being
        # published at that moment failed with "publisher's context is invalid".
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as err:
        print(f"{executable}: invalid ROS arguments: {err}. Parameters are -p NAME:=VALUE "
              "(an empty string is -p 'NAME:=\"\"')", file=sys.stderr, flush=True)
        return 2
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    node: Any = None
    # Before the model's warm-up, so that its scan-sized blocks stay in the heap for real scans.
    allocator = retain_freed_memory()
    try:
        node = make_node()
        node.get_logger().info(allocator)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set() and not node.finished:
            executor.spin_once(timeout_sec=0.1)
        if node.finished:  # the reply to the last transition and its event go out first
            for _ in range(3):
                executor.spin_once(timeout_sec=0.05)
    except StartupError as err:
        rclpy.logging.get_logger(NODE_NAME).fatal(f"cannot start: {err}")
        return 1
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        try_shutdown()
    return 0
