"""``fmvnet kitti2bag``: a KITTI / SemanticKITTI sequence (or a nuScenes sweep) -> rosbag2 bag.

Unlike the usual KITTI converters, the clouds carry what ring-based methods need:

* ``x, y, z, intensity`` float32 (intensity named so, in the dataset's own scale),
* ``ring`` uint16 from RIG (Alg. 1, :func:`fmvnet_core.rings.ring_indices`; nuScenes stores it),
* ``time`` float32, seconds from the start of the sweep, from the azimuth (eq:relative_timestamp
  under :data:`fmvnet_core.skew.KITTI_SWEEP`: clockwise from behind the car; the header stamp,
  from ``times.txt``, is the mid-sweep instant, ``time == scan_period / 2``),
* ``label`` uint16, the raw SemanticKITTI class (low 16 bits of the .label file), when labels exist.

Stamps are ``times.txt + --time-offset`` (default :data:`fmvnet_core.bags.DEFAULT_EPOCH_S`,
2011-10-03T00:00:00Z, so stamps are not in 1970); ``/tf`` carries ``world -> FRAME`` from
``poses.txt`` through ``Tr`` and ``/tf_static`` ``FRAME -> camera`` (cam0, from ``Tr``).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Iterator

import numpy as np

from ..bags import DEFAULT_EPOCH_S, STORAGES, BagError, BagScan, stamp_to_ns, write_scan_bag
from ..config import SensorProfile, dataset_config
from ..datasets.semantickitti import SemanticKittiSequence
from ..progress import Progress
from ..readers import DataError, read_nuscenes_scan
from ..rings import checked_ring_indices
from ..skew import KITTI_SWEEP, skew_sequence_scan, sweep_fraction

#: nuScenes sweep files end in ``__<microseconds since the epoch>.pcd.bin``.
_NUSCENES_STAMP = re.compile(r"__(\d{16})\.pcd\.bin$")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", type=Path, help="KITTI sequence folder (velodyne/, labels/, calib.txt, poses.txt, times.txt), or with --nuscenes a LIDAR_TOP .pcd.bin file")
    parser.add_argument("out", type=Path, help="bag folder to create (must not exist)")
    parser.add_argument("--scans", help="inclusive scan range A-B (default: all)")
    parser.add_argument("--skew", action="store_true", help="write skewed (SK) scans: undo KITTI's motion compensation (needs poses)")
    parser.add_argument("--storage", choices=STORAGES, default="mcap", help="rosbag2 storage plugin (default mcap)")
    parser.add_argument("--topic", default="/velodyne_points", help="PointCloud2 topic (default /velodyne_points)")
    parser.add_argument("--frame", default="velodyne", help="frame_id of the clouds (default velodyne)")
    parser.add_argument("--world-frame", default="world", help="parent frame of the /tf poses (default world)")
    parser.add_argument("--time-offset", type=float, default=DEFAULT_EPOCH_S, help=f"seconds added to times.txt (default {DEFAULT_EPOCH_S:.0f} = 2011-10-03T00:00:00Z)")
    parser.add_argument("--nuscenes", action="store_true", help="SOURCE is a nuScenes LIDAR_TOP sweep (x, y, z, intensity, ring)")


def sweep_time(points: np.ndarray, sensor: SensorProfile) -> np.ndarray:
    """(N,) float32 seconds from the first firing of the sweep, from the azimuth (eq:relative_timestamp).

    For a skewed scan the azimuths of the stored (deskewed) points are used, as in
    :func:`fmvnet_core.skew.skew_sequence_scan`. nuScenes sweeps get the same convention; it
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
    """A nuScenes sweep as one :class:`BagScan`, stamped from its file name when it has one."""
    points, ring = read_nuscenes_scan(path)
    if ring.max() >= sensor.num_rings:
        raise DataError(f"{path}: ring {int(ring.max())} is beyond the {sensor.num_rings} rings of {sensor.name}")
    match = _NUSCENES_STAMP.search(path.name)
    stamp_ns = int(match.group(1)) * 1000 if match else stamp_to_ns(time_offset)
    return BagScan(stamp_ns=stamp_ns, points=points, ring_index=ring, time=sweep_time(points, sensor))


def convert(args: argparse.Namespace) -> int:
    """Write the bag; returns the number of clouds. Raises DataError / BagError on bad input."""
    if args.nuscenes:
        if args.skew or args.scans:
            raise DataError("--skew and --scans apply to KITTI sequences, not to a nuScenes sweep")
        sensor = dataset_config("nuscenes").sensor
        scans = [nuscenes_scan(args.source, sensor, args.time_offset)]
        static: list = []
    else:
        sequence = SemanticKittiSequence(args.source, args.scans)
        sensor = dataset_config(sequence.dataset).sensor
        scans = kitti_scans(sequence, sensor, args.time_offset, args.skew)
        calib = sequence.calib
        # Tr maps velodyne coordinates to cam0 coordinates, so cam0's pose in the LiDAR frame is Tr^-1.
        static = [(np.linalg.inv(calib["Tr"]), args.frame, "camera")] if calib is not None else []
    progress = Progress(len(scans) if args.nuscenes else len(sequence), f"kitti2bag {args.out.name}")
    return write_scan_bag(
        args.out,
        scans,
        topic=args.topic,
        frame_id=args.frame,
        world_frame=args.world_frame,
        static_transforms=static,
        storage=args.storage,
        on_scan=progress.update,
    )


def run(args: argparse.Namespace) -> int:
    try:
        count = convert(args)
    except (DataError, BagError) as err:
        print(f"fmvnet kitti2bag: {err}", file=sys.stderr)
        return 1
    print(f"wrote {count} clouds to {args.out} ({args.storage})")
    return 0
