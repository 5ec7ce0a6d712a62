"""SP and SU++ projections and their LUT: hand-computed pixels, collisions, the index-0 point,
errors, and the real scans of SemanticKITTI sequence 00."""

from __future__ import annotations

import numpy as np
import pytest

from fmvnet_core.config import sensor_profile
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.errors import DataError
from fmvnet_core.projection import projection as projection_module
from fmvnet_core.projection.projection import EMPTY, scan_unfolding, spherical_projection
from fmvnet_core.scan.rings import azimuth_deg, ring_indices

from helpers import points_xyzi


def test_scan_unfolding_pixels_follow_eq_u_v_coords():
    # azimuths 0, 90, 180, 270 deg and just below 360 on an 8-wide image
    points = points_xyzi([[1, 0, 0], [0, 2, 0], [-3, 0, 0], [0, -4, 0], [5, -0.01, 0]])
    ring = np.array([0, 1, 2, 3, 3], dtype=np.int32)
    projection = scan_unfolding(points, ring, height=4, width=8)
    assert projection.u.tolist() == [0, 2, 4, 6, 7]
    assert projection.v.tolist() == [0, 1, 2, 3, 3]
    assert projection.point_range.tolist() == pytest.approx([1, 2, 3, 4, np.hypot(5, 0.01)])
    expected = np.full((4, 8), EMPTY)
    expected[[0, 1, 2, 3, 3], [0, 2, 4, 6, 7]] = [0, 1, 2, 3, 4]
    np.testing.assert_array_equal(projection.pixel_point, expected)
    assert projection.kept.all()


def test_collision_nearest_point_wins_and_ties_go_to_the_lower_index():
    # pixel (0, 0): points 1 (r 4) and 2 (r ~2) -> 2 wins; pixel (0, 1): points 0 (r 5),
    # 3 and 4 (both r 3) -> 3 wins, the lower index of the tie
    points = points_xyzi([[0, 5, 0], [4, 0, 0], [2, 0.001, 0], [0, 3, 0], [0, 3, 0]])
    projection = scan_unfolding(points, np.zeros(5, dtype=np.int32), height=1, width=4)
    assert projection.u.tolist() == [1, 0, 0, 1, 1]
    assert projection.pixel_point[0].tolist() == [2, 3, EMPTY, EMPTY]
    assert projection.kept.tolist() == [False, False, True, True, False]


def test_point_zero_is_kept_not_mistaken_for_empty():
    # RangeNet++ tests proj_idx > 0 and drops point 0; here it owns its pixel
    points = points_xyzi([[1, 0, 0], [0, 1, 0]])
    projection = scan_unfolding(points, np.array([0, 0]), height=1, width=4)
    assert projection.pixel_point[0, 0] == 0
    assert projection.kept[0]
    assert (projection.pixel_point == EMPTY).sum() == 2
    sp = spherical_projection(points, 4, 8, 3.0, -25.0)
    assert sp.pixel_point[sp.v[0], sp.u[0]] == 0 and sp.kept.all()


def test_spherical_projection_matches_rangenet_formula():
    # forward point at pitch 0: u = 0.5 W, v = floor((1 - 25/28) H); upward pitch above fov_up
    # clamps to row 0, one below fov_down to the last row; a point straight left (yaw 90)
    # lands at u = 0.25 W
    points = points_xyzi([[10, 0, 0], [10, 0, 10], [10, 0, -10], [0, 10, 0]])
    projection = spherical_projection(points, height=64, width=2048, fov_up_deg=3.0, fov_down_deg=-25.0)
    assert projection.u.tolist() == [1024, 1024, 1024, 512]
    assert projection.v.tolist() == [int(np.floor((1 - 25 / 28) * 64)), 0, 63, 6]


def test_scan_unfolding_reuses_the_azimuths_rig_computed(kitti_sequence):
    points = SemanticKittiSequence(kitti_sequence, scans="0")[0].points
    rings = ring_indices(points)
    given = scan_unfolding(points, rings.ring_index, 64, 2048, rings.azimuth)
    computed = scan_unfolding(points, rings.ring_index, 64, 2048)
    np.testing.assert_array_equal(given.u, computed.u)
    np.testing.assert_array_equal(given.pixel_point, computed.pixel_point)
    with pytest.raises(DataError, match=r"azimuth has shape \(3,\)"):
        scan_unfolding(points, rings.ring_index, 64, 2048, rings.azimuth[:3])


def _columns_by_numpy(points: np.ndarray, width: int) -> np.ndarray:
    """Eq. (7)'s columns from numpy's float32 arctan2 (``azimuth_deg``), as SU++ computed all of them before."""
    return scan_unfolding(points, np.zeros(len(points), np.int32), 1, width, azimuth_deg(points)).u


def _edge_points(width: int) -> np.ndarray:
    """Points on every column edge of a ``width``-wide image and a float32 step to either side
    of it, at ranges from 1e-30 to 1e30 m; on the axes; at signed zeros; and random ones."""
    edges = 2 * np.pi * np.arange(width) / width
    x, y = np.cos(edges).astype(np.float32), np.sin(edges).astype(np.float32)
    xs, ys = [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            xs.append(np.nextafter(x, np.float32(np.sign(dx) * np.inf)) if dx else x)
            ys.append(np.nextafter(y, np.float32(np.sign(dy) * np.inf)) if dy else y)
    xy = np.stack([np.concatenate(xs), np.concatenate(ys)], axis=1)
    xy = np.concatenate([xy * np.float32(scale) for scale in (1e-30, 1e-3, 1.0, 7.0, 1e30)])
    special = np.array([[0, 0], [-0.0, 0], [0, -0.0], [-0.0, -0.0], [1, 0], [-1, 0], [0, 1], [0, -1],
                        [1, -0.0], [-1, -0.0], [-1e-45, 1], [1e-45, -1], [3e38, 3e38], [-3e38, 1e-45]], np.float32)
    rng = np.random.default_rng(width)
    random = rng.normal(size=(20000, 2)) * 10.0 ** rng.uniform(-3, 3, (20000, 1))
    xy = np.concatenate([xy, special, random.astype(np.float32)])
    return np.column_stack([xy, np.ones(len(xy), np.float32), np.zeros(len(xy), np.float32)]).astype(np.float32)


@pytest.mark.parametrize("width", [7, 512, 1000, 1024, 2048, 4096])
def test_scan_unfolding_columns_are_numpys_arctan2_ones_at_every_edge(width):
    points = _edge_points(width)
    np.testing.assert_array_equal(scan_unfolding(points, np.zeros(len(points), np.int32), 1, width).u,
                                  _columns_by_numpy(points, width))
    # the columns it leaves to numpy are few: those within the margin of an edge
    _, unsure = projection_module._azimuth_columns(points[-20000:].reshape(-1), width)
    assert unsure.mean() < 2 * 2 * projection_module.AZIMUTH_MARGIN_RAD * width / (2 * np.pi) + 1e-3


def test_scan_unfolding_columns_are_numpys_arctan2_ones_on_real_scans(kitti_sequence):
    sequence = SemanticKittiSequence(kitti_sequence)
    for index in range(len(sequence)):
        points = sequence[index].points
        for width in (512, 1024, 2048):
            np.testing.assert_array_equal(scan_unfolding(points, np.zeros(len(points), np.int32), 1, width).u,
                                          _columns_by_numpy(points, width))


def test_projection_errors_name_the_problem():
    points = points_xyzi([[1, 0, 0], [0, 1, 0]])
    with pytest.raises(DataError, match="ring index 4 does not fit a range image of height 4"):
        scan_unfolding(points, np.array([0, 4]), height=4, width=8)
    with pytest.raises(DataError, match="negative ring index -1"):
        scan_unfolding(points, np.array([-1, 0]), height=4, width=8)
    with pytest.raises(DataError, match=r"ring_index has shape \(3,\), expected \(2,\)"):
        scan_unfolding(points, np.array([0, 0, 0]), height=4, width=8)
    with pytest.raises(DataError, match="ring_index must be integers"):
        scan_unfolding(points, np.array([0.0, 1.0]), height=4, width=8)
    with pytest.raises(DataError, match="no points"):
        spherical_projection(np.zeros((0, 4), np.float32), 64, 512, 3.0, -25.0)


@pytest.mark.parametrize("width", [512, 1024, 2048])
def test_real_scans_su_keeps_more_points_than_sp_and_nearest_owns_each_pixel(kitti_sequence, width):
    sensor = sensor_profile("hdl64e")
    sequence = SemanticKittiSequence(kitti_sequence)
    for index in range(len(sequence)):
        points = sequence[index].points
        ring = ring_indices(points, max_rings=64).ring_index
        su = scan_unfolding(points, ring, 64, width)
        sp = spherical_projection(points, 64, width, sensor.fov_up_deg, sensor.fov_down_deg)
        assert su.kept.mean() > sp.kept.mean() + 0.02
        for projection in (su, sp):
            # each pixel's owner is a nearest point of that pixel (checked by sorting instead)
            flat = projection.pixel_index
            order = np.lexsort((np.arange(len(flat)), projection.point_range, flat))
            first = np.ones(len(flat), bool)
            first[1:] = flat[order][1:] != flat[order][:-1]
            expected = np.full(64 * width, EMPTY)
            expected[flat[order][first]] = order[first]
            np.testing.assert_array_equal(projection.pixel_point.ravel(), expected)
            assert projection.kept.sum() == (projection.pixel_point != EMPTY).sum()
