"""PipelineConfig round trips and errors; Pipeline on real SemanticKITTI and nuScenes scans."""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np
import pytest

from fmvnet_core.config import Normalization, dataset_config
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.errors import ConfigError, DataError
from fmvnet_core.projection.pipeline import Pipeline, PipelineConfig
from fmvnet_core.projection.projection import EMPTY, Projection
from fmvnet_core.projection.range_image import KNNI_VARIANTS, build_range_image, knni, knni_fill, network_input
from fmvnet_core.scan.readers import read_nuscenes_scan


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
    with pytest.raises(ConfigError, match=r"unknown keys in pipeline: \['colour'\] \(pipeline.colour\)"):
        PipelineConfig.from_dict({**data, "colour": 1})
    del data["height"]
    with pytest.raises(ConfigError, match=r"^pipeline.height is required$"):
        PipelineConfig.from_dict(data)
    with pytest.raises(ConfigError, match=r"pipeline.normalization.means must be a list of 5 \(a number"):
        PipelineConfig.from_dict({**PipelineConfig.from_dataset("semantickitti").to_dict(), "normalization": {"means": [0], "stds": [1] * 5}})
    base = PipelineConfig.from_dataset("semantickitti")
    with pytest.raises(ConfigError, match=r"pipeline.projection must be one of su\+\+, sp, got 'cylinder'"):
        dataclasses.replace(base, projection="cylinder")
    with pytest.raises(ConfigError, match="pipeline.knni_window must be an odd number >= 3, got 4"):
        dataclasses.replace(base, knni_window=4)
    with pytest.raises(ConfigError, match="pipeline.postprocess must be one of nla, lut, knn, got 'mean'"):
        dataclasses.replace(base, postprocess="mean")


def test_network_input_normalises_each_pixels_point_and_zeroes_empty_ones():
    # two points on a 1x4 image: point 0 owns column 0, point 1 column 2; 1 and 3 are empty
    points = np.array([[6, 8, 0, 0.5], [0, -20, 0, 1.0]], np.float32)  # ranges 10 and 20
    projection = Projection(1, 4, np.zeros(2, np.int32), np.array([0, 2], np.int32),
                            np.array([[0, EMPTY, 1, EMPTY]], np.int32), np.array([10, 20], np.float32))
    norm = Normalization(means=(10, 0, 2, 1, 0.5), stds=(2, 1, 4, 2, 0.25))
    tensor, range_image = network_input(points, projection, norm)
    assert tensor.shape == (6, 1, 4) and tensor.dtype == np.float32
    np.testing.assert_allclose(tensor[:, 0, 0], [0, 6, 1.5, -0.5, 0, 1])
    np.testing.assert_allclose(tensor[:, 0, 2], [5, 0, -5.5, -0.5, 2, 1])
    assert not tensor[:, 0, 1].any() and not tensor[:, 0, 3].any()
    assert range_image.tolist() == [[10, 0, 20, 0]]
    # KNNI: column 1 takes the nearer of its neighbours (point 0), column 3 wraps to column 0 / 2
    fill = knni_fill(projection)
    assert fill.filled.tolist() == [[False, True, False, True]] and fill.source[0, 1] == 0 and fill.source[0, 3] == 0
    filled_tensor, filled_range = network_input(points, projection, norm, fill)
    np.testing.assert_array_equal(filled_tensor[:, 0, 1], tensor[:, 0, 0])
    np.testing.assert_array_equal(filled_tensor[:, 0, 3], tensor[:, 0, 0])
    np.testing.assert_array_equal(filled_tensor[:, 0, ::2], tensor[:, 0, ::2])
    assert filled_range.tolist() == [[10, 10, 20, 10]]
    with pytest.raises(DataError, match="the projection is of 2 points"):
        network_input(points[:1], projection, norm)


@pytest.mark.parametrize("variant", KNNI_VARIANTS)
def test_the_pipelines_input_is_the_normalised_knni_range_image(kitti_sequence, variant):
    # The pipeline gathers its input from the points through KNNI on the LUT; the 5-channel
    # RangeImage path (build_range_image + knni) must give the same image.
    scan = SemanticKittiSequence(kitti_sequence, scans="2")[0]
    labels = dataset_config("semantickitti").classes.to_train(scan.labels)
    config = dataclasses.replace(PipelineConfig.from_dataset("semantickitti", width=1024), knni_variant=variant)
    prepared = Pipeline(config).preprocess(scan.points, labels=labels)
    image = knni(build_range_image(scan.points, prepared.projection, labels), config.knni_window, variant)
    assert image.filled.sum() > 500  # 926 at 64x1024
    np.testing.assert_array_equal(prepared.filled, image.filled)
    np.testing.assert_array_equal(prepared.labels, image.labels)
    np.testing.assert_array_equal(prepared.tensor[5], image.mask)
    means = np.array(config.normalization.means, np.float32)[:, None, None]
    stds = np.array(config.normalization.stds, np.float32)[:, None, None]
    expected = (image.values - means) / stds * image.mask
    np.testing.assert_allclose(prepared.tensor[:5], expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(prepared.range_image, image.values[0])  # B too: raw ranges averaged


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
    assert prepared.filled.any()
    owned = prepared.projection.pixel_point != -1
    assert (prepared.tensor[5] == (owned | prepared.filled)).all() and not (owned & prepared.filled).any()
    # feeding the true label image back: kept points get exactly their labels
    confidence_image = np.random.default_rng(0).random((64, 1024)).astype(np.float32)
    point_labels, confidence = pipeline.postprocess(prepared, prepared.labels, confidence_image)
    kept = prepared.projection.kept
    assert point_labels.dtype == np.uint16 and confidence.dtype == np.float32
    if postprocess != "knn":  # the vote may outvote a kept point's own pixel
        np.testing.assert_array_equal(point_labels[kept], labels[kept])
    np.testing.assert_array_equal(
        confidence[kept], confidence_image.ravel()[prepared.projection.pixel_index[kept]]
    )
    assert (point_labels == labels).mean() > 0.95
    assert "postprocess" in prepared.timings_ms
    assert pipeline.postprocess(prepared, prepared.labels)[1] is None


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
