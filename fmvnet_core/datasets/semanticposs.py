"""SemanticPOSS sequences: the SemanticKITTI layout plus ``tag/*.tag`` files that give the rings.

Layout (as distributed by the SemanticPOSS authors)::

    sequences/NN/velodyne/XXXXXX.bin   float32 x, y, z, remission (N, 4)
    sequences/NN/labels/XXXXXX.label   uint32, low 16 bits semantic class (SemanticKITTI format)
    sequences/NN/tag/XXXXXX.tag        one byte (0/1) per cell of the Pandora's 40 x 1800 grid

Tag format assumed here: ``rings * width`` bytes (40 * 1800 = 72,000 for the Pandora-40), cell
``(ring, column)`` at byte ``ring * width + column``, ring 0 the top laser. A byte is 1 where the
laser fired a valid return; the points of the ``.bin`` file are exactly those cells, in the same
row-major order. So the ring of the k-th point is the row of the k-th set byte. A tag file whose
set-byte count differs from the point count is rejected (the assumption would be wrong for it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import dataset_config
from ..errors import DataError
from . import Scan
from .semantickitti import SemanticKittiSequence


def read_poss_rings(path: str | Path, num_points: int, num_rings: int, width: int) -> np.ndarray:
    """Ring index (N,) int32 of each point from a SemanticPOSS ``.tag`` file (format above)."""
    path = Path(path)
    try:
        tag = np.fromfile(path, dtype=np.uint8)
    except FileNotFoundError as err:
        raise DataError(f"{path}: no such tag file") from err
    if tag.size != num_rings * width:
        raise DataError(f"{path}: {tag.size} bytes, expected {num_rings} x {width} = {num_rings * width}")
    if tag.max(initial=0) > 1:
        raise DataError(f"{path}: tag bytes must be 0 or 1, found {int(tag.max())}")
    cells = np.flatnonzero(tag)
    if cells.size != num_points:
        raise DataError(f"{path}: {cells.size} set cells for a scan of {num_points} points")
    return (cells // width).astype(np.int32)


class SemanticPossSequence(SemanticKittiSequence):
    """One SemanticPOSS sequence folder; scans carry the ring index read from their tag file."""

    dataset = "semanticposs"

    def tag_path(self, index: int) -> Path:
        return self.path / "tag" / f"{self.scan_ids[index]}.tag"

    def source_files(self, index: int) -> list[Path]:
        tag = self.tag_path(index)
        return super().source_files(index) + ([tag] if tag.is_file() else [])

    def __getitem__(self, index: int) -> Scan:
        scan = super().__getitem__(index)
        sensor = dataset_config(self.dataset).sensor
        rings = read_poss_rings(self.tag_path(index), len(scan.points), sensor.num_rings, sensor.width)
        return Scan(scan.scan_id, scan.points, rings, scan.labels, scan.stamp)
