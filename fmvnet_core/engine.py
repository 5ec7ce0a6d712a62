"""ONNX Runtime inference of an exported FMVNet model (numpy + onnxruntime only: the runtime path).

An exported model is self-describing: everything the pipeline and the ROS node need (class
names, colours, raw ids, input normalisation, range-image geometry, KNNI/NLA settings, what the
model was trained on) is stored as JSON under the ``fmvnet`` key of the ONNX ``metadata_props``.

The graph has one input ``range_image`` (B, 6, H, W) float32 and three outputs: ``label``
(B, H, W) int32 argmax, ``confidence`` (B, H, W) float32 max softmax, and ``logits``
(B, C, H, W) float32 (used by the export self-check; the engine does not fetch it).
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from fmvnet_core.errors import FmvnetError
from fmvnet_core.pipeline import PipelineConfig
from fmvnet_core.range_image import INPUT_CHANNELS

log = logging.getLogger(__name__)

METADATA_KEY = "fmvnet"
METADATA_FORMAT = 1
INPUT_NAME = "range_image"
OUTPUT_NAMES = ("label", "confidence", "logits")

# Preference order; the first one this onnxruntime build offers wins, CPU always last.
PROVIDER_PREFERENCE = (
    "TensorrtExecutionProvider",
    "CUDAExecutionProvider",
    "OpenVINOExecutionProvider",
    "CPUExecutionProvider",
)
_PROVIDER_ALIASES = {
    "tensorrt": "TensorrtExecutionProvider",
    "trt": "TensorrtExecutionProvider",
    "cuda": "CUDAExecutionProvider",
    "openvino": "OpenVINOExecutionProvider",
    "cpu": "CPUExecutionProvider",
}


class ModelError(FmvnetError, RuntimeError):
    """A model file is missing, is not ONNX, lacks fmvnet metadata, or cannot run the input."""


@dataclass(frozen=True)
class ModelMetadata:
    """What an exported model says about itself (stored as JSON in the ONNX file)."""

    architecture: str  # "fmvnet" | "fmvnet_bn" | "fast_fmvnet"
    stem: str
    dataset: str  # config/datasets/<dataset>.yaml the class map came from
    num_classes: int
    class_names: tuple[str, ...]
    colors: tuple[tuple[int, int, int], ...]  # train id -> RGB
    raw_ids: tuple[int, ...]  # train id -> raw label id
    input_means: tuple[float, ...]  # of INPUT_CHANNELS[:5]; the mask is not normalised
    input_stds: tuple[float, ...]
    pipeline: dict[str, Any]  # PipelineConfig.to_dict()
    trained: bool  # False: random initialisation (tests, benchmarks) -- never a real model
    training_data: str  # what it was trained on (sequences, epochs) or why it is untrained
    precision: str  # "fp32" | "fp16" | "int8"
    dynamic_shape: bool  # the graph accepts any H, W (else exactly pipeline height x width)
    fmvnet_version: str
    input_channels: tuple[str, ...] = INPUT_CHANNELS
    checkpoint: dict[str, Any] = field(default_factory=dict)  # epoch, step, source file
    verification: dict[str, Any] = field(default_factory=dict)  # export self-check figures
    format_version: int = METADATA_FORMAT

    def __post_init__(self) -> None:
        n = self.num_classes
        problems = [
            f"{name} has {len(value)} entries, expected {n}"
            for name, value in (("class_names", self.class_names), ("colors", self.colors), ("raw_ids", self.raw_ids))
            if len(value) != n
        ]
        if len(self.input_means) != 5 or len(self.input_stds) != 5:
            problems.append("input_means and input_stds need 5 values (range, x, y, z, intensity)")
        norm = self.pipeline.get("normalization", {})
        in_pipeline = (tuple(map(float, norm.get("means", ()))), tuple(map(float, norm.get("stds", ()))))
        if in_pipeline != (tuple(map(float, self.input_means)), tuple(map(float, self.input_stds))):
            problems.append("input_means/input_stds differ from the pipeline's normalization")
        if self.precision not in ("fp32", "fp16", "int8"):
            problems.append(f"precision {self.precision!r} is not fp32, fp16 or int8")
        if problems:
            raise ModelError("invalid model metadata: " + "; ".join(problems))

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> ModelMetadata:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise ModelError(f"model metadata is not valid JSON: {err}") from err
        if not isinstance(data, dict):
            raise ModelError("model metadata must be a JSON object")
        if data.get("format_version") != METADATA_FORMAT:
            raise ModelError(
                f"model metadata format {data.get('format_version')!r} is not supported (expected {METADATA_FORMAT})"
            )
        known = {f.name for f in fields(cls)}
        required = [f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING]
        missing = [name for name in required if name not in data]
        if missing:
            raise ModelError(f"model metadata lacks: {', '.join(missing)}")
        unknown = sorted(set(data) - known)
        if unknown:
            raise ModelError(f"model metadata has unknown keys: {', '.join(unknown)}")
        for name in ("class_names", "raw_ids", "input_means", "input_stds", "input_channels"):
            if name in data:
                data[name] = tuple(data[name])
        data["colors"] = tuple(tuple(int(c) for c in rgb) for rgb in data["colors"])
        return cls(**data)

    @property
    def colors_array(self) -> np.ndarray:
        """(num_classes, 3) uint8 RGB palette."""
        return np.asarray(self.colors, dtype=np.uint8).reshape(self.num_classes, 3)


def read_metadata(path: str | os.PathLike) -> ModelMetadata:
    """The metadata of an ONNX model file, without building an inference engine."""
    return _open_session(Path(path), ort.SessionOptions(), ["CPUExecutionProvider"])[1]


def _open_session(
    path: Path, options: ort.SessionOptions, providers: list[Any]
) -> tuple[ort.InferenceSession, ModelMetadata]:
    if not path.is_file():
        raise ModelError(f"model file not found: {path}")
    try:
        session = ort.InferenceSession(str(path), sess_options=options, providers=providers)
    except Exception as err:  # onnxruntime raises its own exception types (InvalidProtobuf, Fail...)
        raise ModelError(f"{path}: not a loadable ONNX model: {err}") from err
    props = session.get_modelmeta().custom_metadata_map
    if METADATA_KEY not in props:
        raise ModelError(
            f"{path}: ONNX model lacks fmvnet metadata (metadata_props key {METADATA_KEY!r}); "
            "export it with `fmvnet export`"
        )
    try:
        metadata = ModelMetadata.from_json(props[METADATA_KEY])
    except ModelError as err:
        raise ModelError(f"{path}: {err}") from err
    names = {o.name for o in session.get_outputs()}
    if [i.name for i in session.get_inputs()] != [INPUT_NAME] or not set(OUTPUT_NAMES[:2]) <= names:
        raise ModelError(
            f"{path}: graph must have input {INPUT_NAME!r} and outputs {OUTPUT_NAMES[:2]}, has inputs "
            f"{[i.name for i in session.get_inputs()]} and outputs {sorted(names)}"
        )
    return session, metadata


def resolve_providers(requested: list[str] | tuple[str, ...] | None) -> list[str]:
    """The requested providers (full or short names) this build offers, in order, CPU last.

    Each unavailable one is logged as a warning naming what is available instead.
    """
    available = ort.get_available_providers()
    wanted = [_PROVIDER_ALIASES.get(p.lower(), p) for p in (requested or PROVIDER_PREFERENCE)]
    chosen = []
    for provider in wanted:
        if provider in available:
            if provider not in chosen:
                chosen.append(provider)
        elif requested:  # only complain about what the caller asked for explicitly
            log.warning(
                "execution provider %s is not available in this onnxruntime build (available: %s); falling back",
                provider,
                ", ".join(available),
            )
    if "CPUExecutionProvider" not in chosen:
        chosen.append("CPUExecutionProvider")
    return chosen


class InferenceEngine:
    """Runs an exported model on one range-image tensor at a time."""

    def __init__(
        self,
        path: str | os.PathLike,
        providers: list[str] | tuple[str, ...] | None = None,
        threads: int | None = None,
    ) -> None:
        self.path = Path(path)
        options = ort.SessionOptions()
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        # Idle intra-op threads otherwise spin after every run and take the CPU from the
        # pre- and post-processing that follows (measured in the node: NLA 77 -> 177 ms).
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        if threads is not None:
            if threads < 1:
                raise ValueError(f"threads must be >= 1, got {threads}")
            options.intra_op_num_threads = threads
            options.inter_op_num_threads = 1
        chosen = resolve_providers(providers)
        self._session, self.metadata = _open_session(self.path, options, [self._provider_entry(p) for p in chosen])
        self.providers = list(self._session.get_providers())
        if self.providers[0] != chosen[0]:
            log.warning(
                "execution provider %s failed to initialise for %s; running on %s",
                chosen[0],
                self.path.name,
                self.providers[0],
            )
        log.info("model %s (%s, %s) on %s", self.path.name, self.metadata.architecture, self.metadata.precision,
                 ", ".join(self.providers))
        height, width = int(self.metadata.pipeline["height"]), int(self.metadata.pipeline["width"])
        self.run(np.zeros((len(INPUT_CHANNELS), height, width), dtype=np.float32))  # warm-up

    def _provider_entry(self, provider: str) -> str | tuple[str, dict[str, Any]]:
        if provider == "TensorrtExecutionProvider":
            cache = Path(os.environ.get("FMVNET_TRT_CACHE", Path.home() / ".cache" / "fmvnet" / "tensorrt"))
            # no trt_fp16_enable: TensorRT keeps the precision the file was exported and verified in
            return provider, {"trt_engine_cache_enable": True, "trt_engine_cache_path": str(cache)}
        return provider

    @property
    def pipeline_config(self) -> PipelineConfig:
        return PipelineConfig.from_dict(self.metadata.pipeline)

    def run(self, tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(6, H, W) float32 network input -> (label_image (H, W) uint16, confidence (H, W) float32)."""
        if tensor.ndim != 3 or tensor.shape[0] != len(INPUT_CHANNELS):
            raise ModelError(f"input must be ({len(INPUT_CHANNELS)}, H, W), got shape {tensor.shape}")
        if not self.metadata.dynamic_shape:
            expected = (int(self.metadata.pipeline["height"]), int(self.metadata.pipeline["width"]))
            if tensor.shape[1:] != expected:
                raise ModelError(
                    f"{self.path.name} was exported for {expected[0]}x{expected[1]} images, got "
                    f"{tensor.shape[1]}x{tensor.shape[2]}"
                )
        batch = np.ascontiguousarray(tensor, dtype=np.float32)[None]
        label, confidence = self._session.run(list(OUTPUT_NAMES[:2]), {INPUT_NAME: batch})
        return label[0].astype(np.uint16), confidence[0]
