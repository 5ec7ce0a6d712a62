"""Real Ouster and Velodyne recordings, published as their official ROS 2 drivers publish them,
through the installed ``fmvnet_node`` with a random-init model of the sensor's height (issue 13).

Each cloud comes back with every input field byte for byte, missing returns labelled 0 and the
other points labelled as the same model labels them offline."""

from __future__ import annotations

import signal
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest

from fmvnet_core.data.bags import cloud_from_message
from fmvnet_core.runtime import topics
from fmvnet_core.scan.ring_order import top_first_rows
from fmvnet_ros.messages import array_message

from bag_helpers import TEST_WIDTH
from ouster_recordings import OUSTER_BAG, OUSTER_PCAP, OusterFrame, ouster_ros_cloud, read_ouster_frame
from ros_helpers import THREADS, NodeProcess, Peer, export_random_model, offline_labels
from velodyne_recordings import VLP16_BAG, nebula_cloud, read_vlp16_scans, velodyne_cloud, xyz_of

LABELS = topics.OUTPUT_TOPIC
BYTE_SCALE = 1 / 255  # both drivers' intensities (Ouster reflectivity, Velodyne) are 0-255
STAMP_NS = 1_673_400_472_138_016_708


def _points(xyz: np.ndarray, intensity: np.ndarray) -> np.ndarray:
    """(N, 4) float32 x y z intensity, the intensity scaled as the node scales it."""
    return np.column_stack([xyz, intensity.astype(np.float32) * np.float32(BYTE_SCALE)]).astype(np.float32)


def _through_node(log: Path, model: Path, parameters: Mapping[str, object],
                  clouds: list[tuple[np.ndarray, int, str]]) -> list:
    """Publish each (cloud, height, frame_id) to a fresh node; the labelled clouds it returns."""
    from sensor_msgs.msg import PointCloud2

    node = NodeProcess(log, {"model_path": model, "threads": THREADS, "qos.input.reliability": "reliable",
                             "intensity_scale": BYTE_SCALE, **parameters})
    peer = Peer({LABELS: PointCloud2})
    try:
        assert peer.wait_connected(LABELS, timeout=60), f"node did not come up:\n{node.stderr_text()}"
        for index, (cloud, height, frame_id) in enumerate(clouds):
            peer.publisher.publish(array_message(cloud, STAMP_NS + index, frame_id, height=height))
            received = peer.wait_for(LABELS, index + 1, timeout=60)
            assert len(received) == index + 1, f"no labelled cloud {index}:\n{node.stderr_text()}"
        return peer.received[LABELS]
    finally:
        peer.close()
        rc = node.stop(signal.SIGTERM)
        assert rc == 0 and "Traceback" not in node.stderr_text(), f"exit code {rc}:\n{node.stderr_text()}"


def _check_labelled(message, cloud: np.ndarray, height: int, model: Path, points: np.ndarray,
                    ring: np.ndarray, missing: np.ndarray) -> None:
    assert (message.height, message.width) == (height, len(cloud) // height)
    result = cloud_from_message(message)
    for name in cloud.dtype.names or ():  # every input field, same points, same order, same bytes
        assert result[name].tobytes() == cloud[name].tobytes(), name
    labels, _, _ = offline_labels(model, points[~missing], ring[~missing])
    np.testing.assert_array_equal(result["label"][~missing], labels)
    assert not result["label"][missing].any()


@pytest.fixture(scope="module")
def ouster_frames(shared_data) -> list[OusterFrame]:
    pcap, bag = shared_data / (OUSTER_PCAP + ".pcap"), shared_data / OUSTER_BAG
    if not (pcap.is_file() and bag.is_file()):
        pytest.skip(f"Ouster recordings not found under {shared_data}")
    return [read_ouster_frame(pcap, pcap.with_suffix(".json")), read_ouster_frame(bag)]


@pytest.mark.ros
@pytest.mark.slow
def test_ouster_ros_original_clouds_of_both_ouster_recordings_are_labelled(tmp_path, ouster_frames):
    clouds = [ouster_ros_cloud(frame) for frame in ouster_frames]
    inputs = [(_points(f.xyz.reshape(-1, 3), f.reflectivity.reshape(-1)), f.ring.reshape(-1).astype(np.int32),
               f.missing.reshape(-1)) for f in ouster_frames]
    first_points, first_ring, first_missing = inputs[0]
    model = export_random_model(tmp_path / "ouster_128.onnx", "semantickitti", 128, TEST_WIDTH,
                                [first_points[~first_missing]], [first_ring[~first_missing]])
    # ouster-ros's `intensity` is the signal (thousands); its 0-255 reflectivity suits the model.
    messages = _through_node(tmp_path / "ouster.log", model,
                                  {"sensor_profile": "os128", "intensity_field": "reflectivity"},
                                  [(cloud.reshape(-1), cloud.shape[0], "os_sensor") for cloud in clouds])
    for message, cloud, (points, ring, missing) in zip(messages, clouds, inputs):
        _check_labelled(message, cloud.reshape(-1), cloud.shape[0], model, points, ring, missing)


@pytest.fixture(scope="module")
def vlp16_scan(shared_data) -> np.ndarray:
    bag = shared_data / VLP16_BAG
    if not bag.is_dir():
        pytest.skip(f"VLP-16 recording {VLP16_BAG} not found under {shared_data}")
    _, points, scans = read_vlp16_scans(bag)
    return points[scans[-1]]


@pytest.mark.ros
@pytest.mark.slow
def test_velodyne_and_nebula_clouds_of_the_vlp16_recording_are_labelled(tmp_path, vlp16_scan):
    scan = vlp16_scan
    points, ring = _points(xyz_of(scan), scan["intensity"]), scan["ring"].astype(np.int32)
    rows = top_first_rows(points, ring, 16)  # both drivers number the VLP-16's rings bottom-first
    np.testing.assert_array_equal(rows, 15 - ring)
    model = export_random_model(tmp_path / "vlp16_16.onnx", "semantickitti", 16, TEST_WIDTH, [points], [rows])
    no_missing = np.zeros(len(scan), bool)  # both drivers drop missing returns from these clouds
    for name, cloud, parameters in (
        ("velodyne", velodyne_cloud(scan), {"sensor_profile": "vlp16"}),
        ("nebula", nebula_cloud(scan), {"sensor_profile": "vlp16", "ring_field": "channel"}),
    ):
        (message,) = _through_node(tmp_path / f"{name}.log", model, parameters, [(cloud, 1, "velodyne")])
        _check_labelled(message, cloud, 1, model, points, rows, no_missing)
