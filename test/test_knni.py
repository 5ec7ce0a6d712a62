"""KNNI (Alg. 2) and its variants A/B/C on hand-built rows, plus the real scans."""

from __future__ import annotations

import numpy as np
import pytest

from fmvnet_core.config import dataset_config
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.errors import DataError
from fmvnet_core.projection.projection import scan_unfolding
from fmvnet_core.projection.range_image import RangeImage, build_range_image, knni
from fmvnet_core.scan.rings import ring_indices


def _row_image(ranges, labels=None) -> RangeImage:
    """A 1-row image; range r at a pixel gives values (r, 10r, 100r, 1000r, r/10); 0 = empty."""
    ranges = np.asarray(ranges, dtype=np.float32)
    values = np.stack([ranges, 10 * ranges, 100 * ranges, 1000 * ranges, ranges / 10])[:, None, :]
    mask = (ranges > 0)[None, :]
    pixel_labels = None if labels is None else np.asarray(labels, dtype=np.uint16)[None, :]
    return RangeImage(values=values.astype(np.float32), mask=mask, filled=np.zeros_like(mask), labels=pixel_labels)


def test_figure_rdknni_p4_takes_the_nearer_of_p3_and_p5():
    # pixels p1..p7 at columns 0..6; p4 (column 3) is empty; K = 3 compares p3 and p5
    image = _row_image([9, 9, 5, 0, 7, 9, 9], labels=[1, 1, 2, 0, 3, 1, 1])
    out = knni(image, window=3, variant="A")
    np.testing.assert_array_equal(out.values[:, 0, 3], image.values[:, 0, 2])
    assert out.labels[0, 3] == 2
    assert out.mask.all() and out.filled[0].tolist() == [False] * 3 + [True] + [False] * 3
    # the input is untouched
    assert not image.mask[0, 3] and image.values[0, 0, 3] == 0


def test_equal_ranges_go_to_the_left_neighbour_p3():
    out = knni(_row_image([9, 9, 6, 0, 6, 9, 9], labels=[1, 1, 2, 0, 3, 1, 1]), 3, "A")
    assert out.labels[0, 3] == 2


def test_nearer_right_neighbour_wins():
    out = knni(_row_image([9, 9, 8, 0, 7, 9, 9], labels=[1, 1, 2, 0, 3, 1, 1]), 3, "A")
    assert out.values[0, 0, 3] == 7 and out.labels[0, 3] == 3


def test_only_empty_pixels_are_filled_and_only_from_original_values():
    # columns 1-3 empty: 1 takes column 0, 3 takes column 4, and 2 stays empty because its
    # neighbours 1 and 3 were empty before KNNI (filled pixels never propagate)
    image = _row_image([4, 0, 0, 0, 6, 3, 3, 3])
    out = knni(image, 3, "A")
    assert out.values[0, 0].tolist() == [4, 4, 0, 6, 6, 3, 3, 3]
    assert out.mask[0].tolist() == [True, True, False, True, True, True, True, True]
    assert out.filled[0].tolist() == [False, True, False, True] + [False] * 4


def test_rows_wrap_around_because_azimuth_is_circular():
    out = knni(_row_image([0, 5, 5, 5, 5, 2]), 3, "A")
    assert out.values[0, 0, 0] == 2  # column 0's left neighbour is column 5


def test_window_5_reaches_two_pixels_and_ties_go_leftmost():
    out = knni(_row_image([3, 9, 0, 9, 3], labels=[1, 2, 0, 2, 4]), 5, "A")
    assert out.values[0, 0, 2] == 3 and out.labels[0, 2] == 1


def test_variant_b_averages_valid_neighbours_and_takes_the_nearest_label():
    out = knni(_row_image([9, 4, 0, 8, 9], labels=[1, 2, 0, 3, 1]), 3, "B")
    np.testing.assert_allclose(out.values[:, 0, 2], [6, 60, 600, 6000, 0.6], rtol=1e-6)
    assert out.labels[0, 2] == 2
    # with one valid neighbour the mean is that neighbour
    out = knni(_row_image([9, 0, 0, 8, 9]), 3, "B")
    assert out.values[0, 0].tolist() == [9, 9, 8, 8, 9]


def test_variant_c_ignores_the_label_where_neighbours_disagree():
    out = knni(_row_image([9, 4, 0, 8, 9, 0, 9, 5, 0, 6], labels=[1, 2, 0, 3, 3, 0, 3, 7, 0, 7]), 3, "C")
    assert out.values[0, 0, 2] == 4  # values as in A
    assert out.labels[0].tolist()[2] == 0  # neighbours labelled 2 and 3
    assert out.labels[0].tolist()[5] == 3  # both 3
    assert out.labels[0].tolist()[8] == 7  # both 7
    out = knni(_row_image([9, 4, 0, 0, 9], labels=[1, 2, 0, 0, 1]), 3, "C")
    assert out.labels[0].tolist() == [1, 2, 2, 1, 1]  # one valid neighbour: its label


def test_bad_arguments():
    image = _row_image([1, 0, 1])
    with pytest.raises(ValueError, match="odd number >= 3"):
        knni(image, window=4)
    with pytest.raises(ValueError, match="unknown variant 'D'"):
        knni(image, variant="D")


def test_build_range_image_rejects_raw_labels_with_instance_bits(kitti_sequence):
    scan = SemanticKittiSequence(kitti_sequence, scans="0")[0]
    projection = scan_unfolding(scan.points, ring_indices(scan.points).ring_index, 64, 512)
    assert (scan.labels > 0xFFFF).any()  # instance ids in the high 16 bits
    with pytest.raises(DataError, match="pass train ids, not raw labels"):
        build_range_image(scan.points, projection, scan.labels)


def test_real_scan_knni_fills_empty_pixels_from_row_neighbours(kitti_sequence):
    scan = SemanticKittiSequence(kitti_sequence, scans="0")[0]
    labels = dataset_config("semantickitti").classes.to_train(scan.labels)
    projection = scan_unfolding(scan.points, ring_indices(scan.points).ring_index, 64, 2048)
    image = build_range_image(scan.points, projection, labels)
    out = knni(image, 3, "A")
    # original pixels unchanged, filled ones were empty, and each holds its row neighbour
    np.testing.assert_array_equal(out.values[:, image.mask], image.values[:, image.mask])
    assert not (out.filled & image.mask).any()
    assert out.filled.sum() > 1000 and (out.mask == (image.mask | out.filled)).all()
    v, u = np.nonzero(out.filled)
    left = image.values[:, v, (u - 1) % 2048]
    right = image.values[:, v, (u + 1) % 2048]
    left_ok = image.mask[v, (u - 1) % 2048]
    right_ok = image.mask[v, (u + 1) % 2048]
    left_r = np.where(left_ok, left[0], np.inf)
    right_r = np.where(right_ok, right[0], np.inf)
    expected = np.where(left_r <= right_r, left, right)
    np.testing.assert_array_equal(out.values[:, v, u], expected)
    expected_labels = np.where(
        left_r <= right_r, image.labels[v, (u - 1) % 2048], image.labels[v, (u + 1) % 2048]
    )
    np.testing.assert_array_equal(out.labels[v, u], expected_labels)
