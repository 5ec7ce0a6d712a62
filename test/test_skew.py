"""Skewing deskewed scans (fmvnet_core.scan.skew): hand-computed cases, exact inverse, real seq 00."""

import numpy as np
import pytest

from fmvnet_core.config import SweepConvention, sensor_profile
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.errors import DataError
from fmvnet_core.evaluation.metrics import k_ratio
from fmvnet_core.projection.projection import scan_unfolding
from fmvnet_core.scan.lie import so3_exp
from fmvnet_core.scan.rings import ring_indices
from fmvnet_core.scan.skew import (
    KITTI_SWEEP,
    constant_velocity,
    deskew,
    relative_time_from_azimuth,
    relative_time_from_field,
    sequence_velocities,
    skew,
    skew_sequence_scan,
)

PERIOD = sensor_profile("hdl64e").scan_period_s


def pose(yaw: float, t) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = so3_exp(np.array([0.0, 0.0, yaw]))
    out[:3, 3] = t
    return out


def test_kitti_sweep_times_by_azimuth():
    # Clockwise from the back, deskewed to the forward-facing mid-sweep instant.
    points = np.array([[-10.0, 1e-6, 0], [0, 10, 0], [10, 0, 0], [0, -10, 0], [-10, -1e-6, 0]])
    rel = relative_time_from_azimuth(points, 0.1)
    np.testing.assert_allclose(rel, [-0.05, -0.025, 0.0, 0.025, 0.05], atol=1e-7)
    # The paper's printed alpha = theta / 360 from time 0 (counter-clockwise from the front).
    paper = SweepConvention(clockwise=False, start_azimuth_deg=0.0, reference_fraction=0.0)
    np.testing.assert_allclose(relative_time_from_azimuth(points[1:4], 0.1, paper), [0.025, 0.0, 0.075], atol=1e-7)
    np.testing.assert_allclose(relative_time_from_field(np.array([0.0, 0.05, 0.1]), 0.1), [-0.05, 0.0, 0.05])
    with pytest.raises(DataError, match="NaN or inf"):
        relative_time_from_field(np.array([0.0, np.nan]), 0.1)
    with pytest.raises(ValueError, match="scan_period must be > 0"):
        relative_time_from_azimuth(points, 0.0)


def test_constant_velocity_hand_computed():
    # Previous interval: 1 m forward and 0.02 rad left in 0.1 s, seen from a rotated world frame.
    prev2 = pose(0.7, [3.0, -2.0, 0.5])
    step = pose(0.02, [1.0, 0.0, 0.0])
    prev1 = prev2 @ step
    angular, linear = constant_velocity(prev2, prev1, 0.1)
    np.testing.assert_allclose(angular, [0.0, 0.0, 0.2], atol=1e-12)
    np.testing.assert_allclose(linear, [10.0, 0.0, 0.0], atol=1e-12)  # in the sensor frame
    with pytest.raises(ValueError, match="dt must be > 0"):
        constant_velocity(prev2, prev1, 0.0)


def test_sequence_velocities_pick_the_two_previous_poses():
    poses = np.stack([pose(0.01 * i * i, [i * i, 0, 0]) for i in range(5)])  # accelerating
    times = np.arange(5) * 0.1
    for index, first in [(0, 0), (1, 0), (2, 0), (3, 1), (4, 2)]:
        expected = constant_velocity(poses[first], poses[first + 1], 0.1)
        got = sequence_velocities(poses, times, index)
        np.testing.assert_allclose(got[0], expected[0])
        np.testing.assert_allclose(got[1], expected[1])
    with pytest.raises(DataError, match="need >= 2 poses"):
        sequence_velocities(poses[:1], times[:1], 0)
    with pytest.raises(DataError, match="scan 5 outside the 5 poses"):
        sequence_velocities(poses, times, 5)


def test_skew_hand_computed():
    points = np.array([[10.0, 0.0, 0.0, 0.3], [0.0, 5.0, 1.0, 0.7]], dtype=np.float32)
    rel = np.array([0.05, -0.05])
    # Pure translation: p* = p - s v.
    moved = skew(points, rel, np.zeros(3), np.array([10.0, 0.0, 0.0]))
    np.testing.assert_allclose(moved, [[9.5, 0, 0, 0.3], [0.5, 5, 1, 0.7]], atol=1e-6)
    # Pure yaw at 1 rad/s: p* = Rz(-s) p.
    turned = skew(points, rel, np.array([0.0, 0.0, 1.0]), np.zeros(3))
    c, s = np.cos(0.05), np.sin(0.05)
    np.testing.assert_allclose(turned[0, :3], [10 * c, -10 * s, 0], atol=1e-5)
    np.testing.assert_allclose(turned[1, :3], [-5 * s, 5 * c, 1], atol=1e-5)  # Rz(+0.05)
    assert moved.dtype == np.float32 and (turned[:, 3] == points[:, 3]).all()
    with pytest.raises(ValueError, match="1 times for 2 points"):
        skew(points, rel[:1], np.zeros(3), np.zeros(3))


def test_skew_equals_eq_raw_point_with_the_matrix_exponential_about_any_axis():
    rng = np.random.default_rng(5)
    points = rng.uniform(-50, 50, size=(500, 4))
    rel = rng.uniform(-0.05, 0.05, size=500)
    angular, linear = np.array([0.4, -0.9, 2.0]), np.array([12.0, 1.5, -0.4])
    expected = np.stack([so3_exp(s * angular).T @ (p[:3] - s * linear) for p, s in zip(points, rel)])
    np.testing.assert_allclose(skew(points, rel, angular, linear)[:, :3], expected, rtol=0, atol=1e-12)
    expected = np.stack([so3_exp(s * angular) @ p[:3] + s * linear for p, s in zip(points, rel)])
    np.testing.assert_allclose(deskew(points, rel, angular, linear)[:, :3], expected, rtol=0, atol=1e-12)


def test_deskew_is_the_exact_inverse_of_skew():
    rng = np.random.default_rng(3)
    points = rng.uniform(-80, 80, size=(20000, 4))
    rel = rng.uniform(-0.05, 0.05, size=20000)
    angular, linear = np.array([0.1, -0.2, 1.5]), np.array([25.0, -3.0, 0.5])
    skewed = skew(points, rel, angular, linear)
    assert np.abs(skewed[:, :3] - points[:, :3]).max() > 1.0  # it moved the points
    np.testing.assert_allclose(deskew(skewed, rel, angular, linear), points, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(skewed[:, 3], points[:, 3])


@pytest.fixture(scope="module")
def sequence(kitti_sequence):
    return SemanticKittiSequence(kitti_sequence)


def test_real_scans_skew_by_plausible_amounts(sequence):
    poses, times = sequence.poses_lidar, sequence.times
    for index in range(len(sequence)):
        points = sequence[index].points
        angular, linear = sequence_velocities(poses, times, index)
        speed = np.linalg.norm(linear)
        assert 5.0 < speed < 8.0  # seq 00 starts at ~6.5-7 m/s, driving forward (+x)
        assert linear[0] > 0.95 * speed
        assert np.degrees(np.linalg.norm(angular)) < 5.0  # deg/s: nearly straight
        skewed = skew_sequence_scan(points, poses, times, index, PERIOD)
        shift = np.linalg.norm(skewed[:, :3] - points[:, :3], axis=1)
        # At most half a sweep of travel, plus the little rotation of far points.
        assert 0.5 * speed * PERIOD * 0.9 < shift.max() < 0.5 * speed * PERIOD + 0.1
        assert 0.1 < np.median(shift) < 0.25
        rel = relative_time_from_azimuth(points, PERIOD)
        np.testing.assert_allclose(deskew(skewed, rel, angular, linear), points, atol=2e-5)


def test_kitti_convention_keeps_the_most_pixels(sequence):
    """The measurement behind KITTI_SWEEP (see fmvnet_core.scan.skew): SU++ K_ratio at 64x2048 on
    seq 00 is higher after skewing with KITTI_SWEEP than for the scans as stored (DSK), and the
    paper's literal theta/360-from-time-0 convention is worse than not skewing at all."""
    paper = SweepConvention(clockwise=False, start_azimuth_deg=0.0, reference_fraction=0.0)
    poses, times = sequence.poses_lidar, sequence.times
    for index in range(len(sequence)):
        points = sequence[index].points
        ring = ring_indices(points).ring_index

        def kept(p):
            return k_ratio(scan_unfolding(p, ring, 64, 2048))

        sk = kept(skew_sequence_scan(points, poses, times, index, PERIOD, KITTI_SWEEP))
        dsk = kept(points)
        literal = kept(skew_sequence_scan(points, poses, times, index, PERIOD, paper))
        assert sk > dsk + 0.006 > literal + 0.006
