"""What an exported FMVNet model says about itself, and the graph's names.

An exported model is self-describing: everything the pipeline and the ROS node need (class
names, colours, raw ids, input normalisation, range-image geometry, KNNI/NLA settings, what the
model was trained on) is stored as JSON under the ``fmvnet`` key of the ONNX ``metadata_props``.

The graph has one input ``range_image`` (B, 6, H, W) float32 and three outputs: ``label``
(B, H, W) int32 argmax, ``confidence`` (B, H, W) float32 max softmax, and ``logits``
(B, C, H, W) float32 (used by the export self-check; the engine does not fetch it).
"""

from __future__ import annotations

import json
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from fmvnet_core.config import dataset_config
from fmvnet_core.errors import FmvnetError
from fmvnet_core.projection.range_image import INPUT_CHANNELS

METADATA_KEY = "fmvnet"
METADATA_FORMAT = 1
INPUT_NAME = "range_image"
OUTPUT_NAMES = ("label", "confidence", "logits")


class ModelError(FmvnetError, RuntimeError):
    """A model file is missing, is not ONNX, lacks fmvnet metadata, or cannot run the input."""


@dataclass(frozen=True)
class ModelMetadata:
    """What an exported model says about itself (stored as JSON in the ONNX file)."""

    architecture: str  # one of fmvnet_core.models.ARCHITECTURES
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
    # Files written before these fields were added read as their dataset's (training_sensor,
    # training_intensity_range): their images had the dataset sensor's geometry.
    sensor: str | None = None  # config/sensors.yaml profile the range images were made for
    intensity_range: tuple[float, float] | None = None  # intensities the model was trained on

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
        for name in ("class_names", "raw_ids", "input_means", "input_stds", "input_channels", "intensity_range"):
            if data.get(name) is not None:
                data[name] = tuple(data[name])
        data["colors"] = tuple(tuple(int(c) for c in rgb) for rgb in data["colors"])
        return cls(**data)

    @property
    def training_sensor(self) -> str:
        """The sensor profile the model's images were made for."""
        return self.sensor if self.sensor is not None else dataset_config(self.dataset).sensor.name

    @property
    def training_intensity_range(self) -> tuple[float, float]:
        """The range of the intensities the model was trained on."""
        if self.intensity_range is not None:
            return self.intensity_range
        low, high = dataset_config(self.dataset).intensity_range
        return float(low), float(high)

    @property
    def colors_array(self) -> np.ndarray:
        """(num_classes, 3) uint8 RGB palette."""
        return np.asarray(self.colors, dtype=np.uint8).reshape(self.num_classes, 3)


def checked_metadata(path: Path, session: ort.InferenceSession) -> ModelMetadata:
    """The fmvnet metadata of a loaded model, checked, and a check that its graph has the
    input and outputs the engine feeds and fetches."""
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
    return metadata
