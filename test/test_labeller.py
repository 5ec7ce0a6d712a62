"""``ScanLabeller`` without ROS: the warm-up compiles what a real scan needs (checked in a fresh
process), and models on spherical projection take no rings and the sensor's field of view."""

from __future__ import annotations

import dataclasses
import json
import logging
import subprocess
import sys

import numpy as np

from bag_helpers import random_model
from fmvnet_core import pointcloud as pc
from fmvnet_core.bags import scan_cloud
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.pipeline import Pipeline
from fmvnet_ros.offline import node_parameters
from fmvnet_ros.labeller import ScanLabeller
from ros_helpers import export_random_model

# Runs in its own interpreter, so that no other test has compiled a kernel before warm_up.
SCRIPT = """
import json, logging, sys
from fmvnet_core import pointcloud as pc, postprocess, projection, range_image, rings
from fmvnet_core.bags import scan_cloud
from fmvnet_core.bag_scans import kitti_scans
from fmvnet_core.config import dataset_config
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_ros import scan_io
from fmvnet_ros.offline import node_parameters
from fmvnet_ros.labeller import ScanLabeller

model, sequence_dir = sys.argv[1:]
kernels = {
    "to_degrees": rings._to_degrees, "rings_from_drops": rings._rings_from_drops, "unfold": projection._unfold, "gather": range_image._gather,
    "knni": range_image._knni, "nla": postprocess._nla,
    "returns": scan_io._returns, "write_predictions": scan_io._write_predictions,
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
scan_io.write_labelled(result.scan, result.labels, result.confidence, labeller.packed_colors)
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
    fields, step, data = pc.array_to_cloud(cloud)
    result = labeller.label(pc.CloudBuffer(data, tuple(fields), cloud.size, 1, step, cloud.size * step))
    expected = Pipeline(dataclasses.replace(labeller.engine.pipeline_config, fov_up_deg=2.5, fov_down_deg=-24.0))
    prepared = expected.preprocess(scan.points)
    np.testing.assert_array_equal(result.prepared.tensor, prepared.tensor)
    label_image, confidence_image = labeller.engine.run(prepared.tensor)
    np.testing.assert_array_equal(result.labels, expected.postprocess(prepared, label_image, confidence_image)[0])
