"""PipelineConfig round trips and errors; Pipeline on real SemanticKITTI and nuScenes scans."""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np
import pytest

from fmvnet_core.config import ConfigError, Normalization, dataset_config
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.pipeline import Pipeline, PipelineConfig
from fmvnet_core.range_image import RangeImage, network_input
from fmvnet_core.readers import DataError, read_nuscenes_scan


def test_from_dataset_is_the_papers_setting():
    config = PipelineConfig.from_dataset("semantickitti")
    norm = dataset_config("semantickitti").normalization
    assert (config.projection, config.height, config.width) == ("su++", 64, 2048)
    assert (config.knni_variant, config.knni_window, config.postprocess, config.nla_window) == ("A", 3, "nla", 7)
    assert config.normalization == norm
    assert PipelineConfig.from_dataset("semantickitti", width=512).width == 512
    nuscenes = PipelineConfig.from_dataset("nuscenes")
    assert (nuscenes.height, nuscenes.width) == (32, 1088)


def test_to_dict_from_dict_round_trip_through_json():
    config = dataclasses.replace(PipelineConfig.from_dataset("semantickitti"), projection="sp", knni_variant="none")
    data = json.loads(json.dumps(config.to_dict()))
    assert data["normalization"]["means"] == list(config.normalization.means)
    assert PipelineConfig.from_dict(data) == config


def test_config_errors_name_the_problem():
    data = PipelineConfig.from_dataset("semantickitti").to_dict()
    with pytest.raises(ConfigError, match=r"unknown keys \['colour'\]"):
        PipelineConfig.from_dict({**data, "colour": 1})
    del data["height"]
    with pytest.raises(ConfigError, match=r"missing keys \['height'\]"):
        PipelineConfig.from_dict(data)
    base = PipelineConfig.from_dataset("semantickitti")
    with pytest.raises(ConfigError, match="projection 'cylinder'"):
        dataclasses.replace(base, projection="cylinder")
    with pytest.raises(ConfigError, match="knni_window 4"):
        dataclasses.replace(base, knni_window=4)
    with pytest.raises(ConfigError, match="postprocess 'mean'"):
        dataclasses.replace(base, postprocess="mean")


def test_network_input_normalises_valid_pixels_and_zeroes_empty_ones():
    values = np.zeros((5, 1, 3), np.float32)
    values[:, 0, 0] = [10, 1, 2, 3, 0.5]
    values[:, 0, 2] = [20, -1, -2, -3, 1.0]
    mask = np.array([[True, False, True]])
    image = RangeImage(values=values, mask=mask, filled=np.zeros_like(mask), labels=None)
    norm = Normalization(means=(10, 0, 2, 1, 0.5), stds=(2, 1, 4, 2, 0.25))
    tensor = network_input(image, norm)
    assert tensor.shape == (6, 1, 3) and tensor.dtype == np.float32
    np.testing.assert_allclose(tensor[:, 0, 0], [0, 1, 0, 1, 0, 1])
    np.testing.assert_allclose(tensor[:, 0, 1], [0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(tensor[:, 0, 2], [5, -1, -1, -2, 2, 1])


@pytest.mark.parametrize("projection", ["su++", "sp"])
@pytest.mark.parametrize("postprocess", ["nla", "lut", "knn"])
def test_real_scan_preprocess_and_postprocess_with_true_labels(kitti_sequence, projection, postprocess):
    scan = SemanticKittiSequence(kitti_sequence, scans="1")[0]
    labels = dataset_config("semantickitti").classes.to_train(scan.labels)
    config = dataclasses.replace(
        PipelineConfig.from_dataset("semantickitti", width=1024), projection=projection, postprocess=postprocess
    )
    pipeline = Pipeline(config)
    start = time.perf_counter()
    prepared = pipeline.preprocess(scan.points, labels=labels)
    wall_ms = (time.perf_counter() - start) * 1e3
    assert prepared.tensor.shape == (6, 64, 1024) and prepared.tensor.dtype == np.float32
    # The stages are consecutive intervals of the call: each >= 0, together within its wall time;
    # RIG runs only for SU++ (the scan has no ring field).
    assert set(prepared.timings_ms) == {"rings", "project", "knni", "tensor"}
    assert min(prepared.timings_ms.values()) >= 0 and sum(prepared.timings_ms.values()) <= wall_ms
    assert (prepared.timings_ms["rings"] > 0) == (projection == "su++")
    assert prepared.image.filled.any() and (prepared.tensor[5] == prepared.image.mask).all()
    # feeding the true label image back: kept points get exactly their labels
    confidence_image = np.random.default_rng(0).random((64, 1024)).astype(np.float32)
    point_labels, confidence = pipeline.postprocess(prepared, prepared.image.labels, confidence_image)
    kept = prepared.projection.kept
    assert point_labels.dtype == np.uint16 and confidence.dtype == np.float32
    if postprocess != "knn":  # the vote may outvote a kept point's own pixel
        np.testing.assert_array_equal(point_labels[kept], labels[kept])
    np.testing.assert_array_equal(
        confidence[kept], confidence_image.ravel()[prepared.projection.pixel_index[kept]]
    )
    assert (point_labels == labels).mean() > 0.95
    assert "postprocess" in prepared.timings_ms
    assert pipeline.postprocess(prepared, prepared.image.labels)[1] is None


def test_postprocess_rejects_images_of_the_wrong_size(kitti_sequence):
    scan = SemanticKittiSequence(kitti_sequence, scans="0")[0]
    pipeline = Pipeline(PipelineConfig.from_dataset("semantickitti", width=512))
    prepared = pipeline.preprocess(scan.points)
    with pytest.raises(DataError, match=r"label image has shape \(64, 1024\), the range image is \(64, 512\)"):
        pipeline.postprocess(prepared, np.zeros((64, 1024), np.uint16))
    with pytest.raises(DataError, match="confidence image"):
        pipeline.postprocess(prepared, np.zeros((64, 512), np.uint16), np.zeros((32, 512), np.float32))


def test_su_without_rings_uses_rig_and_too_many_rings_is_an_error(kitti_sequence):
    scan = SemanticKittiSequence(kitti_sequence, scans="0")[0]
    config = PipelineConfig.from_dataset("semantickitti", width=512)
    prepared = Pipeline(config).preprocess(scan.points)
    assert set(np.unique(prepared.projection.v)) == set(range(64))
    small = dataclasses.replace(config, height=32)
    with pytest.raises(DataError, match="does not fit a range image of height 32"):
        Pipeline(small).preprocess(scan.points)


def test_nuscenes_scan_with_its_ring_field(nuscenes_scan):
    points, ring = read_nuscenes_scan(nuscenes_scan)
    pipeline = Pipeline(PipelineConfig.from_dataset("nuscenes"))
    prepared = pipeline.preprocess(points, ring)
    np.testing.assert_array_equal(prepared.projection.v, ring)
    assert prepared.tensor.shape == (6, 32, 1088)
    sp = Pipeline(dataclasses.replace(pipeline.config, projection="sp")).preprocess(points)
    assert prepared.projection.kept.mean() > sp.projection.kept.mean() + 0.05
