"""Back-projection: LUT, NLA (FIDNet NN_filter) and the RangeNet++ KNN vote."""

from __future__ import annotations

import numpy as np
import pytest

from fmvnet_core.config import dataset_config
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.errors import DataError
from fmvnet_core.projection import postprocess
from fmvnet_core.projection.pipeline import Pipeline, PipelineConfig
from fmvnet_core.projection.postprocess import knn_vote, lut_pixels, nla_pixels, read_pixels
from fmvnet_core.projection.projection import Projection, scan_unfolding
from fmvnet_core.projection.range_image import build_range_image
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


def _scalar_nla(range_image: np.ndarray, projection: Projection, window: int) -> np.ndarray:
    """NLA by the scalar kernel, one candidate after the other: the implementation before the
    vector search, and still the one of windows wider than a vector."""
    windows = postprocess._Windows(projection.height, projection.width, window)
    pixels = projection.pixel_index.copy()
    postprocess._nla(postprocess._padded_range(windows, range_image), windows.padded_width, projection.point_range,
                     projection.v, projection.u, windows.half, pixels)
    return pixels


@pytest.mark.parametrize("window", [1, 3, 5, 7])
def test_nla_vector_search_equals_the_scalar_one_on_ties_empty_pixels_and_edges(window):
    # Ranges on a coarse grid: many pixels equally close to a point, on both sides of its range,
    # empty pixels (0) everywhere, windows over the top and bottom rows and across the wrap.
    rng = np.random.default_rng(window)
    for _ in range(40):
        height, width = int(rng.integers(1, 10)), int(rng.integers(max(1, window // 2), 30))
        range_image = (rng.integers(0, 7, (height, width)) * 0.5).astype(np.float32)
        count = int(rng.integers(1, 4 * height * width))
        v, u = rng.integers(0, height, count), rng.integers(0, width, count)
        point_range = (rng.integers(0, 16, count) * 0.25).astype(np.float32)
        owners = rng.random(count) < 0.3
        point_range[owners] = range_image[v[owners], u[owners]]
        point_range[rng.random(count) < 0.02] = np.float32(3e38)  # |pixel - point| near overflow
        point_range[rng.random(count) < 0.02] = np.inf  # a point too far for float32: inf - inf is NaN
        projection = _projection(v, u, point_range, height, width, np.full((height, width), -1))
        np.testing.assert_array_equal(nla_pixels(range_image, projection, window),
                                      _scalar_nla(range_image, projection, window))


def test_nla_vector_search_equals_the_scalar_one_on_real_scans(kitti_sequence):
    sequence = SemanticKittiSequence(kitti_sequence)
    for width in (512, 2048):
        pipeline = Pipeline(PipelineConfig.from_dataset("semantickitti", width=width))
        for index in range(len(sequence)):
            prepared = pipeline.preprocess(sequence[index].points)
            for window in (5, 7):
                np.testing.assert_array_equal(nla_pixels(prepared.range_image, prepared.projection, window),
                                              _scalar_nla(prepared.range_image, prepared.projection, window))


def test_nla_windows_wider_than_a_vector_take_the_scalar_search():
    range_image = np.arange(1, 9 * 12 + 1, dtype=np.float32).reshape(9, 12)
    projection = _projection([4, 4], [0, 6], [100.2, 3.4], 9, 12, np.full((9, 12), -1))
    # 9 x 9 around (4, 0) wraps to columns 8..11 and reaches row 8 (100 at (8, 3)); the point
    # at range 3.4 is nearest 3 at (0, 2)
    assert nla_pixels(range_image, projection, window=9).tolist() == [8 * 12 + 3, 2]


def test_read_pixels_is_numpys_fancy_indexing_and_astype():
    rng = np.random.default_rng(0)
    pixels = rng.integers(0, 12, 50)
    for image, dtype in ((rng.integers(0, 20, (3, 4)).astype(np.uint16), np.uint16),
                         (rng.integers(-70000, 70000, (3, 4)), np.uint16),  # wraps, as astype does
                         (rng.random((3, 4)), np.float32), (rng.random((3, 4), dtype=np.float32), np.float32)):
        expected = image.ravel()[pixels].astype(dtype)
        got = read_pixels(image, pixels, dtype)
        assert got.dtype == expected.dtype
        np.testing.assert_array_equal(got, expected)
    # a view that is not contiguous reads the same pixels
    wide = rng.random((3, 8), dtype=np.float32)
    np.testing.assert_array_equal(read_pixels(wide[:, ::2], pixels, np.float32), wide[:, ::2].ravel()[pixels])
