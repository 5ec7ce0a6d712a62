"""Helpers shared by the bag, replay, bench and demo tests."""

from __future__ import annotations

from pathlib import Path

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
