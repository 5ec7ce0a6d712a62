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

The exported graph (see ``fmvnet_core.inference.engine``) takes ``range_image`` (B, 6, H, W) and returns
``label`` (argmax, int32), ``confidence`` (max softmax) and ``logits``; the metadata holds
everything the pipeline and the node need.

Export checks itself before the file appears (it is written to a temporary name and renamed
only on success): ``onnx.checker``, then ONNX Runtime against torch on real scans (or, for a
sensor without recordings at hand, simulated scans of its profile: :func:`simulated_tensors`)
preprocessed by ``fmvnet_core.projection.pipeline.Pipeline``, reporting max |dlogit| and argmax
agreement. Thresholds (``THRESHOLDS``) -- fp32: max |dlogit| <= 1e-3 and agreement >= 99.9 %;
fp16 (weights and activations in half precision, io fp32): max |dlogit| <= 5 % of the largest
|logit| and agreement >= 99 %; int8 (static QDQ quantisation calibrated on real scans): agreement
>= 90 % only, its logit error is reported but not bounded -- int8 is an approximation and a
trained model's own accuracy must be measured with ``fmvnet eval``.
"""

from __future__ import annotations

import logging
import os
import tempfile
import warnings
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import onnxruntime as ort
import torch
from torch import nn

from fmvnet_core import __version__
from fmvnet_core.datasets import parse_inclusive_range
from fmvnet_core.datasets.registry import open_folder
from fmvnet_core.config import dataset_config, sensor_profile
from fmvnet_core.errors import DataError, FmvnetError
from fmvnet_core.inference.engine import (
    INPUT_NAME,
    METADATA_KEY,
    MIN_RUNTIME_AGREEMENT,
    OUTPUT_NAMES,
    PROVIDERS,
    ModelError,
    ModelMetadata,
    create_session,
    label_agreement,
    precision_problem,
)
from fmvnet_core.projection.range_image import INPUT_CHANNELS
from fmvnet_core.models import FMVNet, create_model
from fmvnet_core.projection.pipeline import Pipeline, PipelineConfig

log = logging.getLogger(__name__)

OPSET = 17


@dataclass(frozen=True)
class Threshold:
    max_abs_dlogit: float | None  # absolute bound (fp32)
    max_rel_dlogit: float | None  # bound relative to the largest |logit| (fp16)
    min_agreement: float


THRESHOLDS: dict[str, Threshold] = {
    "fp32": Threshold(max_abs_dlogit=1e-3, max_rel_dlogit=None, min_agreement=0.999),
    "fp16": Threshold(max_abs_dlogit=None, max_rel_dlogit=0.05, min_agreement=0.99),
    "int8": Threshold(max_abs_dlogit=None, max_rel_dlogit=None, min_agreement=0.90),
}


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


@dataclass(frozen=True)
class Verification:
    precision: str
    scans: tuple[str, ...]
    max_abs_dlogit: float
    max_abs_logit: float
    argmax_agreement: float
    passed: bool
    # Reduced runtime precisions (``precision: auto`` of the engine) on the providers found here:
    # {"provider", "precision", "argmax_agreement" (over valid pixels, vs torch fp32), "passed"}.
    runtime: tuple[dict[str, Any], ...] = ()

    def summary(self) -> str:
        lines = [
            f"{self.precision}: {len(self.scans)} scans ({', '.join(self.scans)}), max |dlogit| "
            f"{self.max_abs_dlogit:.3g} (largest |logit| {self.max_abs_logit:.3g}), argmax agreement "
            f"{100 * self.argmax_agreement:.3f} % -> {'pass' if self.passed else 'FAIL'}"
        ]
        lines += [
            f"runtime {r['precision']} on {r['provider']}: labels agree with fp32 on "
            f"{100 * r['argmax_agreement']:.3f} % of valid pixels -> "
            f"{'usable by precision: auto' if r['passed'] else 'not used by precision: auto'}"
            for r in self.runtime
        ]
        return "\n".join(lines)


def load_checkpoint(path: str | os.PathLike) -> tuple[FMVNet, dict[str, Any]]:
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


def scan_tensors(
    folder: str | os.PathLike, pipeline: PipelineConfig, scans: str | None = None, dataset: str = "semantickitti"
) -> tuple[list[str], list[np.ndarray]]:
    """Network inputs (6, H, W) of real scans: a sequence folder (a nuScenes root for "nuscenes")."""
    sequence = open_folder(dataset, Path(folder), scans)
    runner = Pipeline(pipeline)
    ids, tensors = [], []
    for i in range(len(sequence)):
        scan = sequence[i]
        ids.append(scan.scan_id)
        tensors.append(runner.preprocess(scan.points, scan.ring_index).tensor)
    return ids, tensors


#: Seed of the simulated street that export verifies on when it is given no scans.
VERIFY_SEED = 1


def simulated_tensors(
    sensor: str, pipeline: PipelineConfig, scans: str = "0-2", dataset: str = "semantickitti"
) -> tuple[list[str], list[np.ndarray]]:
    """Network inputs (6, H, W) of sweeps ``scans`` (``"A-B"``) of one simulated street seen by
    sensor profile ``sensor``, for verifying a model of that sensor without its recordings.
    The simulator's remissions (0..1, SemanticKITTI's) are scaled to ``dataset``'s intensity
    range, so the images are those a model of that dataset is fed."""
    from ..simulation.simulator import SensorModel, simulate_sequence

    first, last = parse_inclusive_range(scans, "--verify-range")
    if not 0 <= first <= last:
        raise DataError(f"--verify-range {scans!r}: expected 0 <= A <= B")
    model = SensorModel.from_profile(sensor_profile(sensor))
    sweeps = simulate_sequence(last + 1, VERIFY_SEED, sensor=model)[first:]
    scale = np.float32(dataset_config(dataset).intensity_range[1])
    runner = Pipeline(pipeline)
    ids, tensors = [], []
    for number, sweep in enumerate(sweeps, first):
        points = sweep.deskewed_points * np.array([1, 1, 1, scale], dtype=np.float32)
        ids.append(f"simulated {sensor} {number}")
        tensors.append(runner.preprocess(points, sweep.ring_index).tensor)
    return ids, tensors


def _torch_logits(model: FMVNet, tensors: list[np.ndarray]) -> list[np.ndarray]:
    with torch.inference_mode():
        return [model(torch.from_numpy(t)[None]).numpy()[0] for t in tensors]


def verify(
    onnx_bytes: bytes, reference: list[np.ndarray], tensors: list[np.ndarray], scan_ids: list[str], precision: str
) -> Verification:
    """ONNX Runtime (CPU) vs torch logits on the given inputs, judged by ``THRESHOLDS[precision]``."""
    session = ort.InferenceSession(onnx_bytes, providers=["CPUExecutionProvider"])
    max_d = max_logit = 0.0
    agree = total = 0
    for tensor, ref in zip(tensors, reference):
        label, _, logits = session.run(["label", "confidence", "logits"], {INPUT_NAME: tensor[None]})
        max_d = max(max_d, float(np.abs(logits[0] - ref).max()))
        max_logit = max(max_logit, float(np.abs(ref).max()))
        agree += int((label[0] == ref.argmax(axis=0)).sum())
        total += label[0].size
    agreement = agree / total
    limit = THRESHOLDS[precision]
    passed = agreement >= limit.min_agreement
    if limit.max_abs_dlogit is not None:
        passed &= max_d <= limit.max_abs_dlogit
    if limit.max_rel_dlogit is not None:
        passed &= max_d <= limit.max_rel_dlogit * max_logit
    return Verification(precision, tuple(scan_ids), max_d, max_logit, agreement, bool(passed))


def verify_runtime_precisions(
    onnx_bytes: bytes, reference: list[np.ndarray], tensors: list[np.ndarray]
) -> tuple[dict[str, Any], ...]:
    """Label agreement with torch fp32, over the valid pixels of the given real scans, of every
    reduced precision ``precision: auto`` could pick on each provider available here."""
    fp32_labels = [ref.argmax(axis=0) for ref in reference]
    results = []
    for spec in PROVIDERS:
        for precision in spec.precisions[: spec.precisions.index("fp32")]:
            problem = precision_problem(spec, precision)
            if problem is None:
                try:
                    session = create_session(onnx_bytes, spec, precision)
                    labels = [session.run(["label"], {INPUT_NAME: t[None]})[0][0] for t in tensors]
                except Exception as err:  # not installed here, or onnxruntime's own errors
                    problem = str(err)
            if problem is not None:
                log.info("runtime %s on %s not verified: %s", precision, spec.name, problem)
                continue
            agreement = label_agreement(labels, fp32_labels, tensors)
            results.append({"provider": spec.name, "precision": precision, "argmax_agreement": agreement,
                            "passed": agreement >= MIN_RUNTIME_AGREEMENT})
    return tuple(results)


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
        return half.model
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
    out_path: str | os.PathLike,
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
        reference = _torch_logits(model, verify_tensors)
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
