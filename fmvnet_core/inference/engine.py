"""ONNX Runtime inference of an exported FMVNet model (numpy + onnxruntime only: the runtime path).

The model says what it needs about itself (:mod:`fmvnet_core.inference.metadata`); the engine
opens it on the providers that run here (:mod:`fmvnet_core.inference.providers`) in the
precisions it may use (:mod:`fmvnet_core.inference.precision`), keeps the fastest and runs one
range-image tensor at a time.
"""

from __future__ import annotations

import functools
import logging
import os
import statistics
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from fmvnet_core.config import dataset_config, input_limits
from fmvnet_core.projection.pipeline import PipelineConfig
from fmvnet_core.projection.range_image import INPUT_CHANNELS
from fmvnet_core.support.timing import interleaved_ms

from .metadata import INPUT_NAME, OUTPUT_NAMES, ModelError, ModelMetadata, checked_metadata
from .precision import eligible_precisions
from .providers import Provider, ProviderUnavailable, create_session, load_session, resolve_providers

log = logging.getLogger(__name__)


def read_metadata(path: str | os.PathLike[str]) -> ModelMetadata:
    """The metadata of an ONNX model file, without building an inference engine."""
    path = Path(path)
    return checked_metadata(path, load_session(path, lambda source: ort.InferenceSession(
        source, providers=["CPUExecutionProvider"])))


@dataclass(frozen=True)
class RuntimeTiming:
    """One provider x precision that ran the model at start-up, and its median warm-up time."""

    provider: str
    precision: str
    median_ms: float
    chosen: bool

    def describe(self) -> str:
        return f"{self.provider} {self.precision} {self.median_ms:.1f} ms" + (" (chosen)" if self.chosen else "")


#: The outputs each run fetches: the label and confidence images (not the logits).
RUN_OUTPUTS = list(OUTPUT_NAMES[:2])


def fastest(sessions: list[Any], tensor: np.ndarray, rounds: int) -> tuple[int, list[float]]:
    """Index of the fastest of ``sessions`` on ``tensor`` and each one's median ms over ``rounds``
    interleaved rounds (the order reversed every round: this kind of machine drifts)."""
    feed = {INPUT_NAME: np.ascontiguousarray(tensor, dtype=np.float32)[None]}
    times = interleaved_ms([functools.partial(session.run, RUN_OUTPUTS) for session in sessions], [feed], rounds)
    medians = [statistics.median(t) for t in times]
    return medians.index(min(medians)), medians


#: Interleaved warm-up runs per candidate when ``auto`` chooses a runtime by measurement.
TIMING_ROUNDS = 4


class InferenceEngine:
    """Runs an exported model on one range-image tensor at a time.

    ``providers`` None (or ``["auto"]``) with ``precision="auto"`` opens the model on every
    provider x precision that runs it here (reduced precisions only where ``fmvnet export``
    measured their labels to agree with fp32,
    :data:`~fmvnet_core.inference.precision.MIN_RUNTIME_AGREEMENT`), times each on the
    warm-up input and keeps the fastest (``timings``). Named providers or an explicit
    precision keep the first provider, in the order given, that runs the model. What could not
    run is in ``skipped`` and logged.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        providers: list[str] | tuple[str, ...] | None = None,
        threads: int | None = None,
        precision: str = "auto",
    ) -> None:
        self.path = Path(path)
        self.metadata = read_metadata(self.path)
        height, width = int(self.metadata.pipeline["height"]), int(self.metadata.pipeline["width"])
        self._image_shape = None if self.metadata.dynamic_shape else (height, width)
        warmup = np.zeros((len(INPUT_CHANNELS), height, width), dtype=np.float32)
        explicit = providers is not None and [p.lower() for p in providers] != ["auto"]
        measure = not explicit and precision == "auto"
        self.skipped: list[str] = []
        self.passed_over: list[str] = []
        opened: list[tuple[Provider, str, ort.InferenceSession]] = []
        model_failed = False  # a provider ran the model and it failed: the file, not the setup
        for spec in resolve_providers(providers):
            try:
                allowed, passed_over = eligible_precisions(spec, precision, self.metadata)
            except ModelError as err:  # ProviderUnavailable included
                self.skipped.append(f"{spec.name}: {err}")
                model_failed |= not isinstance(err, ProviderUnavailable)
                continue
            before = len(opened)
            # Each precision on its own: a bf16 session that fails to load leaves the fp32 one.
            for chosen in allowed if measure else allowed[:1]:
                try:
                    session = load_session(self.path, lambda source: create_session(source, spec, chosen, threads))
                    self._run(session, warmup)
                except ModelError as err:  # ProviderUnavailable included
                    self.skipped.append(f"{spec.name}: {err}" if len(allowed) == 1 or not measure
                                        else f"{spec.name} {chosen}: {err}")
                    model_failed |= not isinstance(err, ProviderUnavailable)
                    continue
                opened.append((spec, chosen, session))
            if len(opened) > before:
                self.passed_over += passed_over
                if not measure:
                    break
        if not opened:
            error = ModelError if model_failed else ProviderUnavailable
            raise error(f"{self.path}: no execution provider could run it: " + "; ".join(self.skipped))
        best, medians = fastest([session for _, _, session in opened], warmup, TIMING_ROUNDS if len(opened) > 1 else 1)
        spec, self.precision, self._session = opened[best]
        self.provider = spec.name
        self.timings = [RuntimeTiming(s.name, p, m, i == best) for i, ((s, p, _), m) in enumerate(zip(opened, medians))]
        self.providers = list(self._session.get_providers())
        for reason in self.skipped:
            log.log(logging.WARNING if explicit else logging.INFO, "execution provider skipped: %s", reason)
        log.info("model %s (%s, %s file) on %s in %s%s", self.path.name, self.metadata.architecture,
                 self.metadata.precision, self.provider, self.precision,
                 f" (passed over {'; '.join(self.passed_over)})" if self.passed_over else "")
        if len(self.timings) > 1:
            log.info("runtimes timed at warm-up: %s", "; ".join(t.describe() for t in self.timings))

    @property
    def pipeline_config(self) -> PipelineConfig:
        """The model's pipeline; a model exported before input limits existed gets its dataset's
        range and its training intensity range."""
        config = PipelineConfig.from_dict(self.metadata.pipeline)
        if config.normalization.limits is not None:
            return config
        limits = input_limits(dataset_config(self.metadata.dataset).max_range_m, self.metadata.training_intensity_range)
        return replace(config, normalization=replace(config.normalization, limits=limits))

    def run(self, tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(6, H, W) float32 network input -> (label_image (H, W) uint16, confidence (H, W) float32)."""
        if tensor.ndim != 3 or tensor.shape[0] != len(INPUT_CHANNELS):
            raise ModelError(f"input must be ({len(INPUT_CHANNELS)}, H, W), got shape {tensor.shape}")
        if self._image_shape is not None and tensor.shape[1:] != self._image_shape:
            raise ModelError(
                f"{self.path.name} was exported for {self._image_shape[0]}x{self._image_shape[1]} images, got "
                f"{tensor.shape[1]}x{tensor.shape[2]}"
            )
        return self._run(self._session, tensor)

    def _run(self, session: ort.InferenceSession, tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        batch = np.ascontiguousarray(tensor, dtype=np.float32)[None]
        try:
            label, confidence = session.run(RUN_OUTPUTS, {INPUT_NAME: batch})
        except Exception as err:  # onnxruntime's own types: a graph whose shape disagrees with its metadata
            raise ModelError(f"{self.path.name} failed to run a {tensor.shape[1]}x{tensor.shape[2]} input: {err}") from err
        return label[0].astype(np.uint16), confidence[0]
