"""Back-projection: LUT, NLA (FIDNet NN_filter) and the RangeNet++ KNN vote."""

from __future__ import annotations

import numpy as np
import pytest

from fmvnet_core.config import dataset_config
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.projection.postprocess import knn_vote, lut_pixels, nla_pixels
from fmvnet_core.projection.projection import Projection, scan_unfolding
from fmvnet_core.projection.range_image import build_range_image
from fmvnet_core.errors import DataError
from fmvnet_core.scan.rings import ring_indices


def _projection(v, u, point_range, height, width, pixel_point) -> Projection:
    return Projection(
        height=height,
        width=width,
        v=np.asarray(v, np.int32),
        u=np.asarray(u, np.int32),
        pixel_point=np.asarray(pixel_point, np.int32),
        point_range=np.asarray(point_range, np.float32),
    )


def test_lut_pixels_is_v_times_width_plus_u():
    projection = _projection([0, 2, 1], [3, 0, 4], [1, 1, 1], 3, 5, np.full((3, 5), -1))
    assert lut_pixels(projection).tolist() == [3, 10, 9]
    assert lut_pixels(projection).dtype == np.int64


def test_nla_owner_keeps_its_pixel_and_others_take_the_closest_range():
    # 3 x 5 image; point 0 owns (1, 2) at range 10; point 1 also fell on (1, 2) at range 20.4:
    # inside its 3 x 3 window the closest range is 21 at (0, 3), not the empty pixel (0, 1)
    # and not 20 at (1, 4), which lies outside the window (it is 2 columns away)
    range_image = np.array(
        [[5, 0, 7, 21, 3],
         [6, 8, 10, 9, 20],
         [4, 4, 12, 4, 4]], dtype=np.float32)
    projection = _projection([1, 1], [2, 2], [10, 20.4], 3, 5, np.full((3, 5), -1))
    pixels = nla_pixels(range_image, projection, window=3)
    assert pixels.tolist() == [1 * 5 + 2, 0 * 5 + 3]
    # with a 5 x 5 window (1, 4) at range 20 is the closest
    assert nla_pixels(range_image, projection, window=5)[1] == 9
    # equally close (21 and 20 for a point at 20.5): the first in row-major order, (0, 3)
    tie = _projection([1], [2], [20.5], 3, 5, np.full((3, 5), -1))
    assert nla_pixels(range_image, tie, window=5).tolist() == [3]


def test_nla_never_chooses_an_empty_pixel_wraps_columns_and_stops_at_rows():
    # point at (0, 0) with range 0.1: empty pixels (range 0) are closer in range but never
    # chosen; its window wraps to column 3, and row -1 does not exist
    range_image = np.array([[0, 0, 9, 5], [0, 0, 0, 0]], dtype=np.float32)
    projection = _projection([0], [0], [0.1], 2, 4, np.full((2, 4), -1))
    assert nla_pixels(range_image, projection, window=3).tolist() == [3]
    # nothing valid around: the point reads its own pixel
    lonely = _projection([1], [1], [3.0], 2, 4, np.full((2, 4), -1))
    assert nla_pixels(np.zeros((2, 4), np.float32), lonely, 3).tolist() == [5]


def test_nla_shape_errors():
    projection = _projection([0], [0], [1.0], 2, 4, np.full((2, 4), -1))
    with pytest.raises(DataError, match="does not match the projection's 2x4"):
        nla_pixels(np.zeros((3, 4), np.float32), projection)
    with pytest.raises(ValueError, match="positive odd"):
        nla_pixels(np.zeros((2, 4), np.float32), projection, window=4)


def test_knn_vote_majority_cutoff_and_class_zero_never_votes():
    # 1 x 5 image, point at (0, 2) with range 10; search 5 covers the row (others rows absent)
    range_image = np.array([[10.2, 10.1, 50.0, 9.9, 10.0]], dtype=np.float32)
    label_image = np.array([[3, 0, 7, 3, 0]], dtype=np.uint16)
    projection = _projection([0], [2], [10.0], 1, 5, np.full((1, 5), -1))
    # its own pixel votes 7 (distance 0); class 0 at 10.1 / 10.0 never votes; 3 gets two votes
    labels = knn_vote(range_image, label_image, projection, num_classes=8,
                      k=5, search=5, sigma=1.0, cutoff=1.0)
    assert labels.tolist() == [3]
    # k = 1: only the own pixel votes
    assert knn_vote(range_image, label_image, projection, 8, k=1, search=5).tolist() == [7]
    # cutoff so small only the own pixel survives
    assert knn_vote(range_image, label_image, projection, 8, k=5, search=5,
                    cutoff=0.01).tolist() == [7]
    # all votes are class 0 -> 0
    zeros = np.zeros_like(label_image)
    assert knn_vote(range_image, zeros, projection, 8, k=5, search=5).tolist() == [0]


def test_real_scan_round_trip_kept_points_exact_and_nla_beats_lut(kitti_sequence):
    scan = SemanticKittiSequence(kitti_sequence, scans="0")[0]
    labels = dataset_config("semantickitti").classes.to_train(scan.labels)
    projection = scan_unfolding(scan.points, ring_indices(scan.points).ring_index, 64, 2048)
    image = build_range_image(scan.points, projection, labels)
    lut = image.labels.ravel()[lut_pixels(projection)]
    np.testing.assert_array_equal(lut[projection.kept], labels[projection.kept])
    nla = image.labels.ravel()[nla_pixels(image.values[0], projection, 7)]
    np.testing.assert_array_equal(nla[projection.kept], labels[projection.kept])
    assert (nla == labels).mean() > (lut == labels).mean()
    knn = knn_vote(image.values[0], image.labels, projection, 20, 7, 7, 1.0, 2.0)
    assert (knn == labels).mean() > 0.97
