"""Live parameters of ``fmvnet_node``: real ``SetParameters`` / ``GetParameters`` /
``DescribeParameters`` calls over DDS while scans flow. A valid change of a live parameter
shows in the output of the next scan; an invalid one is refused with the start-up code's
reason and the old value stays; a read-only one is refused, and its descriptor says why."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from fmvnet_core.data.bags import cloud_from_message
from fmvnet_core.runtime import topics
from fmvnet_core.scan.readers import read_kitti_scan
from fmvnet_core.scan.rings import ring_indices
from fmvnet_core.scan.stamps import stamp_ns
from fmvnet_ros.messages import array_message

from bag_helpers import random_model
from ros_helpers import NODE_NAME, THREADS, NodeProcess, Peer, kitti_cloud, offline_engine, wait_until

LABELS = topics.qualified(topics.LABELS)
FILTERED = topics.qualified(topics.FILTERED)
#: Seconds between two scans of the flow: a 64 x 256 model labels one in about this time here.
FLOW_PERIOD_S = 0.3
START_NS = 1_600_000_000_000_000_000


@pytest.fixture(scope="module")
def model(tmp_path_factory, kitti_sequence):
    return random_model(tmp_path_factory, kitti_sequence)


class Flow:
    """Scans published every FLOW_PERIOD_S from a thread, stamped a scan period (0.1 s) apart."""

    def __init__(self, peer: Peer, cloud: np.ndarray) -> None:
        self._peer, self._cloud = peer, cloud
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._sent = 0
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(FLOW_PERIOD_S):
            with self._lock:
                stamp = START_NS + self._sent * 100_000_000
                self._sent += 1
            self._peer.publisher.publish(array_message(self._cloud, stamp, "velodyne"))

    def last_stamp(self) -> int:
        """The stamp of the last scan sent: later ones reach the node after what was set before."""
        with self._lock:
            return START_NS + (self._sent - 1) * 100_000_000

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


def _after(peer: Peer, since: int, timeout: float = 60.0) -> tuple[np.ndarray, object]:
    """(labels, filtered cloud) of the first scan stamped after ``since`` that has both."""
    found: list = []

    def pair() -> bool:
        with peer._cond:
            filtered = {stamp_ns(m.header): m for m in peer.received[FILTERED]}
            for msg in peer.received[LABELS]:
                stamp = stamp_ns(msg.header)
                if stamp > since and stamp in filtered:
                    found.append((cloud_from_message(msg)["label"], filtered[stamp]))
                    return True
        return False

    assert wait_until(pair, timeout), f"no labelled and filtered scan after stamp {since} within {timeout} s"
    return found[0]


def _set(peer: Peer, parameter):
    from rcl_interfaces.srv import SetParameters

    request = SetParameters.Request(parameters=[parameter.to_parameter_msg()])
    return peer.call(SetParameters, f"/{NODE_NAME}/set_parameters", request).results[0]


def _get(peer: Peer, name: str):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    values = peer.call(GetParameters, f"/{NODE_NAME}/get_parameters", GetParameters.Request(names=[name])).values
    return parameter_value_to_python(values[0])


def _kept(labels: np.ndarray, removed: list[int]) -> int:
    return int(np.isin(labels, removed, invert=True).sum())


@pytest.mark.ros
@pytest.mark.slow
def test_live_parameters_apply_from_the_next_scan_and_bad_or_read_only_ones_are_refused(tmp_path, model,
                                                                                       kitti_sequence):
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.srv import DescribeParameters
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import PointCloud2

    points = read_kitti_scan(kitti_sequence / "velodyne" / "000000.bin")
    cloud = kitti_cloud(points, ring_indices(points).ring_index)
    node = NodeProcess(tmp_path / "node.log", {"model_path": model, "threads": THREADS, "max_points": 200000,
                                               "qos.input.reliability": "reliable", "diagnostics.period_s": 0.5})
    peer = Peer({LABELS: PointCloud2, FILTERED: PointCloud2, topics.DIAGNOSTICS: DiagnosticArray})
    flow = None
    try:
        assert peer.wait_connected(LABELS, timeout=60), node.stderr_text()
        assert peer.wait_matched(topics=(FILTERED,), timeout=30)
        flow = Flow(peer, cloud)
        labels, filtered = _after(peer, 0)
        assert filtered.width == _kept(labels, [0])  # filtered_classes: [unlabeled]
        # The class the model gives most points of this scan, by name.
        counts = np.bincount(labels)
        counts[0] = 0
        chosen = int(counts.argmax())
        name = offline_engine(model)[0].metadata.class_names[chosen]

        result = _set(peer, Parameter("filtered_classes", value=["unlabeled", name]))
        assert result.successful, result.reason
        labels, filtered = _after(peer, flow.last_stamp())
        assert chosen in labels and filtered.width == _kept(labels, [0, chosen]) < _kept(labels, [0])
        assert f"parameter(s) set: filtered_classes = ['unlabeled', '{name}'] (from the next scan)" in node.stderr_text()

        refused = [
            (Parameter("filtered_classes", value=["cars"]),
             "parameter filtered_classes: unknown class(es) cars; the model's classes are unlabeled, car, "),
            (Parameter("filtered_crop_box", value=[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
             "parameter filtered_crop_box: minimum [1.0, 0.0, 0.0] not below maximum [0.0, 0.0, 0.0]"),
            (Parameter("filtered_crop_box", value=[1.0, 2.0]), "parameter filtered_crop_box: expected 6 numbers, got 2"),
            (Parameter("max_points", value=-5), "Parameter max_points out of range"),  # its descriptor's range
            (Parameter("intensity_scale", value="high"), "Wrong parameter type"),
            (Parameter("model_path", value="/elsewhere/model.onnx"), "Trying to set a read-only parameter: model_path"),
            (Parameter("qos.input.depth", value=5), "Trying to set a read-only parameter: qos.input.depth"),
        ]
        for parameter, reason in refused:
            result = _set(peer, parameter)
            assert not result.successful and reason in result.reason, (parameter.name, result.reason)
        assert "refused: parameter filtered_classes: unknown class(es) cars" in node.stderr_text()
        # The old values stay, and the next scan is filtered by them.
        assert _get(peer, "filtered_classes") == ["unlabeled", name]
        assert list(_get(peer, "filtered_crop_box")) == [0.0] * 6 and _get(peer, "max_points") == 200000
        labels, filtered = _after(peer, flow.last_stamp())
        assert filtered.width == _kept(labels, [0, chosen])

        # A crop box around the whole scan leaves nothing in ~/output/filtered.
        assert _set(peer, Parameter("filtered_crop_box", value=[-200.0, -200.0, -50.0, 200.0, 200.0, 50.0])).successful
        labels, filtered = _after(peer, flow.last_stamp())
        assert filtered.width == 0 and labels.size == len(points)

        # min_points above the scan's size: the next scans are skipped and counted; back, and they come out.
        assert _set(peer, Parameter("min_points", value=len(points) + 1)).successful
        skipped = wait_until(lambda: int(peer.diagnostic(NODE_NAME, "malformed: too_few_points") or 0) >= 2, 30)
        assert skipped, node.stderr_text()
        assert _set(peer, Parameter("min_points", value=100)).successful
        _after(peer, flow.last_stamp())

        # The diagnostics thresholds, from the next report on.
        assert _set(peer, Parameter("diagnostics.max_processing_ms", value=12345.0)).successful
        assert _set(peer, Parameter("diagnostics.max_drop_ratio", value=0.9)).successful
        assert wait_until(lambda: (peer.diagnostic(NODE_NAME, "processing budget ms"),
                                   peer.diagnostic(NODE_NAME, "max drop ratio")) == ("12345", "0.9"), 10)

        # Which parameters are live, and why the others are not, is in their descriptors.
        described = peer.call(DescribeParameters, f"/{NODE_NAME}/describe_parameters", DescribeParameters.Request(
            names=["filtered_classes", "intensity_scale", "model_path", "qos.input.depth"])).descriptors
        live, scale, model_path, depth = described
        assert not live.read_only and not scale.read_only and model_path.read_only and depth.read_only
        assert "Live: a new value applies from the next scan" in live.description
        assert model_path.description.endswith("Read-only: the model is loaded and warmed up with it; restart the node "
                                               "to change it.")
        assert "Read-only: the input subscription is created with this QoS" in depth.description
    finally:
        if flow is not None:
            flow.stop()
        peer.close()
        rc = node.stop()
    text = node.stderr_text()
    assert rc == 0 and "Traceback" not in text, text
