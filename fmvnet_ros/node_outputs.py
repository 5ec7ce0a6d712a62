"""What the node publishes for each scan (:mod:`fmvnet_core.runtime.topics`): the labelled cloud, the
filtered cloud, the range and label images, and (``debug.publish_timings``) the stage times.

Each output is computed only while it has subscribers; the labelled and filtered clouds are
written once (:func:`~fmvnet_core.runtime.scan_io.write_labelled`, :func:`~fmvnet_core.runtime.scan_io.write_filtered`)
into the buffer their message keeps.
"""

from __future__ import annotations

import array
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Float64, Header

from fmvnet_core.runtime import topics
from fmvnet_core.runtime.labeller import LabelledScan, ScanLabeller, StartupError
from fmvnet_core.runtime.parameters import NodeSettings, ParameterValueError, class_ids
from fmvnet_core.runtime.scan_input import InputScan
from fmvnet_core.runtime.scan_io import filtered_mask, labelled_layout, write_filtered
from fmvnet_core.support.timing import SCAN_STAGES
from fmvnet_ros.messages import RawCloud, cloud_message

#: ``debug.publish_timings``: the key of the header-stamp-to-published latency beside SCAN_STAGES.
LATENCY = "latency"


@dataclass(frozen=True)
class OutputFilter:
    """What ``~/output/filtered`` leaves out: points of the ``removed`` class ids and, when a
    ``crop_box`` (x_min, y_min, z_min, x_max, y_max, z_max) is given, points inside it."""

    removed: np.ndarray
    crop_box: np.ndarray | None


def output_filter(settings: NodeSettings, class_names: Sequence[str]) -> OutputFilter:
    """The filter of ``settings`` for a model of ``class_names``; :class:`StartupError` for a
    filtered class the model lacks."""
    try:
        ids = class_ids(settings.filtered.classes, class_names)
    except ParameterValueError as err:
        raise StartupError(str(err)) from err
    box = settings.filtered.crop_box
    return OutputFilter(ids, None if box is None else np.asarray(box, dtype=np.float32))


class NodeOutputs:
    """The publishers of one bring-up on ``node`` and the per-scan publishing into them.

    ``managed``: lifecycle publishers (``node`` is a ``LifecycleNode``), which publish only while
    the node is active. ``filtering`` is what ``~/output/filtered`` leaves out; a live change sets
    it whole, between scans.
    """

    def __init__(self, node: Node, settings: NodeSettings, labeller: ScanLabeller, filtering: OutputFilter,
                 qos: QoSProfile, managed: bool) -> None:
        self._node, self._labeller, self._managed = node, labeller, managed
        self.filtering = filtering
        self.labels = self._publisher(PointCloud2, topics.LABELS, qos)
        self._filtered = self._publisher(PointCloud2, topics.FILTERED, qos)
        self._range_image = self._publisher(Image, topics.RANGE_IMAGE, qos)
        self._label_image = self._publisher(Image, topics.LABEL_IMAGE, qos)
        self._clouds_and_images = (self.labels, self._filtered, self._range_image, self._label_image)
        self._timings: dict[str, Any] = {}
        if settings.publish_timings:
            self._timings = {stage: self._publisher(Float64, topics.stage_time(stage), 10) for stage in SCAN_STAGES}
            self._timings[LATENCY] = self._publisher(Float64, topics.PIPELINE_LATENCY, 10)
        self._renamed_logged = False

    def _publisher(self, msg_type: Any, topic: str, qos: QoSProfile | int) -> Any:
        if self._managed:
            return self._node.create_lifecycle_publisher(msg_type, topic, qos)  # type: ignore[attr-defined]
        return self._node.create_publisher(msg_type, topic, qos)

    @property
    def subscribed(self) -> bool:
        """Whether any cloud or image output has a subscriber (else no scan needs processing)."""
        return any(pub.get_subscription_count() for pub in self._clouds_and_images)

    def publish(self, cloud: RawCloud, result: LabelledScan) -> None:
        """The clouds and images of ``result`` (labelled from ``cloud``) that have subscribers."""
        if self.labels.get_subscription_count():
            self._log_renamed(result.scan)
            self.labels.publish(cloud_message(cloud.header, self._labeller.labelled_cloud(result)))
        if self._filtered.get_subscription_count():
            applied = self.filtering  # one scan, one filter: a live change lands between scans
            keep = filtered_mask(result.scan, result.labels, applied.removed, applied.crop_box)
            self._filtered.publish(cloud_message(cloud.header, write_filtered(result.scan, keep)))
        if self._range_image.get_subscription_count():
            self._range_image.publish(_image(cloud.header, result.prepared.range_image, "32FC1"))
        if self._label_image.get_subscription_count():
            self._label_image.publish(_image(cloud.header, self._labeller.colors[result.label_image], "rgb8"))

    def publish_timings(self, timings: Mapping[str, float], latency_ms: float) -> None:
        """The stage times of one scan (:data:`SCAN_STAGES`) and its latency, if they are published."""
        if self._timings:
            for stage, value in timings.items():
                self._timings[stage].publish(Float64(data=float(value)))
            self._timings[LATENCY].publish(Float64(data=float(latency_ms)))

    def _log_renamed(self, scan: InputScan) -> None:
        """Say once which input fields ~/output/labels keeps as ``input_<name>``."""
        if self._renamed_logged:
            return
        renamed = labelled_layout(scan.fields, scan.point_step).renamed
        if renamed:
            self._renamed_logged = True
            self._node.get_logger().info(
                f"input field(s) {', '.join(renamed)} kept in ~/output/labels as "
                + ", ".join(f"input_{name}" for name in renamed)
            )

    def close(self) -> None:
        """Destroy every publisher."""
        for publisher in (*self._clouds_and_images, *self._timings.values()):
            if self._managed:
                self._node.destroy_lifecycle_publisher(publisher)  # type: ignore[attr-defined]
            else:
                self._node.destroy_publisher(publisher)


def _image(header: Header, values: np.ndarray, encoding: str) -> Image:
    values = np.ascontiguousarray(values)
    image = Image(check_fields=True, header=header, height=values.shape[0], width=values.shape[1],
                  encoding=encoding, is_bigendian=0, step=values.strides[0])
    data = array.array("B")
    data.frombytes(memoryview(values).cast("B"))  # type: ignore[arg-type]  # ndarray is a buffer  # one copy; a checked message keeps the array
    image.data = data
    return image
