"""``fmvnet eval``: per-class IoU and mIoU (Eq. (13)) of predictions against ground truth.

Dispatch on the first argument:

* a **bag folder** (has ``metadata.yaml``): ``fmvnet eval LABELLED_BAG`` compares, scan by scan
  (matched by header stamp), the ground truth ``label`` field of the input clouds (raw
  SemanticKITTI ids, as ``fmvnet kitti2bag`` writes them) with the predicted ``label`` field
  (train ids) of the labelled clouds (``fmvnet replay`` / the node's ``~/output/labels``, told
  apart by their ``confidence`` field). ``fmvnet eval TRUTH_BAG PREDICTION_BAG`` takes them
  from two bags.
* a **checkpoint or ONNX model** with a dataset folder: ``fmvnet eval MODEL DATA [--scans A-B]
  [--setting S]`` scores it per point (scan -> pipeline -> model -> NLA -> points). The model
  says how its images are made (checkpoint ``pipeline`` / ONNX metadata); the dataset, and so
  the class map, is the model's. ``--setting`` picks the input setting; by default SU++/SP and
  KNNI follow the model and the scans are skewed (``*_sk``) when the folder has poses and times
  (SemanticKITTI), as the models here are trained, else used as stored. An ONNX model runs
  through ``fmvnet_core.inference.engine.InferenceEngine`` (no torch); a checkpoint through torch.
  ``fmvnet eval MODEL --simulated 2000-2007`` scores it on simulated streets of those seeds
  (``fmvnet_core.datasets.simulated``, one sweep each), exact ground truth that no real
  recording has; held-out seeds are ones no training config lists.

The library side is :mod:`fmvnet_core.evaluation.scoring` (bags) and
:mod:`fmvnet_core.training.evaluate` (models).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..config import dataset_config
from ..data.bags import BagError
from ..datasets.registry import open_folder
from ..datasets.simulated import SimulatedSequence, parse_seed_range
from ..errors import DataError, UsageError
from ..evaluation.metrics import ConfusionMatrix
from ..evaluation.scoring import evaluate_bags, is_bag
from ..inference.precision import PRECISION_CHOICES
from ..training.evaluate import default_setting, evaluate_sequences, load_model
from ..training.setting import parse_setting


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
    parser.add_argument("--simulated", metavar="SEEDS",
                        help="with a model and no DATA: simulator seeds A-B (one sweep each) instead of a dataset folder")


def run_bag(args: argparse.Namespace) -> int:
    prediction_bag = args.data if args.data is not None else args.source
    if not is_bag(prediction_bag):
        raise BagError(f"{prediction_bag} is not a bag folder (no metadata.yaml)")
    matrix, scans = evaluate_bags(args.source, prediction_bag, args.dataset, args.truth_topic, args.prediction_topic)
    names = dataset_config(args.dataset).classes.names
    if args.json:
        print(json.dumps({"scans": scans, **matrix.scores(names)}, indent=2))
    else:
        print(f"{scans} scans, {int(matrix.counts.sum())} labelled points")
        print(matrix.table(names))
    return 0


def _simulated(dataset: str, seeds: str) -> SimulatedSequence:
    if dataset != SimulatedSequence.dataset:
        raise DataError(f"--simulated: the simulator labels {SimulatedSequence.dataset} classes; the model has {dataset}'s")
    return SimulatedSequence(parse_seed_range(seeds, "--simulated"), option="--simulated")


def run_model(args: argparse.Namespace) -> int:
    if (args.data is None) == (args.simulated is None):
        raise UsageError("a model needs a dataset folder or --simulated SEEDS, not both: "
                         "fmvnet eval MODEL DATA [--scans A-B] | fmvnet eval MODEL --simulated A-B")
    predict, config, dataset, description = load_model(args.source, args.providers, args.precision)
    sequence = (open_folder(dataset, args.data, args.scans) if args.data is not None
                else _simulated(dataset, args.simulated))
    source = args.data if args.data is not None else f"simulated seeds {args.simulated}"
    setting = getattr(args, "setting", None) or default_setting(config, sequence)
    parsed = parse_setting(setting)
    if parsed.projection != config.projection or parsed.knni != (config.knni_variant != "none"):
        raise DataError(f"--setting {setting}: the model was made for {config.projection}, KNNI {config.knni_variant}")
    names = dataset_config(dataset).classes.names

    def on_scan(scan_id: str, matrix: ConfusionMatrix) -> None:
        if not args.json:
            print(f"scan {scan_id}: mIoU {100 * matrix.miou():.2f} % (present classes {100 * matrix.miou(True):.2f} %), "
                  f"accuracy {100 * matrix.accuracy():.2f} %", flush=True)

    matrix = evaluate_sequences([sequence], setting, config, predict, len(names), on_scan=on_scan)
    if args.json:
        print(json.dumps({
            "model": str(args.source), "model_run": description, "data": str(source), "scans": list(sequence.scan_ids), "setting": setting,
            **matrix.scores(names),
        }, indent=2))
    else:
        print(f"{description}; {len(sequence)} scans of {source} ({setting}, {config.height}x{config.width}, "
              f"{config.postprocess}); {int(matrix.counts.sum())} labelled points")
        print(matrix.table(names))
    return 0


def run(args: argparse.Namespace) -> int:
    if is_bag(args.source):
        return run_bag(args)
    return run_model(args)
