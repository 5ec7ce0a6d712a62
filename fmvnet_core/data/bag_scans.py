"""Dataset scans as the clouds of ``fmvnet kitti2bag`` bags: :class:`~fmvnet_core.data.bags.BagScan`
with x, y, z, intensity, ``ring`` from RIG (Alg. 1), ``time`` from the azimuth and, where labels
exist, the raw ``label``; used by ``fmvnet kitti2bag``, ``fmvnet demo``, ``fmvnet bench`` and
``fmvnet_ros.benchmarks.node_stages``.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from numpy.lib.recfunctions import repack_fields

from ..config import SensorProfile, dataset_config
from ..datasets.semantickitti import SemanticKittiSequence
from ..errors import DataError
from ..scan.readers import read_nuscenes_scan
from ..scan.ring_order import top_first_rows
from ..scan.rings import checked_ring_indices
from ..scan.skew import KITTI_SWEEP, skew_sequence_scan, sweep_fraction
from .bags import BagScan, scan_cloud, stamp_to_ns

#: nuScenes sweep files end in ``__<microseconds since the epoch>.pcd.bin``.
_NUSCENES_STAMP = re.compile(r"__(\d{16})\.pcd\.bin$")


def sweep_time(points: np.ndarray, sensor: SensorProfile) -> np.ndarray:
    """(N,) float32 seconds from the first firing of the sweep, from the azimuth (Eq. (5)).

    For a skewed scan the azimuths of the stored (deskewed) points are used, as in
    :func:`fmvnet_core.scan.skew.skew_sequence_scan`. nuScenes sweeps get the same convention; it
    is not verified against nuScenes' own timing.
    """
    return (sweep_fraction(points, KITTI_SWEEP) * sensor.scan_period_s).astype(np.float32)


def kitti_scans(sequence: SemanticKittiSequence, sensor: SensorProfile, time_offset: float, skew: bool) -> Iterator[BagScan]:
    """The selected scans of a sequence as :class:`BagScan` (read lazily, one at a time)."""
    poses = sequence.poses_lidar
    times = sequence.times
    if skew and (poses is None or times is None):
        raise DataError(f"{sequence.path}: --skew needs poses.txt, calib.txt and times.txt")
    for index in range(len(sequence)):
        scan = sequence[index]
        number = sequence.scan_number(index)
        source = str(sequence.scan_path(index))
        points = scan.points
        if skew:
            assert poses is not None and times is not None
            points = skew_sequence_scan(points, poses, times, number, sensor.scan_period_s)
        # RIG needs the stored (sensor) order
        ring = checked_ring_indices(scan.points, sensor.num_rings, sensor.max_ring_points, source).ring_index
        seconds = scan.stamp if scan.stamp is not None else number * sensor.scan_period_s  # times.txt
        yield BagScan(
            stamp_ns=stamp_to_ns(time_offset + seconds),
            points=points,
            ring_index=ring,
            time=sweep_time(scan.points, sensor),
            labels=scan.labels,
            pose=poses[number] if poses is not None else None,
        )


def nuscenes_scan(path: Path, sensor: SensorProfile, time_offset: float) -> BagScan:
    """A nuScenes sweep as one :class:`BagScan`, stamped from its file name when it has one;
    its bottom-first rings become top-first rows, as the dataset adapter gives them."""
    points, stored = read_nuscenes_scan(path)
    ring = top_first_rows(points, stored, sensor.num_rings, str(path))
    match = _NUSCENES_STAMP.search(path.name)
    stamp_ns = int(match.group(1)) * 1000 if match else stamp_to_ns(time_offset)
    return BagScan(stamp_ns=stamp_ns, points=points, ring_index=ring, time=sweep_time(points, sensor))


def kitti_clouds(path: Path, scans: str | None, with_ring: bool = True) -> list[tuple[int, np.ndarray]]:
    """(stamp ns, structured cloud) of real scans in the ``fmvnet kitti2bag`` layout (x, y, z,
    intensity, time, ring from RIG), stamped from ``times.txt``; ``with_ring=False``: without the
    ring field, as a driver that gives none publishes them (the node then runs RIG itself)."""
    sequence = SemanticKittiSequence(path, scans)
    sensor = dataset_config(sequence.dataset).sensor
    clouds = [
        (scan.stamp_ns, scan_cloud(scan.points, scan.ring_index, scan.time))
        for scan in kitti_scans(sequence, sensor, 0.0, skew=False)
    ]
    if with_ring:
        return clouds
    return [(stamp, repack_fields(cloud[["x", "y", "z", "intensity", "time"]])) for stamp, cloud in clouds]
