"""``ScanLabeller`` without ROS: the warm-up compiles what a real scan needs (checked in a fresh
process), and models on spherical projection take no rings and the sensor's field of view."""

from __future__ import annotations

import dataclasses
import json
import logging
import subprocess
import sys

import numpy as np
import pytest

from fmvnet_core.data.bags import scan_cloud
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.projection.pipeline import Pipeline
from fmvnet_core.runtime.labeller import ScanLabeller, StartupError
from fmvnet_core.runtime.offline import node_parameters

from bag_helpers import random_model
from helpers import cloud_buffer
from ros_helpers import export_random_model

# Runs in its own interpreter, so that no other test has compiled a kernel before warm_up.
SCRIPT = """
import json, logging, sys
from fmvnet_core.scan import pointcloud as pc, ring_order, rings
from fmvnet_core.projection import postprocess, projection, range_image
from fmvnet_core.data.bags import scan_cloud
from fmvnet_core.data.bag_scans import kitti_scans
from fmvnet_core.config import dataset_config
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.runtime import scan_input, scan_io
from fmvnet_core.runtime.offline import node_parameters
from fmvnet_core.runtime.labeller import ScanLabeller

model, sequence_dir = sys.argv[1:]
kernels = {
    "to_degrees": rings._to_degrees, "rings_from_drops": rings._rings_from_drops, "elevations": ring_order._approximate_elevations_deg, "unfold": projection._unfold, "azimuth_columns": projection._azimuth_columns, "gather": range_image._gather,
    "knni": range_image._knni, "nla": postprocess._nla_lanes, "take": postprocess._take,
    "returns": scan_input._returns, "write_predictions": scan_io._write_predictions,
}
labeller = ScanLabeller(node_parameters(None, {"model_path": model, "max_points": 200000}), logging.getLogger())
before = {name: len(kernel.signatures) for name, kernel in kernels.items()}
seconds = labeller.warm_up()
warmed = {name: len(kernel.signatures) for name, kernel in kernels.items()}
sequence = SemanticKittiSequence(sequence_dir, "0-0")
scan = next(kitti_scans(sequence, dataset_config(sequence.dataset).sensor, 0.0, skew=False))
cloud = scan_cloud(scan.points, scan.ring_index, scan.time)  # the fmvnet kitti2bag layout
fields, step, data = pc.array_to_cloud(cloud)
result = labeller.label(pc.CloudBuffer(data, tuple(fields), cloud.size, 1, step, cloud.size * step))
labeller.labelled_cloud(result)
after = {name: len(kernel.signatures) for name, kernel in kernels.items()}
print(json.dumps({"before": before, "warmed": warmed, "after": after, "seconds": seconds,
                  "labelled": int(result.labels.size), "points": int(cloud.size)}))
"""


def test_warm_up_compiles_every_loop_a_real_scan_needs(kitti_sequence, tmp_path_factory):
    model = random_model(tmp_path_factory, kitti_sequence)
    run = subprocess.run([sys.executable, "-c", SCRIPT, str(model), str(kitti_sequence)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert all(count == 0 for count in result["before"].values()), result
    assert all(count >= 1 for count in result["warmed"].values()), result
    assert result["after"] == result["warmed"], "the real scan compiled a loop the warm-up did not"
    assert result["seconds"] > 0 and result["labelled"] == result["points"]


def test_a_model_on_spherical_projection_ignores_rings_and_uses_the_sensor_fov(kitti_sequence, tmp_path):
    scan = SemanticKittiSequence(kitti_sequence, "0-0")[0]
    model = export_random_model(tmp_path / "sp.onnx", "semantickitti", 64, 256, [scan.points], [None], projection="sp")
    params = node_parameters(None, {"model_path": str(model), "max_points": 200000,
                                    "fov_up_deg": 2.5, "fov_down_deg": -24.0})
    labeller = ScanLabeller(params, logging.getLogger())
    assert labeller.pipeline is labeller.sp_pipeline
    assert (labeller.pipeline.config.fov_up_deg, labeller.pipeline.config.fov_down_deg) == (2.5, -24.0)
    # Ring values far out of range would reject the scan under SU++; SP never reads them.
    cloud = scan_cloud(scan.points, np.full(len(scan.points), 200), np.zeros(len(scan.points), np.float32))
    result = labeller.label(cloud_buffer(cloud))
    expected = Pipeline(dataclasses.replace(labeller.engine.pipeline_config, fov_up_deg=2.5, fov_down_deg=-24.0))
    prepared = expected.preprocess(scan.points)
    np.testing.assert_array_equal(result.prepared.tensor, prepared.tensor)
    label_image, confidence_image = labeller.engine.run(prepared.tensor)
    np.testing.assert_array_equal(result.labels, expected.postprocess(prepared, label_image, confidence_image)[0])


def _kitti_labeller(model, **overrides):
    return ScanLabeller(node_parameters(None, {"model_path": str(model), "max_points": 200000, **overrides}),
                        logging.getLogger("test_labeller"))


def _kitti_scan(sequence):
    from fmvnet_core.scan.readers import read_kitti_scan
    from fmvnet_core.scan.rings import ring_indices

    points = read_kitti_scan(sequence / "velodyne" / "000000.bin")
    return points, ring_indices(points).ring_index


def test_a_32_ring_cloud_into_a_64_row_model_is_refused_on_its_first_scan(kitti_sequence, nuscenes_scan,
                                                                          tmp_path_factory):
    from fmvnet_core.runtime.scan_input import ScanRejected
    from fmvnet_core.scan.readers import read_nuscenes_scan

    # No sensor parameters at all: the 32 rings come from the data.
    labeller = _kitti_labeller(random_model(tmp_path_factory, kitti_sequence))
    points, ring = read_nuscenes_scan(nuscenes_scan)
    cloud = scan_cloud(points, ring, np.zeros(len(points), np.float32))
    with pytest.raises(ScanRejected) as err:
        labeller.label(cloud_buffer(cloud))
    assert err.value.kind == "ring_count"
    message = str(err.value)
    assert message.startswith("the cloud has 32 rings ('ring' values 0..31) but ") and "needs 64" in message
    assert "fmvnet export --sensor " in message and "hdl32e" in message and "vlp32c" in message


@pytest.mark.parametrize(("scale", "advice"), [
    (255.0, "above the model's training range 0..1: if the driver's intensities run 0..255, set intensity_scale:=0.003921568627"),
    (1 / 255, "far below the model's training range 0..1: if the driver's intensities run 0..1, set intensity_scale:=1"),
])
def test_intensities_outside_the_training_range_are_warned_once_with_the_scale_to_set(
        kitti_sequence, tmp_path_factory, caplog, scale, advice):
    labeller = _kitti_labeller(random_model(tmp_path_factory, kitti_sequence))
    points, ring = _kitti_scan(kitti_sequence)
    points[:, 3] *= np.float32(scale)  # what a driver with another intensity range publishes
    cloud = cloud_buffer(scan_cloud(points, ring, np.zeros(len(points), np.float32)))
    with caplog.at_level(logging.WARNING, logger="test_labeller"):
        labeller.label(cloud)
        labeller.label(cloud)
    warnings = [r.getMessage() for r in caplog.records if "intensity reaches" in r.getMessage()]
    assert len(warnings) == 1 and advice in warnings[0], warnings


def test_a_model_giving_non_finite_outputs_is_never_published_as_labels(kitti_sequence, tmp_path):
    import onnx
    from onnx import numpy_helper

    from fmvnet_core.runtime.scan_input import ScanRejected

    points, ring = _kitti_scan(kitti_sequence)
    model = export_random_model(tmp_path / "m.onnx", "semantickitti", 64, 256, [points], [ring])
    graph = onnx.load(model)
    for tensor in graph.graph.initializer:  # NaN weights, as a diverged training run leaves them
        values = numpy_helper.to_array(tensor)
        if values.dtype == np.float32 and values.size > 1:
            tensor.CopyFrom(numpy_helper.from_array(np.full_like(values, np.nan), tensor.name))
    onnx.save(graph, model)
    labeller = _kitti_labeller(model)
    with pytest.raises(ScanRejected) as err:
        labeller.label(cloud_buffer(scan_cloud(points, ring, np.zeros(len(points), np.float32))))
    assert err.value.kind == "non_finite_output"
    assert "non-finite or impossible confidences" in str(err.value) and "labels not published" in str(err.value)
    # The node finds out before its first scan: its warm-up stops it, naming the parameter.
    with pytest.raises(StartupError, match=r"parameter model_path: m.onnx failed on the warm-up scan: "):
        labeller.warm_up()


def test_retune_takes_the_live_input_parameters_from_the_next_scan(kitti_sequence, tmp_path_factory, caplog):
    from fmvnet_core.runtime.scan_input import ScanRejected

    labeller = _kitti_labeller(random_model(tmp_path_factory, kitti_sequence))
    points, ring = _kitti_scan(kitti_sequence)
    cloud = cloud_buffer(scan_cloud(points, ring, np.zeros(len(points), np.float32)))
    before = labeller.label(cloud)
    np.testing.assert_array_equal(before.scan.points[:, 3], points[:, 3])
    labeller.retune(node_parameters(None, {"model_path": "elsewhere.onnx", "max_points": 200000,
                                           "intensity_scale": 255.0, "ring_field": "channel"}))
    # The scale applies from the next scan; the read-only ones (model, ring field) stay as built.
    with caplog.at_level(logging.WARNING, logger="test_labeller"):
        after = labeller.label(cloud)
    np.testing.assert_allclose(after.scan.points[:, 3], points[:, 3] * 255.0, rtol=1e-6)
    assert labeller.settings.ring_field == "ring" and labeller.model_path.name == "fast_fmvnet_64x256.onnx"
    assert any("intensity reaches" in r.getMessage() for r in caplog.records)  # checked again for the new scale
    labeller.retune(node_parameters(None, {"max_points": 1000}))
    with pytest.raises(ScanRejected) as err:
        labeller.label(cloud)
    assert err.value.kind == "too_many_points"
