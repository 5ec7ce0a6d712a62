"""The LiDAR simulator (fmvnet_core.simulation.simulator): exact ground truth for skewing and RIG."""

import numpy as np
import pytest

from fmvnet_core.config import dataset_config, sensor_profile
from fmvnet_core.evaluation.metrics import k_ratio, skew_mse
from fmvnet_core.projection.projection import scan_unfolding
from fmvnet_core.scan.rings import azimuth_deg, ring_indices
from fmvnet_core.scan.skew import (
    constant_velocity,
    deskew,
    relative_time_from_azimuth,
    sequence_velocities,
    skew,
    skew_sequence_scan,
)
from fmvnet_core.simulation.simulator import SensorModel, simulate_sequence

SPEED, YAW_RATE = 10.0, 0.3  # m/s, rad/s: a brisk left turn
PERIOD = sensor_profile("hdl64e").scan_period_s
CLASSES = dataset_config("semantickitti").classes
THINGS = ("car", "truck", "other-vehicle", "person", "bicyclist", "bicycle", "motorcycle", "motorcyclist")


@pytest.fixture(scope="module")
def turning():
    return simulate_sequence(3, seed=7, speed_mps=SPEED, yaw_rate=YAW_RATE)


@pytest.fixture(scope="module")
def straight():
    return simulate_sequence(1, seed=7, speed_mps=SPEED, yaw_rate=0.0)


def poses_and_times(scans):
    return np.stack([s.pose for s in scans]), np.array([s.stamp for s in scans])


def test_deterministic_for_a_seed(straight):
    again = simulate_sequence(1, seed=7, speed_mps=SPEED, yaw_rate=0.0)[0]
    other = simulate_sequence(1, seed=8, speed_mps=SPEED, yaw_rate=0.0)[0]
    np.testing.assert_array_equal(again.raw_points, straight[0].raw_points)
    np.testing.assert_array_equal(again.labels_raw, straight[0].labels_raw)
    assert len(other.raw_points) != len(straight[0].raw_points) or not np.array_equal(
        other.raw_points, straight[0].raw_points
    )


def test_scan_layout_is_kittis(turning):
    sensor = SensorModel()
    for scan in turning:
        n = len(scan.raw_points)
        assert 100_000 < n < 64 * sensor.firings_per_ring
        assert scan.raw_points.dtype == np.float32 and scan.raw_points.shape == (n, 4)
        assert scan.deskewed_points.shape == (n, 4) and scan.labels_raw.dtype == np.uint32
        # Ring by ring from the highest beam, each ring by increasing azimuth.
        assert (np.diff(scan.ring_index) >= 0).all() and scan.ring_index[0] == 0
        same_ring = np.diff(scan.ring_index) == 0
        assert (np.diff(azimuth_deg(scan.raw_points).astype(np.float64))[same_ring] > 0).all()
        pitch = np.degrees(np.arcsin(scan.raw_points[:, 2] / np.linalg.norm(scan.raw_points[:, :3], axis=1)))
        np.testing.assert_allclose(pitch, sensor.elevations_deg[scan.ring_index], atol=1e-3)
        rng = np.linalg.norm(scan.raw_points[:, :3], axis=1)
        assert rng.min() > sensor.min_range_m - 0.1 and rng.max() < sensor.max_range_m + 0.1
        assert 0.0 <= scan.raw_points[:, 3].min() and scan.raw_points[:, 3].max() <= 0.99
        np.testing.assert_array_equal(scan.raw_points[:, 3], scan.deskewed_points[:, 3])


def test_firing_times_follow_the_kitti_sweep(turning):
    for scan in turning:
        assert -PERIOD / 2 <= scan.rel_time.min() and scan.rel_time.max() < PERIOD / 2
        from_azimuth = relative_time_from_azimuth(scan.raw_points, PERIOD)
        gap = np.mod(from_azimuth - scan.rel_time + PERIOD / 2, PERIOD) - PERIOD / 2  # seam wrap
        assert np.abs(gap).max() < 1e-7


def test_rig_recovers_the_ring_index_exactly(turning):
    profile = sensor_profile("hdl64e")
    for scan in turning:
        for points in (scan.raw_points, scan.deskewed_points):
            report = ring_indices(points, max_rings=profile.num_rings)
            np.testing.assert_array_equal(report.ring_index, scan.ring_index)
            assert report.num_rings == 64
            assert report.problems(profile.num_rings, profile.max_ring_points) == []


def test_labels_are_semantickitti_classes(turning):
    scan = turning[0]
    train = scan.labels_train
    present = {CLASSES.names[i] for i in np.unique(train)}
    assert {"road", "sidewalk", "building", "vegetation", "trunk", "pole"} <= present
    assert "unlabeled" not in present
    np.testing.assert_array_equal(CLASSES.to_raw(train), scan.labels_raw & 0xFFFF)
    things = np.isin(train, [CLASSES.names.index(n) for n in THINGS])
    instance = scan.labels_raw >> 16
    assert (instance[things] > 0).all() and (instance[~things] == 0).all()
    # Ground classes lie on the cambered road, at most its cross fall (<= 3 % over a half
    # carriageway of < 10 m) below its datum 1.73 m under the level sensor, in both frames; the
    # sidewalk on its kerb (0.08-0.2 m above the datum), or on the kerb's face below it.
    height, fall = SensorModel().height_m, 0.3
    ground = np.isin(train, [CLASSES.names.index(n) for n in ("road", "parking", "other-ground", "terrain")])
    sidewalk = train == CLASSES.names.index("sidewalk")
    for points in (scan.raw_points, scan.deskewed_points):
        assert (points[ground, 2] < -height + 0.03).all() and (points[ground, 2] > -height - fall - 0.03).all()
        assert np.ptp(points[ground, 2]) > 0.03  # not a flat plane
        assert (points[sidewalk, 2] > -height - fall - 0.03).all() and (points[sidewalk, 2] < -height + 0.23).all()
        assert np.median(points[sidewalk, 2]) > -height + 0.07


def test_poses_follow_the_motion(turning):
    poses, times = poses_and_times(turning)
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(np.diff(times), PERIOD)
    angular, linear = constant_velocity(poses[0], poses[1], PERIOD)
    np.testing.assert_allclose(angular, [0, 0, YAW_RATE], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(linear), SPEED, rtol=1e-3)  # chord of the arc


def test_deskewed_twin_is_the_raw_scan_moved_by_the_true_motion(straight):
    # Driving straight, the constant-velocity model is the true motion: exact up to float32.
    scan = straight[0]
    twin = deskew(scan.raw_points, scan.rel_time, np.zeros(3), np.array([SPEED, 0.0, 0.0]))
    np.testing.assert_allclose(twin, scan.deskewed_points, atol=2e-5)


def test_deskew_of_skew_reproduces_the_raw_scan(turning):
    scan = turning[2]
    angular, linear = sequence_velocities(*poses_and_times(turning), 2)
    back = deskew(skew(scan.raw_points, scan.rel_time, angular, linear), scan.rel_time, angular, linear)
    np.testing.assert_allclose(back, scan.raw_points, rtol=0, atol=1e-5)


def test_skewing_recovers_the_raw_scan(turning):
    """Table IV on simulated data: SK (skew the deskewed twin with velocities
    estimated from the poses, times from the azimuths) vs DSK (the twin as is), both
    against the raw scan. Measured (seed 7, 10 m/s, 0.3 rad/s, scan 2), MSE in m^2:
    SK x 2.8e-5 y 2.4e-5 r 9.9e-6; DSK x 9.1e-2 y 1.0e-2 r 4.6e-2; z 0 (level sensor)."""
    poses, times = poses_and_times(turning)
    scan = turning[2]
    skewed = skew_sequence_scan(scan.deskewed_points, poses, times, 2, PERIOD)
    sk = skew_mse(skewed, scan.raw_points)
    dsk = skew_mse(scan.deskewed_points, scan.raw_points)
    for axis in ("x", "y", "r"):
        assert sk[axis] < 1e-4
        assert dsk[axis] > 300 * sk[axis]
    assert dsk["x"] > 1e-2 and dsk["r"] > 1e-2


def test_skewing_restores_the_kept_points(turning):
    poses, times = poses_and_times(turning)
    scan = turning[2]

    def kept(points):
        return k_ratio(scan_unfolding(points, scan.ring_index, 64, 2048))

    raw = kept(scan.raw_points)
    sk = kept(skew_sequence_scan(scan.deskewed_points, poses, times, 2, PERIOD))
    dsk = kept(scan.deskewed_points)
    assert abs(sk - raw) < 0.002 and sk > dsk + 0.01
