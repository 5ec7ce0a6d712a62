"""``fmvnet eval``: per-class IoU and mIoU (eq:miou) of predictions against ground truth.

Dispatch on the first argument:

* a **bag folder** (has ``metadata.yaml``): ``fmvnet eval LABELLED_BAG`` compares, scan by scan
  (matched by header stamp), the ground truth ``label`` field of the input clouds (raw
  SemanticKITTI ids, as ``fmvnet kitti2bag`` writes them) with the predicted ``label`` field
  (train ids) of the labelled clouds (``fmvnet replay`` / the node's ``~/output/labels``, told
  apart by their ``confidence`` field). ``fmvnet eval TRUTH_BAG PREDICTION_BAG`` takes them
  from two bags.
* a **checkpoint or ONNX model** with a dataset folder: ``fmvnet eval MODEL DATA [--scans A-B]``
  (``fmvnet_core.commands.eval_model``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


from ..bags import BagError, read_clouds, resolve_cloud_topic
from ..config import dataset_config
from ..metrics import ConfusionMatrix
from ..readers import DataError
from ..engine import PRECISION_CHOICES
from .eval_model import run_model


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", type=Path, help="labelled bag folder, or a checkpoint (.pt) / ONNX model (.onnx)")
    parser.add_argument("data", type=Path, nargs="?", help="with a model: the dataset folder; with a bag: a second bag holding the predictions")
    parser.add_argument("--scans", help="with a model: inclusive scan range A-B")
    parser.add_argument("--dataset", default="semantickitti", help="class map of the ground truth (default semantickitti)")
    parser.add_argument("--truth-topic", help="bag topic with the ground-truth label field (default: found)")
    parser.add_argument("--prediction-topic", help="bag topic with the predicted label field (default: found)")
    parser.add_argument("--json", action="store_true", help="print the scores as JSON")
    parser.add_argument("--providers", nargs="+", default=None,
                        help="with an ONNX model: execution providers in order (default auto: TensorRT, CUDA, OpenVINO, CPU)")
    parser.add_argument("--precision", choices=PRECISION_CHOICES, default="auto",
                        help="with an ONNX model: inference precision (default auto, as the node)")
    parser.add_argument("--setting", help="with a model: input setting, e.g. su_sk_knni (default: from the model and the data)")


def is_bag(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").is_file()


def _holds(bag: Path, topic: str, wanted: str) -> bool:
    """Whether some cloud of ``topic`` has ground truth (``label``, no ``confidence``) or
    predictions (``label`` and ``confidence``); unlabelled scans may come first."""
    for cloud in read_clouds(bag, topic):
        names = cloud.cloud.dtype.names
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
        if truth.stamp_ns not in predictions or "label" not in truth.cloud.dtype.names:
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


def run_bag(args: argparse.Namespace) -> int:
    prediction_bag = args.data if args.data is not None else args.source
    if not is_bag(prediction_bag):
        print(f"fmvnet eval: {prediction_bag} is not a bag folder (no metadata.yaml)", file=sys.stderr)
        return 1
    try:
        matrix, scans = evaluate_bags(args.source, prediction_bag, args.dataset, args.truth_topic, args.prediction_topic)
    except (BagError, DataError) as err:
        print(f"fmvnet eval: {err}", file=sys.stderr)
        return 1
    names = dataset_config(args.dataset).classes.names
    if args.json:
        print(json.dumps({"scans": scans, **matrix.scores(names)}, indent=2))
    else:
        print(f"{scans} scans, {int(matrix.counts.sum())} labelled points")
        print(matrix.table(names))
    return 0


def run(args: argparse.Namespace) -> int:
    if is_bag(args.source):
        return run_bag(args)
    return run_model(args)
