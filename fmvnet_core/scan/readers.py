"""Readers for the on-disk formats of SemanticKITTI / KITTI odometry and nuScenes.

Each reader checks what it reads and raises :class:`DataError` naming the file and the
problem; none of them returns a partly valid array.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from ..errors import DataError


def check_point_shape(points: np.ndarray, source: str) -> None:
    """An (N, C >= 3) array of points with N > 0 (values not looked at)."""
    if not isinstance(points, np.ndarray) or points.ndim != 2 or points.shape[1] < 3:
        raise DataError(f"{source}: expected an (N, >=3) point array, got shape {getattr(points, 'shape', None)}")
    if points.shape[0] == 0:
        raise DataError(f"{source}: the scan has no points")


def check_points(points: np.ndarray, source: str) -> np.ndarray:
    """Validate an (N, C >= 3) float array of points: non-empty and finite."""
    check_point_shape(points, source)
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise DataError(f"{source}: {int(bad.sum())} points are NaN or inf (first at index {first})")
    return points


def _read_float32_records(path: Path, columns: int) -> np.ndarray:
    path = Path(path)
    try:
        raw = np.fromfile(path, dtype="<f4")
    except FileNotFoundError as err:
        raise DataError(f"{path}: no such file") from err
    record = 4 * columns
    if raw.size % columns:
        raise DataError(
            f"{path}: size {raw.size * 4} bytes is not a multiple of {record} "
            f"({columns} float32 per point)"
        )
    return check_points(raw.reshape(-1, columns), str(path))


def read_kitti_scan(path: str | Path) -> np.ndarray:
    """A KITTI ``velodyne/*.bin`` scan: (N, 4) float32 x, y, z, remission, in sensor order."""
    return _read_float32_records(Path(path), 4)


def read_kitti_labels(path: str | Path, num_points: int | None = None) -> np.ndarray:
    """A SemanticKITTI ``labels/*.label`` file: (N,) uint32, low 16 bits class, high 16 instance."""
    path = Path(path)
    try:
        raw = np.fromfile(path, dtype="<u4")
    except FileNotFoundError as err:
        raise DataError(f"{path}: no such file") from err
    if path.stat().st_size % 4:
        raise DataError(f"{path}: size {path.stat().st_size} bytes is not a multiple of 4 (uint32)")
    if num_points is not None and raw.size != num_points:
        raise DataError(f"{path}: {raw.size} labels for a scan of {num_points} points")
    return raw


def read_nuscenes_scan(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """A nuScenes ``LIDAR_TOP/*.pcd.bin``: ((N, 4) float32 x, y, z, intensity; (N,) ring index)."""
    records = _read_float32_records(Path(path), 5)
    ring = records[:, 4]
    if (ring < 0).any() or (ring != np.round(ring)).any():
        raise DataError(f"{path}: the ring column holds values that are not non-negative integers")
    return np.ascontiguousarray(records[:, :4]), ring.astype(np.int32)


def read_calib(path: str | Path) -> dict[str, np.ndarray]:
    """KITTI ``calib.txt``: each key -> its matrix; ``Tr`` (velo -> cam0) as a 4x4 homogeneous."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such file")
    calib: dict[str, np.ndarray] = {}
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        key, _, values = line.partition(":")
        try:
            numbers = np.array([float(v) for v in values.split()])
        except ValueError as err:
            raise DataError(f"{path}:{lineno}: not a list of numbers") from err
        if numbers.size != 12:
            raise DataError(f"{path}:{lineno}: {key} has {numbers.size} values, expected 12")
        matrix = np.eye(4)
        matrix[:3, :4] = numbers.reshape(3, 4)
        calib[key.strip()] = matrix
    if "Tr" not in calib:
        raise DataError(f"{path}: no Tr (velodyne -> camera) entry")
    return calib


def _numbers(path: Path, ndmin: Literal[1, 2], what: str) -> np.ndarray:
    """The float64 numbers of a whitespace-separated text file, or a :class:`DataError` naming it."""
    if not path.is_file():
        raise DataError(f"{path}: no such file")
    try:
        return np.loadtxt(path, ndmin=ndmin, dtype=np.float64)
    except ValueError as err:
        raise DataError(f"{path}: not a {what} of numbers: {err}") from err


def read_poses(path: str | Path) -> np.ndarray:
    """SemanticKITTI / KITTI ``poses.txt``: (M, 4, 4) camera-frame poses (cam0 of scan i -> world)."""
    path = Path(path)
    values = _numbers(path, 2, "table")
    if values.shape[1] != 12:
        raise DataError(f"{path}: {values.shape[1]} columns per pose, expected 12 (3x4 row-major)")
    poses = np.tile(np.eye(4), (len(values), 1, 1))
    poses[:, :3, :4] = values.reshape(-1, 3, 4)
    return poses


def read_times(path: str | Path) -> np.ndarray:
    """KITTI ``times.txt``: (M,) float64 seconds since the start of the sequence."""
    path = Path(path)
    times = _numbers(path, 1, "column")
    if (np.diff(times) <= 0).any():
        raise DataError(f"{path}: timestamps are not strictly increasing")
    return times


def lidar_poses(poses_cam: np.ndarray, tr_velo_to_cam: np.ndarray) -> np.ndarray:
    """Camera-frame poses -> LiDAR-frame poses: ``Tr^-1 @ P_cam @ Tr`` (velo of scan i -> velo of scan 0)."""
    return np.linalg.inv(tr_velo_to_cam) @ poses_cam @ tr_velo_to_cam
