"""Any spinning LiDAR: each sensor profile's simulated scan, laid out as each of its drivers
publishes it, gets the same labels whatever the ring numbering (top-first, bottom-first, laser
ids), with one parameter set per sensor and driver; and a model exported for a VLP-32C runs in
the node on a 32-beam cloud."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from fmvnet_core.config import driver, sensor_profiles
from fmvnet_core.runtime.labeller import ScanLabeller
from fmvnet_core.runtime.offline import node_parameters
from fmvnet_core.simulation.driver_clouds import DriverCloud, driver_cloud
from fmvnet_core.simulation.simulator import SensorModel, simulate_sequence
from fmvnet_ros.cli import main as fmvnet

NUMBERINGS = ("top_first", "bottom_first", "laser_id")
PROFILES = sorted({profile.name: profile for profile in sensor_profiles().values()}.items())


def _export(tmp_path_factory, *options: str):
    out = tmp_path_factory.mktemp("models") / "model.onnx"
    assert fmvnet(["export", "--random-init", "fast_fmvnet", *options, str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def dynamic_model(tmp_path_factory):
    # Any height; the width of the QT64's images (600 columns), the narrowest profile's, for speed.
    return _export(tmp_path_factory, "--dynamic", "--sensor", "pandar-qt64")


def _parameters(profile_name: str, driver_name: str) -> dict[str, object]:
    """What the README's "Your sensor" table says to set for this sensor and driver."""
    facts = driver(driver_name)
    return {"sensor_profile": profile_name, "ring_field": facts.ring_field,
            "intensity_scale": 1.0 / facts.intensity_max, "max_points": 1_000_000}


def _labels_by_point(cloud: DriverCloud, labels: np.ndarray, valid: np.ndarray | None) -> np.ndarray:
    """Labels of the returned points, ordered by their x, y, z bytes (buffer order differs by numbering)."""
    points = cloud.points if valid is None else cloud.points[valid]
    xyz = np.ascontiguousarray(np.stack([points["x"], points["y"], points["z"]], axis=1)).view("V12").ravel()
    return labels[np.argsort(xyz, kind="stable")]


@pytest.mark.slow
@pytest.mark.parametrize(("name", "profile"), PROFILES, ids=[name for name, _ in PROFILES])
def test_every_profile_gets_the_same_labels_whatever_the_ring_numbering(dynamic_model, name, profile):
    scan = simulate_sequence(1, seed=11, sensor=SensorModel.from_profile(profile))[0]
    for driver_name in profile.drivers:
        # One parameter set per sensor and driver, unchanged across numberings.
        labeller = ScanLabeller(node_parameters(None, {"model_path": str(dynamic_model),
                                                       **_parameters(name, driver_name)}),
                                logging.getLogger("test_sensors"))
        assert labeller.pipeline.config.height == profile.num_rings
        labelled = {}
        for numbering in NUMBERINGS:
            cloud = driver_cloud(scan, profile, driver_name, ring_numbering=numbering)
            result = labeller.label(cloud.buffer())
            assert np.isfinite(result.confidence).all()
            labelled[numbering] = _labels_by_point(cloud, result.labels, result.scan.valid)
        for numbering in NUMBERINGS[1:]:
            np.testing.assert_array_equal(labelled[numbering], labelled["top_first"],
                                          err_msg=f"{name} via {driver_name}, {numbering}")


@pytest.mark.ros
@pytest.mark.slow
def test_a_model_exported_for_the_vlp32c_labels_its_clouds_in_the_node(tmp_path, tmp_path_factory):
    from sensor_msgs.msg import PointCloud2

    from fmvnet_core.data.bags import cloud_from_message
    from fmvnet_core.runtime import topics
    from fmvnet_ros.messages import array_message

    from ros_helpers import NodeProcess, Peer, wait_until

    model = _export(tmp_path_factory, "--sensor", "vlp32c", "--width", "512")
    profile = sensor_profiles()["vlp32c"]
    scan = simulate_sequence(1, seed=12, sensor=SensorModel.from_profile(profile))[0]
    node = NodeProcess(tmp_path / "node.log", {"model_path": model, "qos.input.reliability": "reliable",
                                               **_parameters("vlp32c", "velodyne_pointcloud")})
    labels_topic = topics.OUTPUT_TOPIC
    peer = Peer({labels_topic: PointCloud2})
    try:
        assert peer.wait_connected(labels_topic, timeout=60), node.stderr_text()
        labelled = {}
        for stamp, numbering in enumerate(NUMBERINGS):
            cloud = driver_cloud(scan, profile, "velodyne_pointcloud", ring_numbering=numbering)
            peer.publisher.publish(array_message(cloud.points, stamp + 1, "velodyne"))
            assert wait_until(lambda: len(peer.received[labels_topic]) > stamp, 60), node.stderr_text()
            out = cloud_from_message(peer.received[labels_topic][stamp])
            assert out["ring"].tobytes() == cloud.points["ring"].tobytes()
            labelled[numbering] = _labels_by_point(cloud, out["label"], None)
        for numbering in NUMBERINGS[1:]:
            np.testing.assert_array_equal(labelled[numbering], labelled["top_first"], err_msg=numbering)
        log = node.stderr_text()
        assert "ring order: top-first, 32 rings" in log and "now ring order: bottom-first, 32 rings" in log
        assert "[ring_count]" not in log and "range image 32x512" in log
    finally:
        peer.close()
        assert node.stop() == 0


def test_a_cloud_whose_ring_field_has_another_name_is_refused_naming_it(dynamic_model):
    from fmvnet_core.runtime.scan_input import ScanRejected

    profile = sensor_profiles()["vlp32c"]
    scan = simulate_sequence(1, seed=13, sensor=SensorModel.from_profile(profile))[0]
    cloud = driver_cloud(scan, profile, "nebula_velodyne")  # its rings are in 'channel'
    labeller = ScanLabeller(node_parameters(None, {"model_path": str(dynamic_model), "sensor_profile": "vlp32c",
                                                   "intensity_scale": 1 / 255}), logging.getLogger("test_sensors"))
    with pytest.raises(ScanRejected) as err:
        labeller.label(cloud.buffer())
    assert err.value.kind == "rig_failed"
    assert str(err.value).endswith(
        "; the cloud has a field 'channel', the ring field of nebula_velodyne, nebula_hesai: set ring_field:=channel")
