"""Skewing the "deskewing" scans (Sec. IV-B, Eqs. (1)-(6)).

SemanticKITTI scans are motion-compensated ("deskewed"): every point is expressed in the
sensor frame of one reference instant of the sweep. Skewing re-applies the sensor motion
during the sweep under the constant-velocity model, so that each point goes back to the
sensor frame of its own firing time and SU++ no longer folds points onto each other at the
seam of the sweep.

Motion model. With the sensor pose at time ``s`` (seconds from the reference instant) equal
to ``(Exp(s * phi), s * v)`` in the reference frame, a deskewed point is ``p = Exp(s phi) p* + s v``
and the raw point is Eq. (6), ``p* = Exp(s phi)^-1 (p - s v)``. ``phi`` and ``v`` come
from the two previous LiDAR-frame poses (Eq. (1), Eq. (3),
Eq. (4)).

Time convention of SemanticKITTI: :data:`KITTI_SWEEP`, clockwise from behind the car,
deskewed to the mid-sweep pose (kiss-icp's KITTI convention too). The paper's literal
``alpha = theta / 360`` from time 0 makes scans *worse* than not skewing at all; how the
convention was established from the data is in ``docs/measurements.md``. Within each ring
KITTI *stores* points by increasing atan2 azimuth from 0 deg (see ``rings.py``), which is
therefore not their firing order.
"""

from __future__ import annotations

import numpy as np

from ..config import SweepConvention, dataset_config
from ..errors import ConfigError, DataError
from ..support.compiled import kernel
from .lie import so3_log


#: SemanticKITTI / KITTI odometry (``sweep:`` in config/datasets/semantickitti.yaml): clockwise
#: from the back, deskewed to the mid-sweep (forward-facing, camera-trigger) pose.
def _kitti_sweep() -> SweepConvention:
    sweep = dataset_config("semantickitti").sweep
    if sweep is None:
        raise ConfigError("config/datasets/semantickitti.yaml: no sweep convention (sweep:)")
    return sweep


KITTI_SWEEP = _kitti_sweep()


def sweep_fraction(points: np.ndarray, convention: SweepConvention = KITTI_SWEEP) -> np.ndarray:
    """Fraction of the sweep in [0, 1) at which each point's azimuth is fired (Eq. (5))."""
    theta = np.degrees(np.arctan2(points[:, 1], points[:, 0]), dtype=np.float64)
    offset = convention.start_azimuth_deg - theta if convention.clockwise else theta - convention.start_azimuth_deg
    return np.mod(offset, 360.0) / 360.0


def relative_time_from_azimuth(
    points: np.ndarray, scan_period: float, convention: SweepConvention = KITTI_SWEEP
) -> np.ndarray:
    """(N,) seconds from the reference instant, from each point's azimuth (Eq. (5)).

    The paper's ``alpha = theta / 360`` is a fraction of the sweep; it is multiplied by the
    scan period and shifted so that 0 is the instant the deskewed scan refers to.
    """
    if scan_period <= 0:
        raise ValueError(f"relative_time_from_azimuth: scan_period must be > 0, got {scan_period}")
    return (sweep_fraction(points, convention) - convention.reference_fraction) * scan_period


def relative_time_from_field(
    point_time: np.ndarray, scan_period: float, convention: SweepConvention = KITTI_SWEEP
) -> np.ndarray:
    """(N,) seconds from the reference instant, from a per-point time field (seconds since sweep start).

    For sensors that stamp each point (Ouster ``t``, Velodyne ``time``) this replaces the
    azimuth estimate of Eq. (5).
    """
    point_time = np.asarray(point_time, dtype=np.float64)
    if not np.isfinite(point_time).all():
        raise DataError("relative_time_from_field: the per-point time field holds NaN or inf")
    return point_time - convention.reference_fraction * scan_period


def constant_velocity(
    pose_prev2: np.ndarray, pose_prev1: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Angular (rad/s) and translational (m/s) velocity of the constant-velocity model.

    Eq. (1): ``zeta = zeta_{t-2}^-1 zeta_{t-1}``; Eq. (3):
    ``phi = Log(R_{t-2}^T R_{t-1}) / dt``; Eq. (4):
    ``v = R_{t-2}^T (t_{t-1} - t_{t-2}) / dt``. Poses are LiDAR-frame 4x4 (sensor -> world);
    the velocities are expressed in the sensor frame.
    """
    if dt <= 0:
        raise ValueError(f"constant_velocity: dt must be > 0, got {dt}")
    r2, t2 = pose_prev2[:3, :3], pose_prev2[:3, 3]
    r1, t1 = pose_prev1[:3, :3], pose_prev1[:3, 3]
    angular = so3_log(r2.T @ r1) / dt
    linear = r2.T @ (t1 - t2) / dt
    return angular, linear


def sequence_velocities(
    poses_lidar: np.ndarray, times: np.ndarray, index: int
) -> tuple[np.ndarray, np.ndarray]:
    """Velocities for scan ``index`` of a sequence from poses ``index-2`` and ``index-1``.

    Scans 0 and 1 have no two previous poses; they use the first available pair (0, 1),
    i.e. they assume the motion of the first interval held already during them. ``dt`` is
    the real time between the two poses (``times``), not the nominal scan period.
    """
    if len(poses_lidar) < 2 or len(times) != len(poses_lidar):
        raise DataError(
            f"sequence_velocities: need >= 2 poses and one time per pose, got "
            f"{len(poses_lidar)} poses and {len(times)} times"
        )
    if not 0 <= index < len(poses_lidar):
        raise DataError(f"sequence_velocities: scan {index} outside the {len(poses_lidar)} poses")
    first = max(index - 2, 0)
    second = first + 1
    return constant_velocity(poses_lidar[first], poses_lidar[second], float(times[second] - times[first]))


@kernel
def _rotate_about_axis(
    points: np.ndarray,
    cos_angle: np.ndarray,
    sin_angle: np.ndarray,
    rel_time: np.ndarray,
    axis: np.ndarray,
    linear_velocity: np.ndarray,
    inverse: bool,
    out: np.ndarray,
) -> None:
    """out[:, :3] = Exp(s phi) p + s v, or with ``inverse`` Exp(s phi)^-1 (p - s v), per point.

    Every point turns about the same unit ``axis`` (phi / |phi|) by its own angle s |phi|, so
    Exp is Rodrigues' formula on the vector, R q = q cos a + (k x q) sin a + k (k . q)(1 - cos a),
    with no 3x3 matrix per point; the inverse turns by -a.
    """
    kx, ky, kz = axis[0], axis[1], axis[2]
    for i in range(points.shape[0]):
        s = rel_time[i]
        x, y, z = np.float64(points[i, 0]), np.float64(points[i, 1]), np.float64(points[i, 2])
        sin_a = sin_angle[i]
        if inverse:
            x -= s * linear_velocity[0]
            y -= s * linear_velocity[1]
            z -= s * linear_velocity[2]
            sin_a = -sin_a
        cos_a = cos_angle[i]
        along = (kx * x + ky * y + kz * z) * (1.0 - cos_a)
        rx = x * cos_a + (ky * z - kz * y) * sin_a + kx * along
        ry = y * cos_a + (kz * x - kx * z) * sin_a + ky * along
        rz = z * cos_a + (kx * y - ky * x) * sin_a + kz * along
        if not inverse:
            rx += s * linear_velocity[0]
            ry += s * linear_velocity[1]
            rz += s * linear_velocity[2]
        out[i, 0], out[i, 1], out[i, 2] = rx, ry, rz


def _moved(
    points: np.ndarray, rel_time: np.ndarray, angular_velocity: np.ndarray, linear_velocity: np.ndarray,
    inverse: bool, who: str,
) -> np.ndarray:
    if len(rel_time) != len(points):
        raise ValueError(f"{who}: {len(rel_time)} times for {len(points)} points")
    rel_time = np.asarray(rel_time, dtype=np.float64)
    angular_velocity = np.asarray(angular_velocity, dtype=np.float64)
    speed = float(np.linalg.norm(angular_velocity))
    axis = angular_velocity / speed if speed > 0 else np.array([0.0, 0.0, 1.0])
    angle = rel_time * speed
    out = points.copy()
    _rotate_about_axis(points, np.cos(angle), np.sin(angle), rel_time, axis,
                       np.asarray(linear_velocity, dtype=np.float64), inverse, out)
    return out


def skew(
    points: np.ndarray,
    rel_time: np.ndarray,
    angular_velocity: np.ndarray,
    linear_velocity: np.ndarray,
) -> np.ndarray:
    """Eq. (6): ``p* = Exp(s phi)^-1 (p - s v)`` for every point; extra columns kept.

    ``rel_time`` is seconds from the reference instant (:func:`relative_time_from_azimuth`).
    Returns an array of the input's dtype and shape.
    """
    return _moved(points, rel_time, angular_velocity, linear_velocity, True, "skew")


def deskew(
    points: np.ndarray,
    rel_time: np.ndarray,
    angular_velocity: np.ndarray,
    linear_velocity: np.ndarray,
) -> np.ndarray:
    """Inverse of :func:`skew` (motion compensation): ``p = Exp(s phi) p* + s v``; extra columns kept."""
    return _moved(points, rel_time, angular_velocity, linear_velocity, False, "deskew")


def skew_sequence_scan(
    points: np.ndarray,
    poses_lidar: np.ndarray,
    times: np.ndarray,
    index: int,
    scan_period: float,
    convention: SweepConvention = KITTI_SWEEP,
) -> np.ndarray:
    """Skew scan ``index`` of a deskewed sequence (SU++ "+SK"): velocities from the poses,
    per-point times from the azimuths of the deskewed points."""
    angular, linear = sequence_velocities(poses_lidar, times, index)
    rel_time = relative_time_from_azimuth(points, scan_period, convention)
    return skew(points, rel_time, angular, linear)
