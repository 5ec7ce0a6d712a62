"""The node's numpy side (fmvnet_core.runtime.scan_io) on real scans, without ROS."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fmvnet_core.runtime.scan_input import InputSettings, ScanRejected, read_scan
from fmvnet_core.runtime.scan_io import filtered_mask, labelled_layout, write_filtered, write_labelled
from fmvnet_core.scan import pointcloud as pc
from fmvnet_core.scan.readers import read_kitti_scan
from fmvnet_core.scan.rings import azimuth_deg, ring_indices

from helpers import cloud_buffer, structured_cloud

SETTINGS = InputSettings(ring_field="ring", intensity_field="intensity", intensity_scale=1.0, time_field="time",
                         time_scale=1.0, num_rings=64, max_ring_points=2180, min_points=100, max_points=300_000,
                         missing_ring="rig")


def _layout(names, formats, offsets, itemsize):
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": itemsize})


def _read(cloud: np.ndarray, settings: InputSettings = SETTINGS, height: int = 1, ring_order: str = "auto"):
    return read_scan(cloud_buffer(cloud, height), settings, ring_order)


@pytest.fixture(scope="module")
def kitti(kitti_sequence):
    points = read_kitti_scan(kitti_sequence / "velodyne" / "000000.bin")
    return points, ring_indices(points).ring_index


def test_ring_field_cloud_gives_points_and_rings_unchanged(kitti):
    points, ring = kitti
    dtype = _layout(["x", "y", "z", "intensity", "ring"], ["<f4"] * 4 + ["<u2"], [0, 4, 8, 12, 16], 20)
    cloud = structured_cloud(points, dtype)
    cloud["ring"] = ring
    scan = _read(cloud)
    assert scan.valid is None and scan.ring_source == "field" and scan.rel_time is None
    np.testing.assert_array_equal(scan.points, points)
    np.testing.assert_array_equal(scan.rows, ring)


@pytest.mark.parametrize(("policy", "source"), [("rig", "rig"), ("sp", "none")])
def test_cloud_without_rings_follows_missing_ring(kitti, policy, source):
    points, ring = kitti
    dtype = _layout(["x", "y", "z", "i"], ["<f4"] * 4, [0, 4, 8, 12], 16)  # kitti2bag names it i
    cloud = structured_cloud(points, _layout(["x", "y", "z", "intensity"], ["<f4"] * 4, [0, 4, 8, 12], 16)).view(dtype)
    scan = _read(cloud, dataclasses.replace(SETTINGS, intensity_field="i", missing_ring=policy))
    assert scan.ring_source == source
    if policy == "rig":
        np.testing.assert_array_equal(scan.rows, ring)
        np.testing.assert_array_equal(scan.azimuth, azimuth_deg(points))  # for SU++ to reuse
    else:
        assert scan.rows is None and scan.azimuth is None
    with pytest.raises(ScanRejected) as err:
        _read(cloud, dataclasses.replace(SETTINGS, intensity_field="i", missing_ring="reject"))
    assert err.value.kind == "missing_ring"
    with pytest.raises(ScanRejected, match="no intensity field 'intensity'") as err:
        _read(cloud)
    assert err.value.kind == "missing_intensity"


def test_rings_are_not_read_for_models_on_spherical_projection(kitti):
    points, _ = kitti
    dtype = _layout(["x", "y", "z", "intensity", "ring"], ["<f4"] * 4 + ["<u2"], [0, 4, 8, 12, 16], 20)
    cloud = structured_cloud(points, dtype)
    cloud["ring"] = 99  # out of range for 64 rings: would be rejected if the rings were read
    scan = _read(cloud, dataclasses.replace(SETTINGS, read_rings=False))
    assert scan.rows is None and scan.ring_source == "none"
    with pytest.raises(ScanRejected) as err:
        _read(cloud)
    assert err.value.kind == "ring_range"


def test_a_non_finite_time_field_is_rejected_naming_the_field(kitti):
    points, ring = kitti
    dtype = _layout(["x", "y", "z", "intensity", "time", "ring"], ["<f4"] * 5 + ["<u2"], [0, 4, 8, 12, 16, 20], 22)
    cloud = structured_cloud(points, dtype)
    cloud["ring"] = ring
    cloud["time"] = np.linspace(0.0, 0.1, len(points))
    np.testing.assert_allclose(_read(cloud).rel_time, np.linspace(0.0, 0.1, len(points)), atol=1e-7)
    cloud["time"][[7, 9]] = np.nan
    with pytest.raises(ScanRejected, match="time field 'time' is not finite at 2 valid points .first at valid point 7") as err:
        _read(cloud)
    assert err.value.kind == "non_finite_time"


def test_organised_cloud_rows_are_rings_and_missing_returns_are_left_out(kitti):
    points, _ = kitti
    height, width = 64, 100
    dtype = _layout(["x", "y", "z", "intensity", "t"], ["<f4", "<f4", "<f4", "<u2", "<u4"], [0, 4, 8, 12, 16], 24)
    cloud = np.zeros(height * width, dtype=dtype)
    picked = points[: height * width]
    cloud["x"], cloud["y"], cloud["z"] = picked[:, 0], picked[:, 1], picked[:, 2]
    cloud["intensity"] = np.arange(height * width) % 256
    cloud["t"] = np.arange(height * width) * 1000  # ns
    cloud[["x", "y", "z"]][::3] = (0.0, 0.0, 0.0)  # Ouster: missing return = zeros
    cloud["x"][1::3], cloud["y"][1::3], cloud["z"][1::3] = np.nan, np.nan, np.nan  # others: NaN
    settings = dataclasses.replace(SETTINGS, intensity_scale=1 / 255, time_field="t", time_scale=1e-9)
    scan = _read(cloud, settings, height, "top_first")  # KITTI's first points in rows: no elevation order to learn
    expected_valid = np.arange(height * width) % 3 == 2
    np.testing.assert_array_equal(scan.valid, expected_valid)
    assert scan.ring_source == "row"
    np.testing.assert_array_equal(scan.rows, (np.arange(height * width) // width)[expected_valid])
    np.testing.assert_allclose(scan.points[:, 3], (np.arange(height * width) % 256)[expected_valid] / 255, rtol=1e-6)
    np.testing.assert_allclose(scan.rel_time, (np.arange(height * width)[expected_valid] - 2) * 1e-6)
    with pytest.raises(ScanRejected, match="organised cloud has 32 rows") as err:
        _read(cloud[: 32 * width], settings, 32)
    assert err.value.kind == "organised_rows"


def test_labelled_output_keeps_every_input_byte_and_labels_only_valid_points(kitti):
    points, ring = kitti
    dtype = _layout(["x", "y", "z", "intensity", "ring"], ["<f4"] * 4 + ["<u2"], [0, 4, 8, 12, 16], 22)
    cloud = structured_cloud(points, dtype)
    cloud["ring"] = ring
    raw = cloud.view(np.uint8).reshape(len(cloud), 22)
    raw[:, 18:] = np.arange(4, dtype=np.uint8) + 200  # padding bytes must survive too
    cloud["x"][5] = cloud["y"][5] = cloud["z"][5] = np.nan
    scan = _read(cloud)
    valid_labels = (np.arange(len(points) - 1) % 20).astype(np.uint16)
    confidence = np.linspace(0.1, 1.0, len(points) - 1, dtype=np.float32)
    colors = np.arange(60, dtype=np.uint8).reshape(20, 3)
    labelled = write_labelled(cloud_buffer(cloud), scan, valid_labels, confidence, pc.pack_rgb(colors))
    assert labelled.point_step == 36 and [f.name for f in labelled.fields][-3:] == ["rgb", "confidence", "label"]
    assert (labelled.width, labelled.height, labelled.row_step) == (len(cloud), 1, 36 * len(cloud))
    out = np.frombuffer(labelled.data, dtype=pc.fields_to_dtype(labelled.fields, labelled.point_step))
    np.testing.assert_array_equal(out.view(np.uint8).reshape(len(cloud), 36)[:, :22], raw)
    assert out["label"][5] == 0 and out["confidence"][5] == 0
    np.testing.assert_array_equal(np.delete(out["label"], 5), valid_labels)
    np.testing.assert_array_equal(np.delete(out["confidence"], 5), confidence)
    np.testing.assert_array_equal(pc.unpack_rgb(out["rgb"]), colors[out["label"]])
    keep = out["label"] % 2 == 1
    filtered = write_filtered(scan, keep)
    assert filtered.width == keep.sum() and bytes(filtered.data) == raw[keep].tobytes()


def test_an_input_label_field_is_kept_as_input_label(kitti_sequence, kitti):
    from fmvnet_core.scan.readers import read_kitti_labels

    points, ring = kitti
    truth = read_kitti_labels(kitti_sequence / "labels" / "000000.label", len(points)) & 0xFFFF
    dtype = _layout(["x", "y", "z", "intensity", "ring", "label"], ["<f4"] * 4 + ["<u2", "<u2"],
                    [0, 4, 8, 12, 16, 18], 20)  # kitti2bag: ground truth in a uint16 'label'
    cloud = structured_cloud(points, dtype)
    cloud["ring"], cloud["label"] = ring, truth
    scan = _read(cloud)
    predicted = (np.arange(len(points)) % 20).astype(np.uint16)
    labelled = write_labelled(cloud_buffer(cloud), scan, predicted, np.ones(len(points), np.float32),
                              pc.pack_rgb(np.zeros((20, 3), np.uint8)))
    assert labelled_layout(scan.fields, scan.point_step).renamed == ("label",)
    out = np.frombuffer(labelled.data, dtype=pc.fields_to_dtype(labelled.fields, labelled.point_step))
    np.testing.assert_array_equal(out["input_label"], truth)
    np.testing.assert_array_equal(out["label"], predicted)


def test_filtered_mask_removes_classes_missing_returns_and_the_crop_box(kitti):
    points, _ = kitti
    dtype = _layout(["x", "y", "z", "intensity"], ["<f4"] * 4, [0, 4, 8, 12], 16)
    cloud = structured_cloud(points, dtype)
    cloud["x"][:10] = np.nan
    cloud["y"][:10] = np.nan
    cloud["z"][:10] = np.nan
    scan = _read(cloud, dataclasses.replace(SETTINGS, missing_ring="sp"))
    labels = (np.arange(len(points) - 10) % 3).astype(np.uint16)
    keep = filtered_mask(scan, labels, np.array([0]), None)
    assert not keep[:10].any()
    np.testing.assert_array_equal(keep[10:], labels != 0)
    keep = filtered_mask(scan, labels, np.array([2]), None)
    assert keep[:10].all()
    box = np.array([-5.0, -3.0, -3.0, 5.0, 3.0, 3.0], dtype=np.float32)
    keep = filtered_mask(scan, labels, np.array([2]), box)
    xyz = points[10:, :3]
    inside = (np.abs(xyz[:, 0]) <= 5) & (np.abs(xyz[:, 1]) <= 3) & (np.abs(xyz[:, 2]) <= 3)
    assert inside.any()
    np.testing.assert_array_equal(keep[10:], (labels != 2) & ~inside)


def test_every_rejection_kind_is_listed_raised_and_documented():
    """The kinds raised (ScanRejected, the node's _reject, CloudError's, RingRejected's) are exactly
    the listed ones, and the README names each."""
    import ast
    from pathlib import Path

    from fmvnet_core.runtime.scan_input import REJECTIONS

    repo = Path(__file__).resolve().parent.parent
    raised = set()
    for path in [*(repo / "fmvnet_ros").rglob("*.py"), *(repo / "fmvnet_core" / "runtime").rglob("*.py"),
                 repo / "fmvnet_core" / "scan" / "pointcloud.py", repo / "fmvnet_core" / "scan" / "ring_source.py"]:
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.Call):
                continue
            name = getattr(node.func, "id", getattr(node.func, "attr", None))
            position = {"ScanRejected": 0, "_reject": 1, "CloudError": 1, "RingRejected": 0}.get(name)
            if position is None:
                continue
            if name == "CloudError" and len(node.args) == 1:
                raised.add("fields")  # its default kind
            elif isinstance(node.args[position], ast.Constant):
                raised.add(node.args[position].value)
    assert raised == set(REJECTIONS)
    readme = (repo / "README.md").read_text()
    assert [kind for kind in REJECTIONS if f"`{kind}`" not in readme] == []
