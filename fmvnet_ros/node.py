"""``fmvnet_node``: real-time semantic segmentation of ``sensor_msgs/PointCloud2`` scans.

Per scan: numpy view of the message buffer -> (optional skew) -> SU++ range image from the
rings -> KNNI -> ONNX model (``fmvnet_core.inference.engine``) -> NLA -> labelled cloud, all through the
``fmvnet_core.projection.pipeline.Pipeline`` the model's metadata describes.

Real-time behaviour: the subscription callback only keeps the newest message (a scan still
waiting when a newer one arrives is dropped and counted); one worker thread processes the
newest scan, so no backlog can build up. Nothing is computed while no output has subscribers.

No torch anywhere here: the runtime path is numpy + onnxruntime.
"""

from __future__ import annotations

import array
import signal
import sys
import threading
import time
import traceback
from typing import Any

import numpy as np
import rclpy
import rclpy.logging
from rclpy._rclpy_pybind11 import RCLError  # type: ignore[import-not-found]  # public nowhere else
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Float64, Header

from fmvnet_core.support.allocator import retain_freed_memory
from fmvnet_core.scan.cdr import CdrError, header_stamp_ns
from fmvnet_core.scan.stamps import stamp_ns
from fmvnet_core.support.timing import SCAN_STAGES
from fmvnet_ros import health
from fmvnet_ros.labeller import ScanLabeller, StartupError
from fmvnet_ros.messages import RawCloud, cloud_message, parse_cloud
from fmvnet_ros.parameters import NODE_NAME, PARAMETERS, NodeSettings, ParameterSpec, ParameterValueError, QosSettings
from fmvnet_ros.scan_io import ScanRejected, filtered_mask, write_filtered, write_labelled

_LEVELS = {health.OK: DiagnosticStatus.OK, health.WARN: DiagnosticStatus.WARN, health.ERROR: DiagnosticStatus.ERROR}


def _descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=spec.description, read_only=True)
    if spec.choices is not None:
        descriptor.additional_constraints = "one of: " + ", ".join(spec.choices)
    if spec.range is not None and isinstance(spec.default, int) and not isinstance(spec.default, bool):
        descriptor.integer_range = [IntegerRange(from_value=int(spec.range[0]), to_value=int(spec.range[1]), step=1)]
    elif spec.range is not None:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=float(spec.range[0]), to_value=float(spec.range[1]), step=0.0)
        ]
    return descriptor


def _qos(settings: QosSettings) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=settings.depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if settings.reliability == "best_effort" else ReliabilityPolicy.RELIABLE,
    )


class FmvnetNode(Node):
    """The segmentation node; see the module docstring and config/fmvnet_node.yaml."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        log = self.get_logger()
        settings = self._settings()

        self._labeller = ScanLabeller(settings, log)
        self._filtered_ids = self._class_ids(settings.filtered.classes)
        box = settings.filtered.crop_box
        self._crop_box = None if box is None else np.asarray(box, dtype=np.float32)

        out_qos = _qos(settings.output_qos)
        self._labels_pub = self.create_publisher(PointCloud2, "~/output/labels", out_qos)
        self._filtered_pub = self.create_publisher(PointCloud2, "~/output/filtered", out_qos)
        self._range_pub = self.create_publisher(Image, "~/debug/range_image", out_qos)
        self._label_image_pub = self.create_publisher(Image, "~/debug/label_image", out_qos)
        self._outputs = (self._labels_pub, self._filtered_pub, self._range_pub, self._label_image_pub)
        self._timing_pubs = {}
        if settings.publish_timings:
            self._timing_pubs = {
                stage: self.create_publisher(Float64, f"~/debug/processing_time/{stage}_ms", 10) for stage in SCAN_STAGES
            }
            self._timing_pubs["latency"] = self.create_publisher(Float64, "~/debug/pipeline_latency_ms", 10)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._health = health.HealthMonitor(settings.diagnostics.max_processing_ms, settings.diagnostics.max_drop_ratio,
                                            self._labeller.sensor.scan_period_s)
        self._logged_kinds: set[str] = set()
        self._renamed_logged = False

        self._twist: tuple[np.ndarray, np.ndarray] | None = None
        skew = settings.skew
        if skew.odometry_topic:
            self.create_subscription(Odometry, skew.odometry_topic, self._on_odometry, 10)
            log.info(
                f"skewing deskewed input back with the twist of {skew.odometry_topic} "
                f"(per-point time: field '{skew.time_field}' x {skew.time_scale:g} s, "
                f"else azimuth over a {self._labeller.sensor.scan_period_s:g} s sweep)"
            )

        log.info(f"warmed up in {self._labeller.warm_up():.2f} s (compiled loops, first inference)")

        self._lock = threading.Condition()
        self._pending: bytes | None = None
        self._running = True
        self._subscription = self.create_subscription(
            PointCloud2, "~/input/points", self._on_cloud, _qos(settings.input_qos), raw=True,
            # Scans DDS dropped before the callback (e.g. a best-effort cloud lost in fragments):
            # counted as lost in transit, beside the stamp gaps the health monitor sees.
            event_callbacks=SubscriptionEventCallbacks(message_lost=self._on_message_lost),
        )
        self.create_timer(settings.diagnostics.period_s, self._publish_diagnostics)
        self._worker = threading.Thread(target=self._work, name="fmvnet_worker", daemon=True)
        self._worker.start()
        log.info(
            f"listening on {self._subscription.topic_name} (QoS {settings.input_qos.reliability}, "
            f"depth {settings.input_qos.depth}); publishing {self._labels_pub.topic_name} "
            f"(QoS {settings.output_qos.reliability})"
        )

    # --- start-up ---------------------------------------------------------------------------

    def _settings(self) -> NodeSettings:
        """Declare every parameter, then validate them all at once (undeclared overrides too)."""
        values: dict[str, Any] = {}
        for spec in PARAMETERS:
            try:
                values[spec.name] = self.declare_parameter(spec.name, spec.default, _descriptor(spec)).value
            except Exception as err:  # rclpy's InvalidParameterValue/TypeException name the value only
                raise StartupError(f"parameter {spec.name}: {err}") from err
        # rclpy has no public list of the overrides given (-p, --params-file) for this node.
        for name, parameter in self._parameter_overrides.items():
            if not self.has_parameter(name):
                values[name] = parameter.value
        try:
            return NodeSettings.from_values(values, self.get_logger().warning)
        except ParameterValueError as err:
            raise StartupError(str(err)) from err

    def _class_ids(self, names: tuple[str, ...]) -> np.ndarray:
        class_names = self._labeller.class_names
        unknown = [n for n in names if n and n not in class_names]
        if unknown:
            raise StartupError(
                f"parameter filtered_classes: unknown class(es) {', '.join(unknown)}; the model's classes are "
                + ", ".join(class_names)
            )
        return np.array([class_names.index(n) for n in names if n], dtype=np.int64)

    # --- callbacks --------------------------------------------------------------------------

    def _on_odometry(self, msg: Odometry) -> None:
        twist = msg.twist.twist
        self._twist = (
            np.array([twist.angular.x, twist.angular.y, twist.angular.z]),
            np.array([twist.linear.x, twist.linear.y, twist.linear.z]),
        )

    def _on_message_lost(self, info: Any) -> None:
        """rclpy's message-lost event; ``info`` is a QoSMessageLostInfo (its stub lacks the fields)."""
        self._health.lost_in_transit(int(info.total_count_change))

    def _on_cloud(self, raw: bytes) -> None:
        """Keep the newest serialized scan; the worker parses it (a view of these bytes, no copy)."""
        try:
            self._health.received(header_stamp_ns(raw))
        except CdrError:  # the worker rejects it as kind cdr
            self._health.received(None)
        if not any(pub.get_subscription_count() for pub in self._outputs):
            self._health.idle()
            return
        with self._lock:
            if self._pending is not None:
                self._health.dropped()
            self._pending = raw
            self._lock.notify()

    def _work(self) -> None:
        while True:
            with self._lock:
                while self._running and self._pending is None:
                    self._lock.wait(0.2)
                if not self._running:
                    return
                raw, self._pending = self._pending, None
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

    def stop(self) -> None:
        with self._lock:
            self._running = False
            self._lock.notify()
        self._worker.join(timeout=10.0)

    def _reject(self, header: Header | None, kind: str, reason: str) -> None:
        self._health.rejected(kind)
        if kind not in self._logged_kinds:
            self._logged_kinds.add(kind)
            scan = "scan" if header is None else (
                f"scan (stamp {stamp_ns(header) * 1e-9:.6f}, frame '{header.frame_id}')")
            self.get_logger().error(
                f"skipped {scan}: [{kind}] {reason} "
                f"-- later scans with this problem are only counted in /diagnostics"
            )

    # --- processing ---------------------------------------------------------------------------

    def _process(self, cloud: RawCloud, start: float, parsed: float) -> None:
        result = self._labeller.label(cloud.buffer, self._twist)
        assigned = time.perf_counter()
        self._publish(cloud, result.scan, result.labels, result.confidence, result.prepared.range_image,
                      result.label_image)
        done = time.perf_counter()
        # "convert" also covers parsing the serialized message, which happens before label().
        timings = dict(result.timings_ms)
        timings["convert"] += (parsed - start) * 1e3
        timings["publish"] = (done - assigned) * 1e3
        timings["total"] = (done - start) * 1e3
        latency_ms = (self.get_clock().now().nanoseconds - stamp_ns(cloud.header)) * 1e-6
        self._health.processed(timings["total"], latency_ms)
        if self._timing_pubs:
            for stage, value in timings.items():
                self._timing_pubs[stage].publish(Float64(data=float(value)))
            self._timing_pubs["latency"].publish(Float64(data=float(latency_ms)))

    def _publish(self, cloud, scan, labels, confidence, range_image, label_image) -> None:
        if self._labels_pub.get_subscription_count():
            layout, buffer = write_labelled(scan, labels, confidence, self._labeller.packed_colors)
            if layout.renamed and not self._renamed_logged:
                self._renamed_logged = True
                self.get_logger().info(
                    f"input field(s) {', '.join(layout.renamed)} kept in ~/output/labels as "
                    + ", ".join(f"input_{name}" for name in layout.renamed)
                )
            self._labels_pub.publish(
                cloud_message(cloud.header, layout.fields, layout.point_step, buffer, cloud.buffer.width,
                              cloud.buffer.height, cloud.buffer.is_dense)
            )
        if self._filtered_pub.get_subscription_count():
            keep = filtered_mask(scan, labels, self._filtered_ids, self._crop_box)
            count, buffer = write_filtered(scan, keep)
            self._filtered_pub.publish(cloud_message(cloud.header, scan.fields, scan.point_step, buffer, count))
        if self._range_pub.get_subscription_count():
            self._range_pub.publish(self._image(cloud, range_image, "32FC1"))
        if self._label_image_pub.get_subscription_count():
            self._label_image_pub.publish(self._image(cloud, self._labeller.colors[label_image], "rgb8"))

    @staticmethod
    def _image(cloud, values: np.ndarray, encoding: str) -> Image:
        values = np.ascontiguousarray(values)
        image = Image(check_fields=True, header=cloud.header, height=values.shape[0], width=values.shape[1],
                      encoding=encoding, is_bigendian=0, step=values.strides[0])
        data = array.array("B")
        data.frombytes(memoryview(values).cast("B"))  # type: ignore[arg-type]  # ndarray is a buffer  # one copy; a checked message keeps the array
        image.data = data
        return image

    def _publish_diagnostics(self) -> None:
        report = self._health.report()
        status = DiagnosticStatus(
            level=_LEVELS[report.level],
            name=f"{self.get_name()}: segmentation",
            message=report.message,
            hardware_id=self._labeller.model_path.name,
            values=[KeyValue(key=k, value=v) for k, v in report.values.items()]
            + [KeyValue(key="execution provider", value=self._labeller.engine.provider),
               KeyValue(key="inference precision", value=self._labeller.engine.precision),
               KeyValue(key="runtimes timed at start-up",
                        value="; ".join(t.describe() for t in self._labeller.engine.timings))],
        )
        diagnostics = DiagnosticArray(status=[status])
        diagnostics.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(diagnostics)


def main(args: list[str] | None = None) -> int:
    """Entry point of the ``fmvnet_node`` executable.

    Returns 0 after SIGINT/SIGTERM (the scan in hand is finished and published first), 1 when the
    node cannot start (the reason in the ROS log), 2 for ROS arguments rcl cannot parse.
    """
    try:
        # Our own handlers, not rclpy's: rclpy's shut the context down at once, so a scan being
        # published at that moment failed with "publisher's context is invalid".
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as err:
        print(f"fmvnet_node: invalid ROS arguments: {err}. Parameters are -p NAME:=VALUE "
              "(an empty string is -p 'NAME:=\"\"')", file=sys.stderr, flush=True)
        return 2
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    node = None
    # Before the node's warm-up, so that its scan-sized blocks stay in the heap for real scans.
    allocator = retain_freed_memory()
    try:
        node = FmvnetNode()
        node.get_logger().info(allocator)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except StartupError as err:
        rclpy.logging.get_logger(NODE_NAME).fatal(f"cannot start: {err}")
        return 1
    finally:
        if node is not None:
            node.stop()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
