"""K_ratio, the upper-bound round trip, IoU / mIoU and the skew MSEs."""

from __future__ import annotations

import numpy as np
import pytest

from fmvnet_core.config import dataset_config, sensor_profile
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.errors import DataError
from fmvnet_core.evaluation.metrics import ConfusionMatrix, k_ratio, skew_mse, upper_bound_labels
from fmvnet_core.projection.projection import scan_unfolding, spherical_projection
from fmvnet_core.scan.rings import ring_indices

from helpers import points_xyzi


def test_k_ratio_and_upper_bound_on_a_collision():
    # points 0 and 2 share pixel (0, 0); 2 is nearer and keeps it, 0 reads 2's label
    points = points_xyzi([[4, 0, 0], [0, 1, 0], [2, 0.001, 0]])
    projection = scan_unfolding(points, np.zeros(3, np.int32), 1, 4)
    assert k_ratio(projection) == pytest.approx(2 / 3)
    assert upper_bound_labels(np.array([5, 6, 7]), projection).tolist() == [7, 6, 7]
    with pytest.raises(DataError, match="2 labels|\\(2,\\) labels"):
        upper_bound_labels(np.array([1, 2]), projection)


def test_confusion_matrix_iou_hand_computed():
    cm = ConfusionMatrix(num_classes=4)
    truth = np.array([1, 1, 1, 2, 2, 0, 0])
    pred = np.array([1, 1, 2, 2, 1, 3, 1])  # class-0 truths are not counted
    cm.update(truth, pred)
    cm.update(np.array([3]), np.array([3]))
    # class 1: TP 2, FP 1 (truth 2), FN 1 -> 2/4; class 2: TP 1, FP 1, FN 1 -> 1/3; class 3: 1/1
    np.testing.assert_allclose(cm.iou()[1:], [0.5, 1 / 3, 1.0])
    assert np.isnan(cm.iou()[0])
    assert cm.miou() == pytest.approx((0.5 + 1 / 3 + 1) / 3)
    assert cm.accuracy() == pytest.approx(4 / 6)
    table = cm.table(["unlabeled", "a", "b", "c"])
    assert "a" in table and "50.00" in table and "unlabeled" not in table.splitlines()[1]


def test_miou_absent_class_counts_zero_unless_present_only():
    cm = ConfusionMatrix(num_classes=3)
    cm.update(np.array([1, 1]), np.array([1, 1]))
    assert cm.miou() == pytest.approx(0.5)  # class 2 never appears: IoU 0 (semantic-kitti-api)
    assert cm.miou(present_only=True) == pytest.approx(1.0)
    with pytest.raises(DataError, match="outside 0..2"):
        cm.update(np.array([3]), np.array([1]))


def test_skew_mse_hand_computed():
    a = np.array([[1.0, 2.0, 2.0], [0.0, 0.0, 1.0]])
    b = np.array([[1.0, 2.0, 2.5], [0.0, 0.0, 2.0]])
    mse = skew_mse(a, b)
    assert mse == pytest.approx({"x": 0.0, "y": 0.0, "z": (0.25 + 1.0) / 2,
                                 "r": ((3 - np.sqrt(11.25)) ** 2 + 1.0) / 2})
    with pytest.raises(DataError, match="equal N"):
        skew_mse(a, b[:1])


def test_real_scans_upper_bound_su_beats_sp_and_kept_points_round_trip_exactly(kitti_sequence):
    classes = dataset_config("semantickitti").classes
    sensor = sensor_profile("hdl64e")
    sequence = SemanticKittiSequence(kitti_sequence, scans="0-2")
    for width in (512, 2048):
        su_cm, sp_cm = ConfusionMatrix(classes.num_classes), ConfusionMatrix(classes.num_classes)
        for index in range(len(sequence)):
            scan = sequence[index]
            labels = classes.to_train(scan.labels)
            ring = ring_indices(scan.points).ring_index
            for projection, cm in (
                (scan_unfolding(scan.points, ring, 64, width), su_cm),
                (spherical_projection(scan.points, 64, width, sensor.fov_up_deg, sensor.fov_down_deg), sp_cm),
            ):
                back = upper_bound_labels(labels, projection)
                np.testing.assert_array_equal(back[projection.kept], labels[projection.kept])
                cm.update(labels, back)
        assert su_cm.miou(present_only=True) > sp_cm.miou(present_only=True)
        assert 0.5 < sp_cm.miou(present_only=True) < su_cm.miou(present_only=True) < 1.0
