"""``fmvnet kitti2bag``: a KITTI / SemanticKITTI sequence (or a nuScenes sweep) -> rosbag2 bag.

Unlike the usual KITTI converters, the clouds carry what ring-based methods need:

* ``x, y, z, intensity`` float32 (intensity named so, in the dataset's own scale),
* ``ring`` uint16 from RIG (Alg. 1, :func:`fmvnet_core.scan.rings.ring_indices`; nuScenes stores it),
* ``time`` float32, seconds from the start of the sweep, from the azimuth (Eq. (5)
  under :data:`fmvnet_core.scan.skew.KITTI_SWEEP`: clockwise from behind the car; the header stamp,
  from ``times.txt``, is the mid-sweep instant, ``time == scan_period / 2``),
* ``label`` uint16, the raw SemanticKITTI class (low 16 bits of the .label file), when labels exist.

Stamps are ``times.txt + --time-offset`` (default :data:`fmvnet_core.data.bags.DEFAULT_EPOCH_S`,
2011-10-03T00:00:00Z, so stamps are not in 1970); a sequence without ``times.txt`` is stamped
``scan number x the sensor's scan period + --time-offset``, and the command says so. ``/tf`` carries ``world -> FRAME`` from
``poses.txt`` through ``Tr`` and ``/tf_static`` ``FRAME -> camera`` (cam0, from ``Tr``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ..config import dataset_config
from ..data.bag_scans import kitti_scans, nuscenes_scan
from ..data.bags import DEFAULT_EPOCH_S, STORAGES, BagScan, topic_name_problem, write_scan_bag
from ..datasets.semantickitti import SemanticKittiSequence
from ..errors import DataError, UsageError
from ..support.progress import Progress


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


def convert(args: argparse.Namespace) -> int:
    """Write the bag; returns the number of clouds. Raises DataError / BagError on bad input,
    OutputError when OUT cannot be written."""
    problem = topic_name_problem(args.topic)
    if problem is not None:
        raise DataError(f"--topic {args.topic!r} is not a valid topic name: {problem}")
    if args.nuscenes:
        if args.skew or args.scans:
            raise UsageError("--skew and --scans apply to KITTI sequences, not to a nuScenes sweep")
        sensor = dataset_config("nuscenes").sensor
        scans: Iterable[BagScan] = [nuscenes_scan(args.source, sensor, args.time_offset)]
        static: list[tuple[np.ndarray, str, str]] = []
    else:
        sequence = SemanticKittiSequence(args.source, args.scans)
        sensor = dataset_config(sequence.dataset).sensor
        scans = kitti_scans(sequence, sensor, args.time_offset, args.skew)
        if sequence.times is None:
            print(f"fmvnet kitti2bag: {sequence.path} has no times.txt: stamping scan N at N x {sensor.scan_period_s:g} s "
                  f"(the {sensor.name} scan period) + --time-offset", file=sys.stderr)
        calib = sequence.calib
        # Tr maps velodyne coordinates to cam0 coordinates, so cam0's pose in the LiDAR frame is Tr^-1.
        static = [(np.linalg.inv(calib["Tr"]), args.frame, "camera")] if calib is not None else []
    progress = Progress(1 if args.nuscenes else len(sequence), f"kitti2bag {args.out.name}")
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
    count = convert(args)
    print(f"wrote {count} clouds to {args.out} ({args.storage})")
    return 0
