"""Export a trained (or, for tests, randomly initialised) FMVNet to a self-describing ONNX file.

Checkpoint format (written by ``fmvnet train``, read here) -- a ``torch.save`` dict::

    {
        "model": state_dict,            # FMVNet.state_dict(), aux heads included or not
        "arch": "fast_fmvnet",          # a name of fmvnet_core.models.ARCHITECTURES
        "stem": "fmvnet",               # optional, default "fmvnet"
        "num_classes": 20,
        "dataset": "semantickitti",     # config/datasets/<dataset>.yaml: class map and norms
        "pipeline": PipelineConfig.to_dict(),
        "epoch": 49, "step": 12345,
        "training_data": "SemanticKITTI sequences 00-07, 09, 10, 50 epochs",  # optional text
        ...                             # anything else (optimizer state, config) is ignored
    }

The exported graph (see ``fmvnet_core.inference.metadata``) takes ``range_image`` (B, 6, H, W) and returns
``label`` (argmax, int32), ``confidence`` (max softmax) and ``logits``; the metadata holds
everything the pipeline and the node need.

The export checks itself before the file appears (it is written to a temporary name and renamed
only on success): ``onnx.checker``, then ONNX Runtime against torch (:mod:`fmvnet_core.inference.verification`,
its thresholds per precision).
"""

from __future__ import annotations

import logging
import os
import tempfile
import warnings
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
from torch import nn

from fmvnet_core import __version__
from fmvnet_core.config import dataset_config
from fmvnet_core.errors import FmvnetError
from fmvnet_core.models import FMVNet, create_model
from fmvnet_core.projection.pipeline import PipelineConfig
from fmvnet_core.projection.range_image import INPUT_CHANNELS

from .metadata import INPUT_NAME, METADATA_KEY, OUTPUT_NAMES, ModelError, ModelMetadata
from .verification import THRESHOLDS, Verification, torch_logits, verify, verify_runtime_precisions

log = logging.getLogger(__name__)

OPSET = 17


class ExportError(FmvnetError, RuntimeError):
    """The exported graph is invalid or disagrees with torch beyond the precision's threshold."""


class InferenceGraph(nn.Module):
    """What is exported: logits plus in-graph argmax and max-softmax (cheaper than in numpy)."""

    def __init__(self, model: FMVNet) -> None:
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        logits = self.model(x)
        top, label = logits.max(dim=1)
        # max softmax = 1 / sum(exp(l - max)): no full softmax tensor needed
        confidence = 1.0 / torch.exp(logits - top[:, None]).sum(dim=1)
        return label.to(torch.int32), confidence, logits


def load_checkpoint(path: str | os.PathLike[str]) -> tuple[FMVNet, dict[str, Any]]:
    """The model (eval mode, no aux heads) and the other fields of a training checkpoint."""
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError as err:
        raise ModelError(f"checkpoint not found: {path}") from err
    except Exception as err:  # torch raises plain RuntimeError / UnpicklingError for bad files
        raise ModelError(f"{path}: not a torch checkpoint: {err}") from err
    missing = [k for k in ("model", "arch", "num_classes", "dataset") if k not in checkpoint]
    if missing:
        raise ModelError(f"{path}: checkpoint lacks {', '.join(missing)} (see fmvnet_core.inference.export docstring)")
    model = create_model(checkpoint["arch"], checkpoint["num_classes"], stem=checkpoint.get("stem", "fmvnet"),
                         aux_heads=False)
    state = {k: v for k, v in checkpoint["model"].items() if not k.startswith("aux_heads.")}
    model.load_state_dict(state)
    info = {k: v for k, v in checkpoint.items() if k != "model" and not k.startswith("optim")}
    return model.eval(), info


def build_metadata(
    arch: str,
    stem: str,
    dataset: str,
    pipeline: PipelineConfig,
    *,
    trained: bool,
    training_data: str,
    precision: str,
    dynamic_shape: bool,
    checkpoint: dict[str, Any] | None = None,
    sensor: str | None = None,
) -> ModelMetadata:
    """The metadata of a model of ``dataset``'s classes whose images ``pipeline`` makes, for the
    sensor profile ``sensor`` (default: the dataset's own sensor)."""
    config = dataset_config(dataset)
    classes = config.classes
    low, high = config.intensity_range
    return ModelMetadata(
        architecture=arch,
        stem=stem,
        dataset=dataset,
        num_classes=classes.num_classes,
        class_names=tuple(classes.names),
        colors=tuple(tuple(int(c) for c in rgb) for rgb in classes.colors),  # type: ignore[misc]  # (C, 3) colours
        raw_ids=tuple(int(r) for r in classes.raw_ids),
        input_means=tuple(float(m) for m in pipeline.normalization.means),
        input_stds=tuple(float(s) for s in pipeline.normalization.stds),
        pipeline=pipeline.to_dict(),
        trained=trained,
        training_data=training_data,
        precision=precision,
        dynamic_shape=dynamic_shape,
        fmvnet_version=__version__,
        checkpoint=dict(checkpoint or {}),
        sensor=config.sensor.name if sensor is None else sensor,
        intensity_range=(float(low), float(high)),
    )


class _CalibrationReader:
    """onnxruntime ``CalibrationDataReader`` over network inputs of real scans."""

    def __init__(self, tensors: list[np.ndarray]) -> None:
        self._items = iter([{INPUT_NAME: t[None]} for t in tensors])

    def get_next(self) -> dict[str, np.ndarray] | None:
        return next(self._items, None)


def _to_onnx(model: FMVNet, height: int, width: int, dynamic: bool, path: Path) -> None:
    dummy = torch.zeros(1, len(INPUT_CHANNELS), height, width)
    # A fixed-size model has a fixed batch of 1 as well (the engine runs one scan at a time):
    # OpenVINO compiles a dynamic batch dimension into slower kernels (docs/int8.md).
    image_axes = {0: "batch", 2: "height", 3: "width"} if dynamic else {}
    pixel_axes = {0: "batch", 1: "height", 2: "width"} if dynamic else {}
    axes = {INPUT_NAME: image_axes, "label": pixel_axes, "confidence": pixel_axes, "logits": image_axes}
    with warnings.catch_warnings():
        # the torch.export-based exporter needs onnxscript, which fmvnet does not depend on
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"torch\.onnx|fmvnet_core\.inference\.export")
        torch.onnx.export(
            InferenceGraph(model).eval(),
            (dummy,),
            str(path),
            dynamo=False,  # the TorchScript exporter: no onnxscript dependency
            opset_version=OPSET,
            input_names=[INPUT_NAME],
            output_names=list(OUTPUT_NAMES),
            dynamic_axes=axes,
            do_constant_folding=True,
        )


def _convert(fp32_path: Path, precision: str, calibration: list[np.ndarray] | None, workdir: Path) -> onnx.ModelProto:
    if precision == "fp32":
        return onnx.load(str(fp32_path))
    if precision == "fp16":
        from onnxruntime.transformers.float16 import convert_float_to_float16
        from onnxruntime.transformers.onnx_model import OnnxModel

        half = OnnxModel(convert_float_to_float16(onnx.load(str(fp32_path)), keep_io_types=True))
        half.topological_sort()  # the converter appends its io casts after their consumers
        converted: onnx.ModelProto = half.model
        return converted
    if precision == "int8":
        from onnxruntime.quantization import QuantFormat, QuantType, quantize_static
        from onnxruntime.quantization.shape_inference import quant_pre_process

        if not calibration:
            raise ExportError("int8 export needs calibration scans (--calib-scans)")
        prepared = workdir / "prepared.onnx"
        quant_pre_process(str(fp32_path), str(prepared), skip_symbolic_shape=True)
        quantized = workdir / "int8.onnx"
        quantize_static(
            str(prepared),
            str(quantized),
            _CalibrationReader(calibration),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            # s8 activations with zero point 0 x s8 per-channel symmetric weights (OpenVINO's
            # and NNCF's convention): OpenVINO's CPU plugin then folds each GELU and the
            # re-quantisation after it into the AMX int8 1x1 convolution before it. With u8
            # asymmetric activations those ran as separate subgraphs and int8 was slower than
            # bf16; onnxruntime's own CPU kernels are slower with s8 activations (docs/int8.md).
            # Only the convolutions and matrix products, where the time goes.
            activation_type=QuantType.QInt8,
            weight_type=QuantType.QInt8,
            op_types_to_quantize=["Conv", "MatMul"],
            extra_options={"ActivationSymmetric": True, "WeightSymmetric": True},
        )
        return onnx.load(str(quantized))
    raise ExportError(f"unknown precision {precision!r}; expected fp32, fp16 or int8")


def export_model(
    model: FMVNet,
    metadata: ModelMetadata,
    out_path: str | os.PathLike[str],
    verify_tensors: list[np.ndarray],
    verify_ids: list[str],
    calibration: list[np.ndarray] | None = None,
) -> Verification:
    """Write ``model`` as ONNX with ``metadata`` to ``out_path``, only if it passes verification.

    The graph's size is the metadata's pipeline height x width, or any size when
    ``metadata.dynamic_shape``. Raises ExportError (leaving no file) when verification fails.
    """
    if not verify_tensors:
        raise ExportError("export verification needs at least one scan")
    model = model.eval()
    out_path = Path(out_path)
    height, width = int(metadata.pipeline["height"]), int(metadata.pipeline["width"])
    with tempfile.TemporaryDirectory(prefix="fmvnet-export-") as tmp:
        workdir = Path(tmp)
        fp32_path = workdir / "fp32.onnx"
        _to_onnx(model, height, width, metadata.dynamic_shape, fp32_path)
        graph = _convert(fp32_path, metadata.precision, calibration, workdir)
        onnx.checker.check_model(graph, full_check=True)
        reference = torch_logits(model, verify_tensors)
        graph_bytes = graph.SerializeToString()
        result = verify(graph_bytes, reference, verify_tensors, verify_ids, metadata.precision)
        if not result.passed:
            raise ExportError(f"ONNX model disagrees with torch: {result.summary()} (thresholds "
                              f"{THRESHOLDS[metadata.precision]})")
        if metadata.precision == "fp32":
            runtime = verify_runtime_precisions(graph_bytes, reference, verify_tensors)
            result = replace(result, runtime=runtime)
        log.info("export verification %s", result.summary())
        metadata = replace(metadata, verification=asdict(result))
        del graph.metadata_props[:]
        graph.metadata_props.add(key=METADATA_KEY, value=metadata.to_json())
        graph.producer_name = "fmvnet"
        graph.producer_version = __version__
        out_path.parent.mkdir(parents=True, exist_ok=True)
        staged = out_path.with_name(f".{out_path.name}.partial")
        try:
            onnx.save(graph, str(staged))
            os.replace(staged, out_path)
        finally:
            staged.unlink(missing_ok=True)
    return result
