"""SemanticKITTI / KITTI odometry sequences: ``sequences/NN/{velodyne,labels}/*``, calib, poses, times."""

from __future__ import annotations

from functools import cached_property
from pathlib import Path

import numpy as np

from ..errors import DataError
from ..scan.readers import (
    lidar_poses,
    read_calib,
    read_kitti_labels,
    read_kitti_scan,
    read_poses,
    read_times,
)
from . import Scan, parse_scan_range


class SemanticKittiSequence:
    """One sequence folder. Labels, poses, calib and times are optional, as in KITTI's test split."""

    dataset = "semantickitti"

    def __init__(self, path: str | Path, scans: str | None = None, option: str = "--scans"):
        """``scans``: an ``"A-B"`` range (:func:`parse_scan_range`; ``option`` names its source)."""
        self.path = Path(path)
        velodyne = self.path / "velodyne"
        if not velodyne.is_dir():
            raise DataError(f"{self.path}: not a KITTI sequence folder (no velodyne/)")
        available = sorted(p.stem for p in velodyne.glob("*.bin"))
        if not available:
            raise DataError(f"{velodyne}: no .bin scans")
        numbers = [int(s) for s in available]
        self._scan_ids = [available[i] for i in parse_scan_range(scans, numbers, option)]

    @property
    def scan_ids(self) -> list[str]:
        return self._scan_ids

    def __len__(self) -> int:
        return len(self._scan_ids)

    def scan_number(self, index: int) -> int:
        """Index into the sequence's poses/times of the ``index``-th selected scan."""
        return int(self._scan_ids[index])

    def scan_path(self, index: int) -> Path:
        return self.path / "velodyne" / f"{self._scan_ids[index]}.bin"

    def label_path(self, index: int) -> Path:
        return self.path / "labels" / f"{self._scan_ids[index]}.label"

    def source_files(self, index: int) -> list[Path]:
        """The scan, its labels and the sequence's calib, poses and times, where present."""
        files = [self.scan_path(index), self.label_path(index)]
        files += [self.path / name for name in ("calib.txt", "poses.txt", "times.txt")]
        return [f for f in files if f.is_file()]

    def __getitem__(self, index: int) -> Scan:
        points = read_kitti_scan(self.scan_path(index))
        label_path = self.label_path(index)
        labels = read_kitti_labels(label_path, len(points)) if label_path.is_file() else None
        times = self.times
        stamp = float(times[self.scan_number(index)]) if times is not None else None
        return Scan(scan_id=self._scan_ids[index], points=points, ring_index=None, labels=labels, stamp=stamp)

    @cached_property
    def calib(self) -> dict[str, np.ndarray] | None:
        path = self.path / "calib.txt"
        return read_calib(path) if path.is_file() else None

    @cached_property
    def times(self) -> np.ndarray | None:
        path = self.path / "times.txt"
        return read_times(path) if path.is_file() else None

    @cached_property
    def poses_lidar(self) -> np.ndarray | None:
        """(M, 4, 4) LiDAR-frame poses (velo of scan i -> velo of scan 0), from poses.txt and Tr."""
        path = self.path / "poses.txt"
        if not path.is_file() or self.calib is None:
            return None
        return lidar_poses(read_poses(path), self.calib["Tr"])
