"""The real Ouster and Velodyne recordings decode to what their references say.

Ouster: the packet decoder in ``ouster_recordings`` against what the recordings fix (one frame,
every column valid), the geometry Ouster documents ("Lidar Range to XYZ", the firmware user
manual) computed here from the metadata json alone, and a fingerprint of Ouster's own decode;
VLP-16: the decoder in ``velodyne_recordings`` against nebula's own decoded cloud of the same packets."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from fmvnet_core.errors import DataError
from fmvnet_core.scan.pointcloud import CloudBuffer, cloud_to_array

from ouster_recordings import (
    OUSTER_BAG,
    OUSTER_COLUMN_VALID,
    OUSTER_PCAP,
    OUSTER_ROS_ORIGINAL,
    OusterFrame,
    complete_ouster_frames,
    decode_ouster_packets,
    ouster_ros_cloud,
    ouster_section,
    read_ouster_frame,
    read_ouster_packets,
)
from velodyne_recordings import (
    NEBULA_XYZIRCAEDT,
    VELODYNE_XYZIRT,
    VLP16_BAG,
    VLP16_ELEVATION_DEG,
    VLP16_REFERENCE,
    nebula_cloud,
    read_nebula_pcd,
    read_vlp16_scans,
    velodyne_cloud,
)

# SHA-256 of the destaggered range image (uint32, C order) of each recording's frame as
# ouster-sdk 1.0.1 (Ouster's own decoder, open_source + destagger) decoded it, computed once by
# a cross-check outside the tests that found this decoder's range, signal, reflectivity, near-IR,
# timestamps and XYZ byte-identical to it.
OUSTER_SDK_RANGE_SHA256 = {
    "OS-2-128": "85661cf3f65cfa694761e3d961194c8c009e759f5ffae4701a88e1807d940ca9",
    "OS-0-128": "89269581714b45c732861ec2321fe200ebbf9a70af1a571308d049c3f41d645c",
}
# The channels each recording's lidar profile sends (RNG15_RFL8_NIR8 sends no signal).
OUSTER_CHANNELS_SENT = {"OS-2-128": {"range", "reflectivity", "signal", "near_ir"},
                        "OS-0-128": {"range", "reflectivity", "near_ir"}}

def _recording(shared_data: Path, relative: str) -> Path:
    path = shared_data / relative
    if not path.exists():
        pytest.skip(f"recording {relative} not found under {shared_data}")
    return path


def _layout(dtype: np.dtype) -> tuple[int, list[int]]:
    """(point_step, offsets in field order) of a point dtype."""
    return dtype.itemsize, [offset for _, offset, *_ in (dtype.fields or {}).values()]


@pytest.fixture(scope="module", params=["pcap", "bag"])
def ouster_recording(request, shared_data) -> tuple[Path, Path | None, str]:
    """(recording, its sensor-info json file (the bag carries its own), which sensor)."""
    if request.param == "pcap":
        pcap = _recording(shared_data, OUSTER_PCAP + ".pcap")
        return pcap, pcap.with_suffix(".json"), "OS-2-128"
    return _recording(shared_data, OUSTER_BAG), None, "OS-0-128"


@pytest.fixture(scope="module")
def ouster(ouster_recording) -> tuple[OusterFrame, dict, str]:
    """(frame, its sensor-info json, which sensor)."""
    recording, metadata, sensor = ouster_recording
    return read_ouster_frame(recording, metadata), read_ouster_packets(recording, metadata)[1], sensor


def test_ouster_recording_is_every_column_of_one_frame_all_valid(ouster_recording):
    recording, metadata_path, sensor = ouster_recording
    packets, metadata = read_ouster_packets(recording, metadata_path)
    data_format = ouster_section(metadata, "lidar_data_format")
    width = data_format["columns_per_frame"]
    assert len(packets) == width // data_format["columns_per_packet"]
    columns = decode_ouster_packets(packets, data_format)
    assert set(columns.channels) == OUSTER_CHANNELS_SENT[sensor]
    # One frame id, the measurement ids 0..W-1 in packet order, every column's status valid.
    assert len(np.unique(columns.frame_id)) == 1
    np.testing.assert_array_equal(columns.header["measurement_id"], np.arange(width))
    assert np.all(columns.header["status"] & OUSTER_COLUMN_VALID)
    assert complete_ouster_frames(columns, data_format) == [int(columns.frame_id[0])]
    # Column times step at the lidar mode's rate (10 Hz, W columns), to within its clock's drift.
    step = np.diff(columns.header["timestamp_ns"].astype(np.int64))
    assert np.all(step > 0)
    assert np.median(step) == pytest.approx(1e9 / (10 * width), rel=0.05)


def test_ouster_range_image_is_the_one_ouster_decodes(ouster):
    frame, _, sensor = ouster
    digest = hashlib.sha256(np.ascontiguousarray(frame.range_mm, np.uint32).tobytes()).hexdigest()
    assert digest == OUSTER_SDK_RANGE_SHA256[sensor]


def test_ouster_decoder_refuses_a_profile_or_packet_size_it_does_not_decode(ouster_recording):
    recording, metadata_path, _ = ouster_recording
    packets, metadata = read_ouster_packets(recording, metadata_path)
    data_format = ouster_section(metadata, "lidar_data_format")
    with pytest.raises(DataError, match="udp_profile_lidar 'LEGACY' is not decoded here"):
        decode_ouster_packets(packets, {**data_format, "udp_profile_lidar": "LEGACY"})
    with pytest.raises(DataError, match=rf"Ouster lidar packets of shape \({len(packets)}, {packets.shape[1]}\)"):
        decode_ouster_packets(packets, {**data_format, "columns_per_packet": data_format["columns_per_packet"] - 1})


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
