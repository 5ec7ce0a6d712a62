"""The real Ouster and Velodyne recordings decode to what their references say.

Ouster: ouster-sdk's frame against the geometry Ouster documents ("Lidar Range to XYZ", the
firmware user manual) computed here from the metadata json alone; VLP-16: the decoder in
``sensor_recordings`` against nebula's own decoded cloud of the same packets."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sensor_recordings import (
    NEBULA_XYZIRCAEDT,
    OUSTER_BAG,
    OUSTER_PCAP,
    OUSTER_ROS_ORIGINAL,
    VELODYNE_XYZIRT,
    VLP16_BAG,
    VLP16_ELEVATION_DEG,
    VLP16_REFERENCE,
    OusterFrame,
    nebula_cloud,
    ouster_ros_cloud,
    read_nebula_pcd,
    read_ouster_frame,
    read_vlp16_scans,
    velodyne_cloud,
)

from fmvnet_core.pointcloud import CloudBuffer, cloud_to_array

def _recording(shared_data: Path, relative: str) -> Path:
    path = shared_data / relative
    if not path.exists():
        pytest.skip(f"recording {relative} not found under {shared_data}")
    return path


def _bag_metadata(bag: Path) -> dict:
    """The sensor-info json ouster-ros records on its metadata topic (std_msgs/String)."""
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        strings = [c for c in reader.connections if c.msgtype == "std_msgs/msg/String"]
        message: Any = next(reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(strings))
        return json.loads(message.data)


def _layout(dtype: np.dtype) -> tuple[int, list[int]]:
    """(point_step, offsets in field order) of a point dtype."""
    return dtype.itemsize, [offset for _, offset, *_ in (dtype.fields or {}).values()]


@pytest.fixture(scope="module", params=["pcap", "bag"])
def ouster(request, shared_data) -> tuple[OusterFrame, dict, str]:
    """(frame, its sensor-info json, which recording)."""
    if request.param == "pcap":
        pcap = _recording(shared_data, OUSTER_PCAP + ".pcap")
        metadata = pcap.with_suffix(".json")
        return read_ouster_frame(pcap, metadata), json.loads(metadata.read_text()), "OS-2-128"
    bag = _recording(shared_data, OUSTER_BAG)
    return read_ouster_frame(bag), _bag_metadata(bag), "OS-0-128"


def _documented_xyz(metadata: dict, range_mm: np.ndarray) -> np.ndarray:
    """Ouster's documented range-to-XYZ for a destaggered image, metres in the sensor frame: the
    beam's altitude/azimuth and the lidar-to-beam-origin offset, the encoder angle of the pixel's
    measurement column (pixel_shift_by_row undoes the destaggering), then lidar_to_sensor."""
    beams = metadata.get("beam_intrinsics", metadata)  # the newer json nests the sections
    lidar = metadata.get("lidar_intrinsics", metadata)
    data_format = metadata.get("lidar_data_format") or metadata["data_format"]
    altitude = np.radians(beams["beam_altitude_angles"])[:, None]
    azimuth = np.radians(beams["beam_azimuth_angles"])[:, None]
    offset = beams["lidar_origin_to_beam_origin_mm"]
    height, width = range_mm.shape
    column = (np.arange(width)[None, :] - np.array(data_format["pixel_shift_by_row"])[:, None]) % width
    encoder = 2 * np.pi * (1 - column / width)
    reach = range_mm - offset
    lidar_xyz = np.stack([
        reach * np.cos(encoder - azimuth) * np.cos(altitude) + offset * np.cos(encoder),
        reach * np.sin(encoder - azimuth) * np.cos(altitude) + offset * np.sin(encoder),
        reach * np.sin(altitude),
        np.ones(range_mm.shape),
    ], axis=-1)
    to_sensor = np.array(lidar["lidar_to_sensor_transform"], np.float64).reshape(4, 4)
    return (lidar_xyz @ to_sensor.T)[..., :3] / 1000.0


def test_ouster_frame_matches_the_documented_geometry_top_beam_first(ouster):
    frame, metadata, sensor = ouster
    assert frame.sensor == sensor
    assert frame.shape == {"OS-2-128": (128, 1024), "OS-0-128": (128, 512)}[sensor]
    returns = ~frame.missing
    assert 0.2 < returns.mean() < 1.0  # a real frame: most pixels hit, some see nothing
    error = np.abs(_documented_xyz(metadata, frame.range_mm.astype(np.float64)) - frame.xyz)[returns]
    assert error.max() < 1e-4  # float32 of ranges up to ~200 m
    # The geometry puts row u on the json's beam u, and the json lists its beams top first:
    # rows are top beam first, as ouster-ros numbers `ring`.
    beams = metadata.get("beam_intrinsics", metadata)["beam_altitude_angles"]
    np.testing.assert_array_equal(frame.beam_altitude_deg, beams)
    assert np.all(np.diff(beams) < 0)
    # Each pixel's time is its measurement column's: within one 10 Hz frame.
    span = frame.timestamp_ns.max() - frame.timestamp_ns.min()
    assert 0.09e9 < span < 0.1e9
    assert set(np.unique(frame.timestamp_ns)) == set(frame.column_timestamp_ns.tolist())


def test_ouster_ros_original_layout_is_organised_with_nan_for_missing_returns(ouster):
    frame, _, _ = ouster
    cloud = ouster_ros_cloud(frame)
    assert _layout(OUSTER_ROS_ORIGINAL) == (48, [0, 4, 8, 16, 20, 24, 26, 28, 32])
    assert cloud.shape == frame.shape
    np.testing.assert_array_equal(np.isnan(cloud["x"]), frame.missing)
    np.testing.assert_array_equal(cloud["ring"], frame.ring)
    np.testing.assert_array_equal(cloud["range"], frame.range_mm)
    # Through the node's own reader (an organised PointCloud2 buffer): points and fields intact.
    points = cloud_to_array(CloudBuffer.of_array(cloud.reshape(-1)))
    np.testing.assert_array_equal(points["z"], cloud["z"].reshape(-1))
    np.testing.assert_array_equal(points["ambient"], frame.near_ir.reshape(-1))


@pytest.fixture(scope="module")
def vlp16(shared_data) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(decoded returns, nebula's last scan of them, nebula's reference PCD of that scan)."""
    packets, points, scans = read_vlp16_scans(_recording(shared_data, VLP16_BAG))
    last = points[scans[-1]]
    # nebula's test names the PCD after the bag message in which the scan completed: the last.
    assert packets.message[last["packet"].max()] == len(packets.message_stamp_ns) - 1
    assert f"{packets.message_stamp_ns[-1]}.pcd" == Path(VLP16_REFERENCE).name
    return points, last, read_nebula_pcd(_recording(shared_data, VLP16_REFERENCE))


def test_vlp16_decode_gives_nebulas_reference_cloud_point_for_point(vlp16):
    _, scan, reference = vlp16
    assert len(scan) == len(reference) == 14831
    for axis in "xyz":  # same order; float32, at most a rounding step of the sin/cos apart
        np.testing.assert_allclose(scan[axis], reference[axis], rtol=0, atol=2e-6)
    np.testing.assert_array_equal(scan["distance"], reference["distance"])
    np.testing.assert_array_equal(scan["intensity"], reference["intensity"])
    np.testing.assert_array_equal(scan["ring"], reference["channel"])
    np.testing.assert_array_equal(scan["return_type"], reference["return_type"])
    np.testing.assert_allclose(np.radians(scan["azimuth_cdeg"] * 0.01), reference["azimuth"], atol=1e-6)


def test_vlp16_laser_ids_interleave_and_rings_count_from_the_bottom(vlp16):
    _, scan, reference = vlp16
    # Elevations measured on nebula's points, grouped by this decoder's laser id: the manual's
    # firing order (laser 0 at -15 deg, 1 at +1 deg, ...); laser 0 saw nothing in this recording.
    elevation = np.degrees(np.arctan2(reference["z"], np.hypot(reference["x"], reference["y"])))
    lasers = np.unique(scan["laser_id"])
    assert lasers.tolist() == list(range(1, 16))
    measured = np.array([np.median(elevation[scan["laser_id"] == laser]) for laser in lasers])
    np.testing.assert_allclose(measured, VLP16_ELEVATION_DEG[lasers], atol=0.05)
    # nebula's `channel` (and velodyne_pointcloud's `ring`) is not the laser id: it counts
    # elevations from the bottom beam, so its elevation rises with it.
    by_channel = [np.median(elevation[reference["channel"] == c]) for c in np.unique(reference["channel"])]
    np.testing.assert_allclose(by_channel, np.sort(VLP16_ELEVATION_DEG)[1:], atol=0.05)


def test_vlp16_driver_layouts(vlp16):
    _, scan, reference = vlp16
    nebula = nebula_cloud(scan)
    assert _layout(NEBULA_XYZIRCAEDT) == (32, [0, 4, 8, 12, 13, 14, 16, 20, 24, 28])
    for name in ("intensity", "return_type", "channel", "distance"):
        np.testing.assert_array_equal(nebula[name], reference[name])
    for name in ("x", "y", "z", "azimuth", "elevation"):
        np.testing.assert_allclose(nebula[name], reference[name], atol=2e-6)
    # nebula's own stamps count from its packets' whole seconds; these from the packets' stamps.
    assert nebula["time_stamp"].min() == 0 and nebula["time_stamp"].max() < 0.11e9

    velodyne = velodyne_cloud(scan)
    assert _layout(VELODYNE_XYZIRT) == (22, [0, 4, 8, 12, 16, 18])
    assert velodyne["intensity"].dtype == np.float32 and velodyne["ring"].dtype == np.uint16
    np.testing.assert_array_equal(velodyne["ring"], reference["channel"])
    read_back = cloud_to_array(CloudBuffer.of_array(velodyne))
    np.testing.assert_array_equal(read_back["time"], velodyne["time"])
