"""Per-point evaluation of any predictor over dataset scans (numpy; torch only for a checkpoint).

The predictor maps a (6, H, W) network input to ((H, W) labels, (H, W) confidences): a torch
model (``trainer.torch_predictor``) or an ONNX model (``InferenceEngine.run``);
:func:`load_model` opens either file as one, for ``fmvnet eval`` and the pseudo-labels. Every
scan goes through the same :class:`~fmvnet_core.projection.pipeline.Pipeline` as at run time —
projection, KNNI, network input, then back to *all* points of the scan through the config's
post-processing (NLA by default) — so the IoU is over points, as in the paper (Eq. (13)), not
over pixels.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..config import dataset_config
from ..datasets import Scan, ScanSequence
from ..errors import DataError
from ..evaluation.metrics import ConfusionMatrix
from ..inference.engine import InferenceEngine
from ..projection.pipeline import Pipeline, PipelineConfig
from .setting import Setting, can_skew, parse_setting, scan_points

Predictor = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def predict_scan(
    sequence: ScanSequence, index: int, setting: Setting, pipeline: Pipeline, predict: Predictor
) -> tuple[Scan, np.ndarray]:
    """Scan ``index`` of ``sequence`` and the train id ``predict`` gives each of its points through
    the pipeline: projection, KNNI, network, then the config's post-processing (NLA)."""
    scan, points = scan_points(sequence, index, setting)
    # Without stored rings the pipeline runs RIG (Alg. 1) on the points in sensor order.
    prepared = pipeline.preprocess(points, scan.ring_index)
    label_image, confidence_image = predict(prepared.tensor)
    labels, _ = pipeline.postprocess(prepared, label_image, confidence_image)
    return scan, labels


def evaluate_sequences(
    sequences: list[ScanSequence],
    setting: str,
    pipeline_config: PipelineConfig,
    predict: Predictor,
    num_classes: int,
    shard: tuple[int, int] = (0, 1),
    on_scan: Callable[[str, ConfusionMatrix], None] | None = None,
) -> ConfusionMatrix:
    """Confusion matrix of ``predict`` over the labelled scans (scan k of all goes to rank k % world)."""
    parsed = parse_setting(setting)
    pipeline = Pipeline(pipeline_config)
    matrix = ConfusionMatrix(num_classes)
    rank, world = shard
    position = 0
    for sequence in sequences:
        classes = dataset_config(sequence.dataset).classes
        for index in range(len(sequence)):
            position += 1
            if (position - 1) % world != rank:
                continue
            scan, labels = predict_scan(sequence, index, parsed, pipeline, predict)
            if scan.labels is None:
                raise DataError(f"{sequence.dataset} scan {scan.scan_id}: no labels to evaluate against")
            scan_matrix = ConfusionMatrix(num_classes)
            scan_matrix.update(classes.to_train(scan.labels), labels)
            matrix.counts += scan_matrix.counts
            if on_scan is not None:
                on_scan(scan.scan_id, scan_matrix)
    return matrix


def default_setting(config: PipelineConfig, sequence: ScanSequence) -> str:
    """The setting the models here are trained in: skewed (``*_sk``) where the scans can be
    (poses and times, or the simulator's true raw sweeps), else as stored."""
    name = ("su" if config.projection == "su++" else "sp") + ("_sk" if can_skew(sequence) else "_dsk")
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

    from ..inference.export import load_checkpoint
    from .trainer import torch_predictor

    model, info = load_checkpoint(path)
    predictor = torch_predictor(model, torch.device("cpu"))
    return predictor, PipelineConfig.from_dict(info["pipeline"]), info["dataset"], f"{path.name}: {info['arch']} step {info.get('step')}"
