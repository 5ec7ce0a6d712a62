"""``fmvnet eval MODEL DATA [--scans A-B] [--setting S]``: a checkpoint (.pt) or ONNX model
scored on a labelled dataset folder, per point (scan -> pipeline -> model -> NLA -> points).

The model says how its images are made (checkpoint ``pipeline`` / ONNX metadata); the
dataset, and so the class map, is the model's. ``--setting`` picks the input setting; by
default SU++/SP and KNNI follow the model and the scans are skewed (``*_sk``) when the folder
has poses and times (SemanticKITTI), as the models here are trained, else used as stored.
An ONNX model runs through ``fmvnet_core.engine.InferenceEngine`` (no torch); a checkpoint
through torch.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..config import dataset_config
from ..datasets import ScanSequence
from ..datasets.registry import open_folder
from ..engine import InferenceEngine, ModelError
from ..metrics import ConfusionMatrix
from ..pipeline import PipelineConfig
from ..readers import DataError
from ..training.evaluate import Predictor, evaluate_sequences
from ..training.setting import parse_setting


def default_setting(config: PipelineConfig, sequence: ScanSequence) -> str:
    skewable = getattr(sequence, "poses_lidar", None) is not None and getattr(sequence, "times", None) is not None
    name = ("su" if config.projection == "su++" else "sp") + ("_sk" if skewable else "_dsk")
    return name + ("_knni" if config.knni_variant != "none" else "")


def load_model(
    path: Path, providers: list[str] | None = None, precision: str = "auto"
) -> tuple[Predictor, PipelineConfig, str, str]:
    """(predictor, pipeline config, dataset name, description) of a checkpoint or ONNX file;
    ``providers`` and ``precision`` are the ONNX engine's (a checkpoint runs in torch fp32)."""
    if path.suffix == ".onnx":
        engine = InferenceEngine(path, providers, precision=precision)
        meta = engine.metadata
        return engine.run, engine.pipeline_config, meta.dataset, (
            f"{path.name}: {meta.architecture} ({meta.precision} file) on {engine.provider} in {engine.precision}")
    # torch only for checkpoints; the ONNX path above runs without it.
    import torch

    from ..export import load_checkpoint
    from ..training.trainer import torch_predictor

    model, info = load_checkpoint(path)
    predictor = torch_predictor(model, torch.device("cpu"))
    return predictor, PipelineConfig.from_dict(info["pipeline"]), info["dataset"], f"{path.name}: {info['arch']} step {info.get('step')}"


def run_model(args: argparse.Namespace) -> int:
    if args.data is None:
        print("fmvnet eval: a model needs a dataset folder: fmvnet eval MODEL DATA [--scans A-B]", file=sys.stderr)
        return 2
    try:
        predict, config, dataset, description = load_model(args.source, args.providers, args.precision)
        sequence = open_folder(dataset, args.data, args.scans)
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
    except (DataError, ModelError, ValueError) as err:
        print(f"fmvnet eval: {err}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps({
            "model": str(args.source), "model_run": description, "data": str(args.data), "scans": list(sequence.scan_ids), "setting": setting,
            **matrix.scores(names),
        }, indent=2))
    else:
        print(f"{description}; {len(sequence)} scans of {args.data} ({setting}, {config.height}x{config.width}, "
              f"{config.postprocess}); {int(matrix.counts.sum())} labelled points")
        print(matrix.table(names))
    return 0
