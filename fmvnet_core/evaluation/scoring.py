"""Per-class IoU of labelled bags: what ``fmvnet eval`` scores when given bags.

:func:`evaluate_bags` compares a bag's ground truth (a ``label`` field) with the predictions
of a labelled bag (``label`` + ``confidence``, as ``fmvnet replay`` and the node write them),
scan by scan, matched by header stamp. Models are scored by
:func:`fmvnet_core.training.evaluate.evaluate_sequences` (training imports evaluation, never
the reverse).
"""

from __future__ import annotations

from pathlib import Path

from ..config import dataset_config
from ..data.bags import read_clouds, resolve_cloud_topic
from ..errors import DataError
from .metrics import ConfusionMatrix


def is_bag(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").is_file()


def _holds(bag: Path, topic: str, wanted: str) -> bool:
    """Whether some cloud of ``topic`` has ground truth (``label``, no ``confidence``) or
    predictions (``label`` and ``confidence``); unlabelled scans may come first."""
    for cloud in read_clouds(bag, topic):
        names = cloud.cloud.dtype.names or ()
        if "confidence" in names:
            return wanted == "prediction"  # a labelled-output topic: its clouds all look alike
        if "label" in names:
            return wanted == "truth"
    return False


def _find_topic(bag: Path, wanted: str, chosen: str | None) -> str:
    """``chosen``, else the only cloud topic holding ground truth or predictions (see :func:`_holds`)."""
    kind = "predicted labels (label + confidence fields)" if wanted == "prediction" else "ground-truth labels (a label field, no confidence)"
    return resolve_cloud_topic(bag, chosen, accept=lambda topic: _holds(bag, topic, wanted),
                               what=f"PointCloud2 topics with {kind}", option=f"--{wanted}-topic")


def evaluate_bags(truth_bag: Path, prediction_bag: Path, dataset: str, truth_topic: str | None = None,
                  prediction_topic: str | None = None) -> tuple[ConfusionMatrix, int]:
    """Confusion matrix over the scans present in both topics; returns it and the scan count."""
    classes = dataset_config(dataset).classes
    truth_topic = _find_topic(truth_bag, "truth", truth_topic)
    prediction_topic = _find_topic(prediction_bag, "prediction", prediction_topic)
    predictions = {c.stamp_ns: c.cloud["label"].copy() for c in read_clouds(prediction_bag, prediction_topic)}
    matrix = ConfusionMatrix(classes.num_classes)
    scans = 0
    for truth in read_clouds(truth_bag, truth_topic):
        if truth.stamp_ns not in predictions or "label" not in (truth.cloud.dtype.names or ()):
            continue  # a scan without a prediction, or without ground truth (KITTI scans 3-5 here)
        predicted = predictions[truth.stamp_ns]
        if len(predicted) != len(truth.cloud):
            raise DataError(
                f"scan stamped {truth.stamp_ns} ns: {len(truth.cloud)} ground-truth points on {truth_topic} but "
                f"{len(predicted)} predictions on {prediction_topic}"
            )
        matrix.update(classes.to_train(truth.cloud["label"]), predicted)
        scans += 1
    if scans == 0:
        raise DataError(f"no scan of {truth_topic} has a prediction with the same stamp on {prediction_topic}")
    return matrix, scans
