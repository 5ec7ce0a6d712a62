"""Metrics of Sec. IV-D and the segmentation scores.

* :func:`k_ratio`: Eq. (12), the share of points kept in the range image.
* :func:`upper_bound_labels`: the round trip points -> image -> points of Sec. IV-D2
  whose mIoU is the paper's upper bound of a projection.
* :class:`ConfusionMatrix`: IoU per class and mIoU (Eq. (13)), accumulated over scans.
* :func:`skew_mse`: Eqs. (8)-(11).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import DataError
from ..projection.postprocess import lut_pixels
from ..projection.projection import EMPTY, Projection


def k_ratio(projection: Projection) -> float:
    """Eq. (12): ``M / N``, kept points over all points of the scan."""
    return float(np.count_nonzero(projection.pixel_point != EMPTY)) / projection.num_points


def upper_bound_labels(labels: np.ndarray, projection: Projection) -> np.ndarray:
    """The labels the points get back after their labels went into the range image and out
    again through the LUT (the three steps of Sec. IV-D2): each pixel holds
    its owning point's label; every point reads its pixel's. Kept points get their own label."""
    labels = np.asarray(labels)
    if labels.shape != (projection.num_points,):
        raise DataError(f"upper_bound_labels: {labels.shape} labels for {projection.num_points} points")
    owner = projection.pixel_point.reshape(-1)[lut_pixels(projection)]  # never EMPTY: the point is there
    return labels[owner]


class ConfusionMatrix:
    """Counts of (ground truth, prediction) pairs over any number of scans.

    SemanticKITTI convention (semantic-kitti-api): points whose ground truth is an ignored class
    (train id 0) are not counted; IoU = TP / (TP + FP + FN); mIoU is the mean over all
    non-ignored classes, a class absent from ground truth and predictions scoring 0.
    :meth:`miou` with ``present_only=True`` averages only the classes that occur in the ground
    truth instead, the fair figure for a handful of scans.
    """

    def __init__(self, num_classes: int, ignore: Sequence[int] = (0,)):
        if num_classes < 2:
            raise ValueError(f"ConfusionMatrix: need at least 2 classes, got {num_classes}")
        self.num_classes = num_classes
        self.ignore = tuple(int(i) for i in ignore)
        self.counts = np.zeros((num_classes, num_classes), dtype=np.int64)  # [truth, prediction]

    def update(self, truth: np.ndarray, prediction: np.ndarray) -> None:
        truth = np.asarray(truth).ravel().astype(np.int64)
        prediction = np.asarray(prediction).ravel().astype(np.int64)
        if truth.shape != prediction.shape:
            raise DataError(f"ConfusionMatrix.update: {truth.size} ground-truth labels, {prediction.size} predictions")
        for name, ids in (("ground truth", truth), ("prediction", prediction)):
            if ids.size and (ids.min() < 0 or ids.max() >= self.num_classes):
                raise DataError(f"ConfusionMatrix.update: {name} holds ids outside 0..{self.num_classes - 1}")
        counted = ~np.isin(truth, self.ignore)
        pairs = truth[counted] * self.num_classes + prediction[counted]
        self.counts += np.bincount(pairs, minlength=self.num_classes**2).reshape(self.num_classes, -1)

    @property
    def scored_classes(self) -> np.ndarray:
        return np.array([c for c in range(self.num_classes) if c not in self.ignore])

    def iou(self) -> np.ndarray:
        """(C,) IoU per class; ignored classes are NaN, classes never seen score 0."""
        tp = np.diag(self.counts).astype(np.float64)
        fp = self.counts.sum(axis=0) - tp
        fn = self.counts.sum(axis=1) - tp
        union = tp + fp + fn
        iou = np.divide(tp, union, out=np.zeros_like(tp), where=union > 0)
        iou[list(self.ignore)] = np.nan
        return iou

    def present(self) -> np.ndarray:
        """(C,) bool: the class occurs in the ground truth counted so far."""
        return self.counts.sum(axis=1) > 0

    def miou(self, present_only: bool = False) -> float:
        """Eq. (13) over the non-ignored classes (or only those present in the ground truth)."""
        classes = self.scored_classes
        if present_only:
            classes = classes[self.present()[classes]]
        if classes.size == 0:
            return float("nan")
        return float(self.iou()[classes].mean())

    def accuracy(self) -> float:
        total = self.counts.sum()
        return float(np.trace(self.counts) / total) if total else float("nan")

    def scores(self, names: Sequence[str]) -> dict[str, object]:
        """The scores as plain JSON-able values: ``points`` (counted), ``iou`` (class name -> IoU
        of each non-ignored class), ``miou``, ``miou_present`` and ``accuracy`` (fractions)."""
        if len(names) != self.num_classes:
            raise ValueError(f"ConfusionMatrix.scores: {len(names)} names for {self.num_classes} classes")
        iou = self.iou()
        return {
            "points": int(self.counts.sum()),
            "iou": {names[c]: float(iou[c]) for c in self.scored_classes},
            "miou": self.miou(),
            "miou_present": self.miou(present_only=True),
            "accuracy": self.accuracy(),
        }

    def table(self, names: Sequence[str]) -> str:
        """A printable per-class table: name, IoU %, ground-truth points."""
        if len(names) != self.num_classes:
            raise ValueError(f"ConfusionMatrix.table: {len(names)} names for {self.num_classes} classes")
        iou = self.iou()
        support = self.counts.sum(axis=1)
        width = max(len(n) for n in names)
        lines = [f"{'class':<{width}}  {'IoU %':>7}  {'points':>10}"]
        for c in self.scored_classes:
            lines.append(f"{names[c]:<{width}}  {100 * iou[c]:7.2f}  {support[c]:10d}")
        lines.append(f"{'mIoU':<{width}}  {100 * self.miou():7.2f}")
        lines.append(f"{'mIoU (present)':<{width}}  {100 * self.miou(present_only=True):7.2f}")
        return "\n".join(lines)


def skew_mse(points_a: np.ndarray, points_b: np.ndarray) -> dict[str, float]:
    """Eqs. (8)-(11): mean squared differences of x, y, z and range
    between two versions of the same points (e.g. re-skewed scan vs raw ground truth)."""
    if points_a.ndim != 2 or points_a.shape[1] < 3 or points_a.shape[:1] != points_b.shape[:1]:
        raise DataError(f"skew_mse: need two (N, >=3) arrays of equal N, got {points_a.shape} and {points_b.shape}")
    a = points_a[:, :3].astype(np.float64)
    b = points_b[:, :3].astype(np.float64)
    squared = ((a - b) ** 2).mean(axis=0)
    range_a = np.linalg.norm(a, axis=1)
    range_b = np.linalg.norm(b, axis=1)
    return {
        "x": float(squared[0]),
        "y": float(squared[1]),
        "z": float(squared[2]),
        "r": float(((range_a - range_b) ** 2).mean()),
    }
