"""How an export checks itself before the file appears: ONNX Runtime against torch on real scans
(or, for a sensor without recordings at hand, simulated scans of its profile:
:func:`simulated_tensors`) preprocessed by ``fmvnet_core.projection.pipeline.Pipeline``,
reporting max |dlogit| and argmax agreement, and for an fp32 file the label agreement of each
reduced runtime precision ``precision: auto`` could pick.

Thresholds (``THRESHOLDS``) -- fp32: max |dlogit| <= 1e-3 and agreement >= 99.9 %;
fp16 (weights and activations in half precision, io fp32): max |dlogit| <= 5 % of the largest
|logit| and agreement >= 99 %; int8 (static QDQ quantisation calibrated on real scans): agreement
>= 90 % only, its logit error is reported but not bounded -- int8 is an approximation and a
trained model's own accuracy must be measured with ``fmvnet eval``.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
import torch

from fmvnet_core.config import dataset_config, sensor_profile
from fmvnet_core.datasets import parse_inclusive_range
from fmvnet_core.datasets.registry import open_folder
from fmvnet_core.errors import DataError
from fmvnet_core.models import FMVNet
from fmvnet_core.projection.pipeline import Pipeline, PipelineConfig

from .metadata import INPUT_NAME, OUTPUT_NAMES
from .precision import MIN_RUNTIME_AGREEMENT, label_agreement, precision_problem
from .providers import PROVIDERS, create_session

log = logging.getLogger(__name__)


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


def scan_tensors(
    folder: str | os.PathLike[str], pipeline: PipelineConfig, scans: str | None = None, dataset: str = "semantickitti"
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


def torch_logits(model: FMVNet, tensors: list[np.ndarray]) -> list[np.ndarray]:
    """Torch's logits of ``model`` on each network input, the reference the graph is judged by."""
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
        label, _, logits = session.run(list(OUTPUT_NAMES), {INPUT_NAME: tensor[None]})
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
        for precision in spec.reduced_precisions:
            problem = precision_problem(spec, precision)
            if problem is None:
                try:
                    session = create_session(onnx_bytes, spec, precision)
                    labels = [session.run([OUTPUT_NAMES[0]], {INPUT_NAME: t[None]})[0][0] for t in tensors]
                except Exception as err:  # not installed here, or onnxruntime's own errors
                    problem = str(err)
            if problem is not None:
                log.info("runtime %s on %s not verified: %s", precision, spec.name, problem)
                continue
            agreement = label_agreement(labels, fp32_labels, tensors)
            results.append({"provider": spec.name, "precision": precision, "argmax_agreement": agreement,
                            "passed": agreement >= MIN_RUNTIME_AGREEMENT})
    return tuple(results)
