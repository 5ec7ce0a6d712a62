"""The lead's readers and RIG (Alg. 1) on real SemanticKITTI / nuScenes data and on broken files."""

import numpy as np
import pytest

from fmvnet_core.config import sensor_profile
from fmvnet_core.errors import DataError
from fmvnet_core.scan.readers import (
    check_points,
    lidar_poses,
    read_calib,
    read_kitti_labels,
    read_kitti_scan,
    read_nuscenes_scan,
    read_poses,
    read_times,
)
from fmvnet_core.scan.rings import azimuth_deg, ring_indices

SCANS = [f"{i:06d}" for i in range(6)]


@pytest.mark.parametrize("scan", SCANS)
def test_real_scans_give_64_rings_within_the_point_limit(kitti_sequence, scan):
    points = read_kitti_scan(kitti_sequence / "velodyne" / f"{scan}.bin")
    profile = sensor_profile("hdl64e")
    report = ring_indices(points, max_rings=profile.num_rings)
    assert report.num_rings == 64
    assert report.fixed_up_points == 0
    counts = np.bincount(report.ring_index, minlength=64)
    assert counts.min() > 1000 and counts.max() <= profile.max_ring_points == 2180
    assert report.problems(profile.num_rings, profile.max_ring_points) == []
    # Rings are contiguous runs in storage order and go from the highest beam down.
    assert (np.diff(report.ring_index) >= 0).all()
    pitch = np.degrees(np.arctan2(points[:, 2], np.hypot(points[:, 0], points[:, 1])))
    median_pitch = np.array([np.median(pitch[report.ring_index == r]) for r in range(64)])
    assert median_pitch[0] > 1.5 and median_pitch[-1] < -22.0
    assert (np.diff(median_pitch) < 0).all()


def test_real_labels_match_their_scans(kitti_sequence):
    for scan in SCANS[:3]:
        points = read_kitti_scan(kitti_sequence / "velodyne" / f"{scan}.bin")
        labels = read_kitti_labels(kitti_sequence / "labels" / f"{scan}.label", len(points))
        assert labels.dtype == np.uint32 and labels.shape == (len(points),)
        assert 40 in np.unique(labels & 0xFFFF)  # road


def test_rig_reports_too_many_rings():
    # 70 laps of azimuth 0..350 deg: RIG must find 70 rings and say so.
    theta = np.radians(np.tile(np.arange(0, 360, 10.0), 70))
    points = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=1)
    report = ring_indices(points, max_rings=64)
    assert report.num_rings == 70
    assert report.problems(64, 2180) == ["70 rings, the sensor has 64"]


def test_azimuth_range():
    theta = azimuth_deg(np.array([[1.0, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [1, -1e-9, 0]]))
    np.testing.assert_allclose(theta[:4], [0, 90, 180, 270], atol=1e-5)
    assert 0.0 <= theta[4] < 360.0


def test_empty_scan_file(tmp_path):
    path = tmp_path / "empty.bin"
    path.write_bytes(b"")
    with pytest.raises(DataError, match=r"empty\.bin: the scan has no points"):
        read_kitti_scan(path)


def test_nan_and_inf_points(tmp_path):
    points = np.zeros((5, 4), dtype=np.float32)
    points[1, 0] = np.nan
    points[3, 2] = np.inf
    path = tmp_path / "bad.bin"
    points.tofile(path)
    with pytest.raises(DataError, match=r"bad\.bin: 2 points are NaN or inf \(first at index 1\)"):
        read_kitti_scan(path)
    with pytest.raises(DataError, match="no points"):
        check_points(np.zeros((0, 4)), "array")


def test_scan_size_not_a_multiple_of_16_bytes(tmp_path):
    path = tmp_path / "truncated.bin"
    path.write_bytes(np.zeros(9, dtype=np.float32).tobytes())  # 36 bytes
    with pytest.raises(DataError, match=r"truncated\.bin: size 36 bytes is not a multiple of 16"):
        read_kitti_scan(path)


def test_label_file_of_the_wrong_length(tmp_path, kitti_sequence):
    points = read_kitti_scan(kitti_sequence / "velodyne" / "000000.bin")
    path = tmp_path / "short.label"
    np.zeros(len(points) - 1, dtype=np.uint32).tofile(path)
    with pytest.raises(DataError, match=rf"short\.label: {len(points) - 1} labels for a scan of {len(points)} points"):
        read_kitti_labels(path, len(points))
    odd = tmp_path / "odd.label"
    odd.write_bytes(b"\x00" * 7)
    with pytest.raises(DataError, match=r"odd\.label: size 7 bytes is not a multiple of 4"):
        read_kitti_labels(odd)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(DataError, match=r"nothere\.bin: no such file"):
        read_kitti_scan(tmp_path / "nothere.bin")


def test_sequence_side_files(kitti_sequence):
    calib = read_calib(kitti_sequence / "calib.txt")
    assert calib["Tr"].shape == (4, 4)
    poses = lidar_poses(read_poses(kitti_sequence / "poses.txt"), calib["Tr"])
    times = read_times(kitti_sequence / "times.txt")
    assert poses.shape == (4541, 4, 4) and times.shape == (4541,)
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-6)
    # In the LiDAR frame the car drives along +x: the first second is mostly forward motion.
    step = np.linalg.inv(poses[0]) @ poses[10]
    assert step[0, 3] > 5.0 and abs(step[1, 3]) < 0.5 and abs(step[2, 3]) < 0.5


def test_broken_side_files(tmp_path):
    calib = tmp_path / "calib.txt"
    calib.write_text("P0: 1 2 3\n")
    with pytest.raises(DataError, match=r"calib\.txt:1: P0 has 3 values, expected 12"):
        read_calib(calib)
    poses = tmp_path / "poses.txt"
    poses.write_text("1 0 0 0 0 1 0 0\n")
    with pytest.raises(DataError, match=r"poses\.txt: 8 columns per pose, expected 12"):
        read_poses(poses)
    times = tmp_path / "times.txt"
    times.write_text("0.0\n0.1\n0.1\n")
    with pytest.raises(DataError, match=r"times\.txt: timestamps are not strictly increasing"):
        read_times(times)


def test_nuscenes_scan_and_its_rings(nuscenes_scan):
    points, ring = read_nuscenes_scan(nuscenes_scan)
    assert points.shape == (34688, 4) and ring.shape == (34688,)
    assert ring.min() == 0 and ring.max() == 31
