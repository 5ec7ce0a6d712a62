"""Helpers shared by the bag, replay, bench and demo tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fmvnet_core.data.bags import BagScan, write_scan_bag
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence

from ros_helpers import export_random_model

#: Range-image width of the test models: small, so CPU inference stays well under a second.
TEST_WIDTH = 256


def random_model(tmp_path_factory, kitti_sequence: Path, width: int = TEST_WIDTH) -> Path:
    """A random-init Fast FMVNet at 64 x ``width``, exported once per test session (all modules)."""
    root = tmp_path_factory.getbasetemp()
    path = root / f"fast_fmvnet_64x{width}.onnx"
    if not path.is_file():
        scan = SemanticKittiSequence(kitti_sequence, "0-0")[0]
        export_random_model(path, "semantickitti", 64, width, [scan.points], [None])
    return path


def tiny_scan_bag(out: Path, num_scans: int = 2, num_points: int = 64) -> Path:
    """A small kitti2bag-layout bag (x, y, z, intensity, time, ring on /velodyne_points) of
    seeded random points: for tests of how bags are read and written, not of what is in them."""
    rng = np.random.default_rng(0)
    scans = [
        BagScan(
            stamp_ns=(index + 1) * 100_000_000,
            points=rng.uniform(-20, 20, (num_points, 4)).astype(np.float32),
            ring_index=rng.integers(0, 64, num_points),
            time=np.zeros(num_points, np.float32),
        )
        for index in range(num_scans)
    ]
    write_scan_bag(out, scans)
    return out
