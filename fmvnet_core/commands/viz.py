"""``fmvnet viz SCAN --out DIR``: PNG range images of one scan, like the paper's Fig. 1.

Writes ``sp_range.png``, ``su_range.png`` and ``su_knni_range.png`` (range colour-mapped, near =
bright, empty pixels black) and, with ``--labels``, the same three as ``*_labels.png`` in the
dataset's class colours, plus ``overview.png`` stacking them all above a legend of the classes
the scan holds. With ``--labels`` and ``--model`` (an ONNX model or checkpoint of the scan's
dataset), ``comparison.png``: ground truth | prediction | errors of the model's range image,
the scan's accuracy and mIoU over its points in the title, and the legend. Rows are repeated
``--row-scale`` times so the 64-row images are easy to look at.

The two projections lay columns out differently, each as its source defines it: SP
(RangeNet++) puts the forward direction in the middle with yaw decreasing to the right;
SU++ (Eq. (7)) starts at azimuth 0 (forward) on the left, increasing to the right.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..config import ClassMap, dataset_config
from ..errors import UsageError
from ..evaluation.metrics import ConfusionMatrix
from ..projection.pipeline import Pipeline, PipelineConfig
from ..projection.range_image import RangeImage
from ..projection.views import range_images
from ..scan.readers import read_kitti_labels, read_kitti_scan, read_nuscenes_scan
from ..scan.rings import checked_ring_indices
from ..support.images import comparison_panel, label_colors, legend, present_classes, range_colors, write_png
from ..support.outputs import make_folder
from ..training.evaluate import load_model


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scan", help="KITTI velodyne .bin scan, or a nuScenes .pcd.bin (with rings)")
    parser.add_argument("--labels", help="SemanticKITTI .label file of the scan")
    parser.add_argument("--model", help="with --labels: ONNX model (.onnx) or checkpoint (.pt) to compare with them")
    parser.add_argument("--out", required=True, help="folder for the PNGs (created)")
    parser.add_argument("--dataset", help="config/datasets/<name>.yaml (default: from the file name)")
    parser.add_argument("--width", type=int, help="image width (default: the sensor's)")
    parser.add_argument("--row-scale", type=int, default=4, help="repeat each row this many times")


def _read(scan_path: Path, dataset: str | None) -> tuple[str, np.ndarray, np.ndarray | None]:
    if scan_path.name.endswith(".pcd.bin"):
        points, ring = read_nuscenes_scan(scan_path)
        return dataset or "nuscenes", points, ring
    return dataset or "semantickitti", read_kitti_scan(scan_path), None


def _rings(points: np.ndarray, ring_index: np.ndarray | None, dataset: str) -> np.ndarray:
    """The scan's rings, from RIG where it has none."""
    if ring_index is not None:
        return ring_index
    sensor = dataset_config(dataset).sensor
    return checked_ring_indices(points, sensor.num_rings, sensor.max_ring_points).ring_index


def render(
    points: np.ndarray,
    ring_index: np.ndarray,
    labels: np.ndarray | None,
    dataset: str,
    width: int | None = None,
) -> dict[str, RangeImage]:
    """The three range images of Fig. 1 (:func:`~fmvnet_core.projection.views.range_images`): SP,
    SU++ and SU++ with the dataset's KNNI (window and variant of :meth:`PipelineConfig.from_dataset`:
    KNNI-A 3)."""
    return range_images(points, ring_index, PipelineConfig.from_dataset(dataset, width), labels)


def compare(model: Path, points: np.ndarray, ring_index: np.ndarray, labels: np.ndarray, dataset: str,
            classes: ClassMap, scan: str, row_scale: int) -> np.ndarray:
    """:func:`~fmvnet_core.support.images.comparison_panel` of ``model``'s labels of the scan
    (its pipeline: projection, KNNI, network, NLA) and the ground truth ``labels``, in the
    model's range image."""
    predict, config, model_dataset, _ = load_model(model)
    if model_dataset != dataset:
        raise UsageError(f"--model {model} labels {model_dataset} classes, the scan is {dataset}'s")
    pipeline = Pipeline(config)
    prepared = pipeline.preprocess(points, ring_index)
    predicted, _ = pipeline.postprocess(prepared, *predict(prepared.tensor))
    matrix = ConfusionMatrix(classes.num_classes)
    matrix.update(labels, predicted)
    view = "su" if config.projection == "su++" else "sp"
    truth_image = range_images(points, ring_index, config, labels, views=(view,))[view]
    predicted_image = range_images(points, ring_index, config, predicted, views=(view,))[view]
    assert truth_image.labels is not None and predicted_image.labels is not None  # labels were given
    return comparison_panel(truth_image.labels, predicted_image.labels, truth_image.mask, classes.colors, classes.names,
                            f"{scan}, {model.name}", matrix.accuracy(), matrix.miou(present_only=True), row_scale)


def run(args: argparse.Namespace) -> int:
    if args.row_scale < 1:
        raise UsageError(f"--row-scale must be >= 1, got {args.row_scale}")
    if args.model and not args.labels:
        raise UsageError("--model compares a model's labels with the scan's: it needs --labels")
    scan_path = Path(args.scan)
    dataset, points, ring = _read(scan_path, args.dataset)
    ring = _rings(points, ring, dataset)
    classes = dataset_config(dataset).classes
    labels = None
    if args.labels:
        labels = classes.to_train(read_kitti_labels(args.labels, len(points)))
    images = render(points, ring, labels, dataset, args.width)
    out = make_folder(args.out, "the --out folder")
    panels = []
    for name, image in images.items():
        kinds = [("range", range_colors(image.values[0], image.mask))]
        if image.labels is not None:
            kinds.append(("labels", label_colors(image.labels, image.mask, classes.colors)))
        for kind, rgb in kinds:
            rgb = np.repeat(rgb, args.row_scale, axis=0)
            path = write_png(out / f"{name}_{kind}.png", rgb)
            print(path)
            panels.extend([rgb, np.full((args.row_scale * 2, rgb.shape[1], 3), 255, np.uint8)])
    if labels is not None:
        panels.append(legend(present_classes(np.ones(len(labels), bool), labels), classes.colors, classes.names,
                             panels[0].shape[1]))
    print(write_png(out / "overview.png", np.concatenate(panels if labels is not None else panels[:-1], axis=0)))
    if args.model:
        assert labels is not None  # checked above
        panel = compare(Path(args.model), points, ring, labels, dataset, classes, scan_path.name, args.row_scale)
        print(write_png(out / "comparison.png", panel))
    return 0
