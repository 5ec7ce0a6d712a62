"""Rows by elevation (issue 13): whatever a source numbers its rings, SU++ puts the top beam in
row 0, on the real SemanticKITTI and nuScenes scans; ``fmvnet export --sensor`` for any sensor."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fmvnet_core.config import sensor_profile
from fmvnet_core.datasets.nuscenes import NuScenesSequence
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.datasets.simulated import SimulatedSequence
from fmvnet_core.errors import DataError
from fmvnet_core.inference.engine import InferenceEngine, read_metadata
from fmvnet_core.inference.metadata import ModelMetadata
from fmvnet_core.projection.pipeline import Pipeline, PipelineConfig
from fmvnet_core.scan import ring_order as ring_order_module
from fmvnet_core.scan.readers import read_nuscenes_scan
from fmvnet_core.scan.ring_order import MONOTONIC_RANK_CORRELATION, RING_ORDERS, RingOrder, learn_ring_order, ring_elevations_deg, top_first_rows
from fmvnet_core.scan.rings import ring_indices
from fmvnet_core.simulation.simulator import SensorModel, simulate_sequence
from fmvnet_ros.cli import main as fmvnet


@pytest.fixture(scope="module")
def kitti_scan(kitti_sequence):
    """(points, RIG rings: top-first) of SemanticKITTI 00/000000."""
    points = SemanticKittiSequence(kitti_sequence, "0")[0].points
    return points, ring_indices(points).ring_index


def _numberings(rings: np.ndarray, num_rings: int) -> dict[str, np.ndarray]:
    """The same rings numbered as other drivers do: bottom-first, and interleaved laser ids."""
    permutation = np.random.default_rng(13).permutation(num_rings).astype(np.int32)
    return {"bottom-first": num_rings - 1 - rings, "interleaved": permutation[rings]}


def test_ring_elevations_are_the_medians_of_each_ring(kitti_scan):
    points, rings = kitti_scan
    xyz = points[:, :3].astype(np.float64)
    elevation = np.degrees(np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1])))
    expected = [np.median(elevation[rings == ring]) for ring in range(64)]
    np.testing.assert_allclose(ring_elevations_deg(points, rings, 66), [*expected, np.nan, np.nan], atol=1e-9)


def _consistent_by_numpy(order: RingOrder, points: np.ndarray, ring_index: np.ndarray, stride: int) -> bool:
    """RingOrder.consistent as it was before the approximate elevations: numpy's medians throughout."""
    by_row = np.empty(order.num_rings)
    by_row[order.lut] = ring_elevations_deg(points, ring_index, order.num_rings, stride)
    populated = np.isfinite(by_row)
    return ring_order_module._rank_correlation(np.flatnonzero(populated), by_row[populated]) <= -MONOTONIC_RANK_CORRELATION


def test_approximate_elevations_are_numpys_to_the_margin(kitti_sequence):
    sequence = SemanticKittiSequence(kitti_sequence)
    rng = np.random.default_rng(5)
    odd = rng.normal(size=(5000, 4)) * 10.0 ** rng.uniform(-30, 30, (5000, 1))
    odd[:8, :3] = [[0, 0, 1], [0, 0, -1], [1, 0, 0], [0, -1, 0], [1, 1, 1e-30], [0, 0, 0], [-0.0, 0, -0.0], [3e38, 3e38, 3e38]]
    for points in [sequence[index].points for index in range(len(sequence))] + [odd.astype(np.float32)]:
        for stride in (1, 13):
            xyz = points[::stride, :3].astype(np.float64)
            expected = np.degrees(np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1])))
            elevation, finite = ring_order_module._approximate_elevations_deg(points, stride)
            assert finite
            assert np.abs(elevation - expected).max() < ring_order_module.ELEVATION_MARGIN_DEG / 10


def test_consistent_decides_as_numpys_medians_do(kitti_sequence):
    # top-first, bottom-first, a shuffle, and orders two, three, four... rings off the true one
    sequence = SemanticKittiSequence(kitti_sequence)
    rng = np.random.default_rng(7)
    luts = [np.arange(64), np.arange(64)[::-1], rng.permutation(64)]
    for swaps in range(1, 40, 3):
        lut = np.arange(64)
        for _ in range(swaps):
            a, b = rng.integers(0, 64, 2)
            lut[[a, b]] = lut[[b, a]]
        luts.append(lut)
    seen = set()
    for index in range(len(sequence)):
        points = sequence[index].points
        ring_index = ring_indices(points).ring_index
        for lut in luts:
            order = RingOrder(lut.astype(np.int32), "interleaved", np.zeros(64))
            for stride in (1, 13):
                verdict = order.consistent(points, ring_index, stride)
                assert verdict == _consistent_by_numpy(order, points, ring_index, stride)
                seen.add(verdict)
    assert seen == {True, False}


def test_consistent_falls_back_to_numpy_where_rings_lie_too_close():
    # rings 0 and 1 at the same elevation: their order is numpy's to decide, and the answer is its
    rng = np.random.default_rng(3)
    azimuth = rng.uniform(0, 2 * np.pi, 400)
    elevation = np.radians(np.repeat([10.0, 10.0, 5.0, 0.0], 100))
    points = np.column_stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                              np.sin(elevation), np.zeros(400)]).astype(np.float32) * 20
    ring_index = np.repeat(np.arange(4), 100)
    for lut in (np.arange(4), np.array([1, 0, 2, 3]), np.arange(4)[::-1]):
        order = RingOrder(lut.astype(np.int32), "interleaved", np.zeros(4))
        assert order.consistent(points, ring_index, 1) == _consistent_by_numpy(order, points, ring_index, 1)


def test_kitti_rings_stay_top_first(kitti_scan):
    points, rings = kitti_scan
    for mode in ("auto", "by_elevation"):
        order = learn_ring_order(points, rings, 64, mode)
        np.testing.assert_array_equal(order.lut, np.arange(64))
        assert order.describe() == "ring order: top-first, 64 rings, elevations -23.7..2.6 deg"
        assert order.consistent(points, rings)


@pytest.mark.parametrize("numbering", ["bottom-first", "interleaved"])
def test_renumbered_kitti_scan_gives_the_same_range_image(kitti_scan, numbering):
    points, rings = kitti_scan
    renumbered = _numberings(rings, 64)[numbering]
    pipeline = Pipeline(PipelineConfig.from_dataset("semantickitti", width=512))
    original = pipeline.preprocess(points)  # RIG's rings, as the paper's SU++
    for mode in ("auto", "by_elevation"):
        order = learn_ring_order(points, renumbered, 64, mode)
        assert order.kind == numbering
        np.testing.assert_array_equal(order.rows(renumbered), rings)
        assert order.consistent(points, renumbered)
        prepared = pipeline.preprocess(points, order.rows(renumbered))
        assert prepared.tensor.tobytes() == original.tensor.tobytes()
        np.testing.assert_array_equal(prepared.projection.v, original.projection.v)
    # The ring value as the row, unchanged, is the upside-down or shuffled image the issue saw.
    assert pipeline.preprocess(points, renumbered).tensor.tobytes() != original.tensor.tobytes()
    assert not learn_ring_order(points, rings, 64).consistent(points, renumbered)


def test_nuscenes_rings_come_out_top_first(nuscenes_scan):
    points, stored = read_nuscenes_scan(nuscenes_scan)
    order = learn_ring_order(points, stored, 32)
    assert order.describe() == "ring order: bottom-first, 32 rings, elevations -30.6..10.6 deg"
    assert order.elevations_deg[0] == pytest.approx(-30.6, abs=0.05)
    scan = NuScenesSequence(nuscenes_scan.parent)[0]  # what training, eval, stats and export read
    np.testing.assert_array_equal(scan.ring_index, 31 - stored)
    by_row = ring_elevations_deg(points, scan.ring_index, 32)
    assert np.all(np.diff(by_row) < 0)  # row 0 is the top beam


def test_simulated_vlp32c_bottom_first_describe():
    sweep = simulate_sequence(1, 7, speed_mps=0.0, sensor=SensorModel.from_profile(sensor_profile("vlp32c")))[0]
    bottom_first = 31 - sweep.ring_index
    order = learn_ring_order(sweep.raw_points, bottom_first, 32, "auto")
    assert order.describe() == "ring order: bottom-first, 32 rings, elevations -25.0..15.0 deg"
    np.testing.assert_array_equal(top_first_rows(sweep.raw_points, bottom_first, 32), sweep.ring_index)


def test_pinned_orders_ignore_the_elevations(kitti_scan):
    points, rings = kitti_scan
    bottom_first = 63 - rings
    np.testing.assert_array_equal(learn_ring_order(points, bottom_first, 64, "top_first").rows(bottom_first), bottom_first)
    np.testing.assert_array_equal(learn_ring_order(points, rings, 64, "bottom_first").rows(rings), bottom_first)
    assert set(RING_ORDERS) == {"auto", "top_first", "bottom_first", "by_elevation"}


def test_rings_without_points_get_a_row(kitti_scan):
    points, rings = kitti_scan
    # Drop the points of the top ring (a beam into the sky) and of one in the middle.
    keep = (rings != 0) & (rings != 30)
    points, rings = points[keep], rings[keep]
    bottom_first = 63 - rings
    # auto: the medians still fall (or rise) with the ring value, so the numbering is exact.
    np.testing.assert_array_equal(learn_ring_order(points, rings, 64, "auto").lut, np.arange(64))
    np.testing.assert_array_equal(learn_ring_order(points, bottom_first, 64, "auto").lut, np.arange(64)[::-1])
    # by_elevation: the rings without points take the top rows, in ring-value order.
    lut = learn_ring_order(points, rings, 64, "by_elevation").lut
    assert sorted(lut) == list(range(64))
    assert (lut[0], lut[30]) == (0, 1)
    np.testing.assert_array_equal(lut[1:30], np.arange(2, 31))


def test_bad_rings_are_refused_naming_the_fix(kitti_scan):
    points, rings = kitti_scan
    with pytest.raises(DataError, match=r"scan 000000: ring values 0\.\.63 do not fit 32 rows .*fmvnet export --sensor"):
        learn_ring_order(points, rings, 32, source="scan 000000")
    few = rings < 3
    with pytest.raises(DataError, match=r"only 3 of 64 rings have points.*ring_order: top_first"):
        learn_ring_order(points[few], rings[few], 64, "by_elevation")
    assert learn_ring_order(points[few], rings[few], 64, "top_first").kind == "top-first"
    order = learn_ring_order(points, rings, 64)
    with pytest.raises(DataError, match=r"cloud 7: ring values 0\.\.64 do not fit 64 rows"):
        order.rows(np.array([0, 64]), "cloud 7")
    assert not order.consistent(points[:2], np.array([0, 64]))
    with pytest.raises(ValueError, match="mode 'upside_down' is not one of"):
        learn_ring_order(points, rings, 64, "upside_down")


@pytest.mark.slow
def test_export_for_vlp32c_labels_a_simulated_32_ring_cloud(tmp_path, capsys):
    out = tmp_path / "vlp32c.onnx"
    assert fmvnet(["export", "--random-init", "fast_fmvnet", "--sensor", "vlp32c", "--width", "512",
                   "--verify-range", "0-0", str(out)]) == 0
    assert "simulated vlp32c 0" in capsys.readouterr().out
    engine = InferenceEngine(out, precision="fp32")
    meta = engine.metadata
    assert (meta.dataset, meta.num_classes, meta.sensor, meta.intensity_range) == ("semantickitti", 20, "vlp32c", (0.0, 1.0))
    config = engine.pipeline_config
    assert (config.height, config.width, config.fov_up_deg, config.fov_down_deg) == (32, 512, 15.0, -25.0)
    # A 32-ring cloud as a Velodyne driver numbers it (bottom-first), of a street export did not see.
    sweep = simulate_sequence(1, 4242, sensor=SensorModel.from_profile(sensor_profile("vlp32c")))[0]
    bottom_first = 31 - sweep.ring_index
    order = learn_ring_order(sweep.deskewed_points, bottom_first, config.height)
    pipeline = Pipeline(config)
    prepared = pipeline.preprocess(sweep.deskewed_points, order.rows(bottom_first))
    labels, confidence = pipeline.postprocess(prepared, *engine.run(prepared.tensor))
    assert labels.shape == (len(sweep.deskewed_points),) and int(labels.max()) < meta.num_classes
    assert confidence is not None and np.all((confidence > 0) & (confidence <= 1))
    # Files written before the sensor field read as their dataset's sensor and intensities.
    data = json.loads(read_metadata(out).to_json())
    del data["sensor"], data["intensity_range"]
    older = ModelMetadata.from_json(json.dumps(data))
    assert (older.training_sensor, older.training_intensity_range) == ("hdl64e", (0.0, 1.0))
    assert (meta.training_sensor, meta.training_intensity_range) == ("vlp32c", (0.0, 1.0))


def test_export_refuses_scans_of_another_sensor(tmp_path, kitti_sequence, capsys):
    out = tmp_path / "vlp32c.onnx"
    assert fmvnet(["export", "--random-init", "fast_fmvnet", "--sensor", "vlp32c", "--width", "512",
                   "--verify-scans", str(kitti_sequence), "--verify-range", "0-0", str(out)]) == 1
    printed = capsys.readouterr().err  # the command's one error line
    assert printed.startswith("fmvnet export: error: --verify-scans ")
    assert "ring index 63 does not fit a range image of height 32" in printed
    assert "give scans of the vlp32c (32 rings), or leave --verify-scans out" in printed and not out.exists()


def test_training_data_for_a_sensor():
    config = PipelineConfig.from_dataset("semantickitti", width=256, sensor="vlp16")
    assert (config.height, config.width, config.normalization) == (16, 256, PipelineConfig.from_dataset("semantickitti").normalization)
    sequence = SimulatedSequence([1000], sensor="vlp16")
    scan = sequence[0]
    assert int(scan.ring_index.max()) == 15 and "sensor vlp16" in sequence.description
    assert sequence.cache_identity(0)["sensor"] != SimulatedSequence([1000], sensor="vlp32c").cache_identity(0)["sensor"]
    assert Pipeline(config).preprocess(scan.points, scan.ring_index).tensor.shape == (6, 16, 256)
