"""The ring resolver (fmvnet_core.scan.ring_source) on real clouds: each RingSource, the rows it
gives (top beam in row 0, what SU++ projects) and the count and order checks."""

from __future__ import annotations

import numpy as np
import pytest

from fmvnet_core.scan.readers import read_kitti_scan, read_nuscenes_scan
from fmvnet_core.scan.ring_order import ring_elevations_deg
from fmvnet_core.scan.ring_source import RingRejected, RingRules, RingSource, resolve_rings
from fmvnet_core.scan.rings import azimuth_deg, ring_indices

from ouster_recordings import OUSTER_BAG, read_ouster_frame
from velodyne_recordings import VLP16_BAG, read_vlp16_scans, xyz_of


def _rules(num_rings: int, **changes) -> RingRules:
    return RingRules(**{"ring_field": "ring", "num_rings": num_rings, "max_ring_points": 4500, "missing_ring": "rig",
                        "model_name": "model.onnx", **changes})


def _points(xyz: np.ndarray) -> np.ndarray:
    return np.column_stack([xyz, np.zeros(len(xyz))]).astype(np.float32)


def _resolve(points, field, rules, height=1, valid=None, known=None, names=("x", "y", "z", "intensity")):
    return resolve_rings(field, height, len(points) if height == 1 else len(valid) // height, valid,
                         points, names, rules, known)


def _falls_row_by_row(points: np.ndarray, rows: np.ndarray, num_rings: int) -> bool:
    """The rows' median elevations fall from row 0 down (rows without points not judged)."""
    medians = ring_elevations_deg(points, rows, num_rings)
    return bool(np.all(np.diff(medians[np.isfinite(medians)]) < 0))


@pytest.fixture(scope="module")
def kitti(kitti_sequence):
    return read_kitti_scan(kitti_sequence / "velodyne" / "000000.bin")


def test_a_kitti_scan_without_a_ring_field_gets_rig_rows(kitti):
    rings = _resolve(kitti, None, _rules(64))
    assert rings.source is RingSource.RIG and rings.order is None  # Alg. 1 numbers the top beam first
    np.testing.assert_array_equal(rings.rows, ring_indices(kitti).ring_index)
    np.testing.assert_array_equal(rings.azimuth, azimuth_deg(kitti))  # for SU++ to reuse
    assert _falls_row_by_row(kitti, rings.rows, 64)
    with pytest.raises(RingRejected, match="RIG failed .* more than 1000") as err:
        _resolve(kitti, None, _rules(64, max_ring_points=1000))
    assert err.value.kind == "rig_failed"


def test_without_rings_the_policy_says_spherical_projection_or_rejection(kitti):
    rings = _resolve(kitti, None, _rules(64, missing_ring="sp"))
    assert rings.source is RingSource.NONE and rings.rows is None and rings.azimuth is None
    with pytest.raises(RingRejected, match="; the cloud has a field 'channel'.*set ring_field:=channel") as err:
        _resolve(kitti, None, _rules(64, missing_ring="reject"), names=("x", "y", "z", "intensity", "channel"))
    assert err.value.kind == "missing_ring"


def test_the_bottom_first_nuscenes_ring_field_comes_out_top_first(nuscenes_scan):
    points, stored = read_nuscenes_scan(nuscenes_scan)
    rings = _resolve(points, stored, _rules(32))
    assert rings.source is RingSource.FIELD and rings.order is not None and rings.order.kind == "bottom-first"
    np.testing.assert_array_equal(rings.rows, 31 - stored)
    assert _falls_row_by_row(points, rings.rows, 32)
    # The next scan keeps the order while it fits (auto), and a pinned order is never relearned.
    assert _resolve(points, stored, _rules(32), known=rings.order).order is rings.order
    pinned = _resolve(points, stored, _rules(32, ring_order="top_first"))
    np.testing.assert_array_equal(pinned.rows, stored)
    assert _resolve(points, stored, _rules(32, ring_order="top_first"), known=rings.order).order is rings.order


def test_a_ring_field_that_does_not_fit_the_model_is_refused(nuscenes_scan):
    points, stored = read_nuscenes_scan(nuscenes_scan)
    with pytest.raises(RingRejected, match=r"the cloud has 32 rings \('ring' values 0..31\) but model.onnx needs 64 "
                                           r".*--sensor hdl32e\|") as err:
        _resolve(points, stored, _rules(64))
    assert err.value.kind == "ring_count"
    with pytest.raises(RingRejected, match="outside 0..15 .*the sensor profile has 16 rings") as err:
        _resolve(points, stored, _rules(16))
    assert err.value.kind == "ring_range"
    few = stored >= 24  # the highest ring is there, but a quarter of the rings only: too few to order
    with pytest.raises(RingRejected, match="only 8 of 32 rings have points") as err:
        _resolve(points[few], stored[few], _rules(32, ring_order="by_elevation"))
    assert err.value.kind == "ring_order"


def test_the_vlp16_ring_field_comes_out_top_first(shared_data):
    bag = shared_data / VLP16_BAG
    if not bag.is_dir():
        pytest.skip(f"VLP-16 recording {VLP16_BAG} not found under {shared_data}")
    _, scan_points, scans = read_vlp16_scans(bag)
    scan = scan_points[scans[-1]]
    points, ring = _points(xyz_of(scan)), scan["ring"]
    rings = _resolve(points, ring, _rules(16))
    assert rings.source is RingSource.FIELD and rings.order is not None and rings.order.kind == "bottom-first"
    np.testing.assert_array_equal(rings.rows, 15 - ring.astype(np.int32))
    assert rings.rows.dtype == np.int32 and _falls_row_by_row(points, rings.rows, 16)


def test_the_rows_of_an_organised_ouster_cloud_are_its_rings(shared_data):
    bag = shared_data / OUSTER_BAG
    if not bag.is_file():
        pytest.skip(f"Ouster recording {OUSTER_BAG} not found under {shared_data}")
    frame = read_ouster_frame(bag)
    height, width = frame.missing.shape
    valid = ~frame.missing.reshape(-1)
    points = _points(frame.xyz.reshape(-1, 3)[valid])
    rings = _resolve(points, None, _rules(height), height=height, valid=valid)
    assert rings.source is RingSource.ROW and rings.order is not None and rings.order.kind == "top-first"
    np.testing.assert_array_equal(rings.rows, np.repeat(np.arange(height), width)[valid])
    with pytest.raises(RingRejected, match=f"organised cloud has {height} rows and no 'ring' field") as err:
        _resolve(points, None, _rules(2 * height), height=height, valid=valid)
    assert err.value.kind == "organised_rows"


def test_ring_sources_print_as_the_words_logs_and_diagnostics_show():
    assert [f"{source}" for source in RingSource] == ["field", "row", "rig", "none"]
    assert RingSource.RIG == "rig" and str(RingSource.FIELD) == "field"
