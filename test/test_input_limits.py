"""The network input is clamped to the model's training range (``Normalization.limits``, from
``max_range_m`` and ``intensity_range`` in config/datasets): a real scan, whose values lie
inside it, gets exactly the labels it got before; extreme but finite values (an intensity of
FLT_MAX, points at 1e20 m) no longer decide the labels of the whole scan."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from fmvnet_core.config import Normalization, dataset_config
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.errors import ConfigError
from fmvnet_core.inference.engine import InferenceEngine
from fmvnet_core.projection.pipeline import Pipeline, PipelineConfig

FAST_FMVNET_64X512 = Path(__file__).resolve().parent.parent / "models" / "fast_fmvnet_semantickitti_64x512.onnx"


@pytest.fixture(scope="module")
def engine() -> InferenceEngine:
    return InferenceEngine(FAST_FMVNET_64X512, ["CPUExecutionProvider"])


@pytest.fixture(scope="module")
def scan(kitti_sequence):
    return SemanticKittiSequence(kitti_sequence, "0-0")[0]


def _labels(engine: InferenceEngine, config: PipelineConfig, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pipeline = Pipeline(config)
    prepared = pipeline.preprocess(points)
    labels, confidence = pipeline.postprocess(prepared, *engine.run(prepared.tensor))
    assert confidence is not None
    return labels, confidence


def _unclamped(config: PipelineConfig) -> PipelineConfig:
    return dataclasses.replace(config, normalization=dataclasses.replace(config.normalization, limits=None))


def test_the_shipped_model_gets_its_datasets_limits_and_real_labels_do_not_change(engine, scan):
    config = engine.pipeline_config
    assert "limits" not in engine.metadata.pipeline["normalization"]  # exported before limits existed
    assert config.normalization.limits == dataset_config("semantickitti").normalization.limits
    assert config.normalization.limits[0] == (0.0, 120.0) and config.normalization.limits[4] == (0.0, 1.0)
    clamped, _ = _labels(engine, config, scan.points)
    unclamped, _ = _labels(engine, _unclamped(config), scan.points)
    np.testing.assert_array_equal(clamped, unclamped)


def test_an_intensity_of_flt_max_is_seen_as_the_brightest_trained_one(engine, scan):
    config = engine.pipeline_config
    reference, _ = _labels(engine, config, scan.points)
    extreme = scan.points.copy()
    extreme[::10, 3] = np.finfo(np.float32).max
    kept = np.ones(len(extreme), dtype=bool)
    kept[::10] = False
    labels, confidence = _labels(engine, config, extreme)
    assert np.isfinite(confidence).all()
    # The model sees those points at the brightest intensity it was trained on.
    brightest = scan.points.copy()
    brightest[::10, 3] = 1.0
    np.testing.assert_array_equal(labels, _labels(engine, config, brightest)[0])
    assert np.mean(labels[kept] == reference[kept]) > 0.6
    # Without the clamp no other point keeps its label.
    unclamped, _ = _labels(engine, _unclamped(config), extreme)
    assert np.mean(unclamped[kept] == reference[kept]) < 0.1


def test_points_near_1e20_m_give_finite_confidences(engine, scan):
    far = scan.points.copy()
    far[:, :3] *= np.float32(1e20) / np.linalg.norm(far[:, :3], axis=1, keepdims=True)
    labels, confidence = _labels(engine, engine.pipeline_config, far)
    assert np.isfinite(confidence).all() and labels.shape == (len(far),)


def test_limits_travel_through_the_model_metadata_and_are_checked():
    config = PipelineConfig.from_dataset("semantickitti")
    data = json.loads(json.dumps(config.to_dict()))
    assert data["normalization"]["limits"][1] == [-120.0, 120.0]
    assert PipelineConfig.from_dict(data) == config
    norm = config.normalization
    with pytest.raises(ConfigError, match="5 \\(low, high\\) pairs with low < high"):
        Normalization(norm.means, norm.stds, ((0.0, 1.0),) * 4 + ((1.0, 0.0),))
