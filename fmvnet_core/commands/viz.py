"""``fmvnet viz SCAN --out DIR``: PNG range images of one scan, like the paper's Fig. 1.

Writes ``sp_range.png``, ``su_range.png`` and ``su_knni_range.png`` (range colour-mapped, near =
bright, empty pixels black) and, with ``--labels``, the same three as ``*_labels.png`` in the
dataset's class colours, plus ``overview.png`` stacking them all. Rows are repeated
``--row-scale`` times so the 64-row images are easy to look at.

The two projections lay columns out differently, each as its source defines it: SP
(RangeNet++) puts the forward direction in the middle with yaw decreasing to the right;
SU++ (Eq. (7)) starts at azimuth 0 (forward) on the left, increasing to the right.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..config import dataset_config
from ..errors import UsageError
from ..projection.pipeline import PipelineConfig
from ..projection.range_image import RangeImage
from ..projection.views import range_images
from ..scan.readers import read_kitti_labels, read_kitti_scan, read_nuscenes_scan
from ..scan.rings import checked_ring_indices
from ..support.images import label_colors, range_colors, write_png
from ..support.outputs import make_folder


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scan", help="KITTI velodyne .bin scan, or a nuScenes .pcd.bin (with rings)")
    parser.add_argument("--labels", help="SemanticKITTI .label file of the scan")
    parser.add_argument("--out", required=True, help="folder for the PNGs (created)")
    parser.add_argument("--dataset", help="config/datasets/<name>.yaml (default: from the file name)")
    parser.add_argument("--width", type=int, help="image width (default: the sensor's)")
    parser.add_argument("--row-scale", type=int, default=4, help="repeat each row this many times")


def _read(scan_path: Path, dataset: str | None) -> tuple[str, np.ndarray, np.ndarray | None]:
    if scan_path.name.endswith(".pcd.bin"):
        points, ring = read_nuscenes_scan(scan_path)
        return dataset or "nuscenes", points, ring
    return dataset or "semantickitti", read_kitti_scan(scan_path), None


def render(
    points: np.ndarray,
    ring_index: np.ndarray | None,
    labels: np.ndarray | None,
    dataset: str,
    width: int | None = None,
) -> dict[str, RangeImage]:
    """The three range images of Fig. 1 (:func:`~fmvnet_core.projection.views.range_images`): SP,
    SU++ and SU++ with the dataset's KNNI (window and variant of :meth:`PipelineConfig.from_dataset`:
    KNNI-A 3); rings from RIG where the scan has none."""
    sensor = dataset_config(dataset).sensor
    if ring_index is None:
        ring_index = checked_ring_indices(points, sensor.num_rings, sensor.max_ring_points).ring_index
    return range_images(points, ring_index, PipelineConfig.from_dataset(dataset, width), labels)


def run(args: argparse.Namespace) -> int:
    if args.row_scale < 1:
        raise UsageError(f"--row-scale must be >= 1, got {args.row_scale}")
    dataset, points, ring = _read(Path(args.scan), args.dataset)
    classes = dataset_config(dataset).classes
    labels = None
    if args.labels:
        labels = classes.to_train(read_kitti_labels(args.labels, len(points)))
    images = render(points, ring, labels, dataset, args.width)
    out = make_folder(args.out, "the --out folder")
    panels = []
    for name, image in images.items():
        kinds = [("range", range_colors(image))]
        if labels is not None:
            kinds.append(("labels", label_colors(image, classes.colors)))
        for kind, rgb in kinds:
            rgb = np.repeat(rgb, args.row_scale, axis=0)
            path = write_png(out / f"{name}_{kind}.png", rgb)
            print(path)
            panels.extend([rgb, np.full((args.row_scale * 2, rgb.shape[1], 3), 255, np.uint8)])
    print(write_png(out / "overview.png", np.concatenate(panels[:-1], axis=0)))
    return 0
