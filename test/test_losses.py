"""The three loss terms of Eq. (14) against small hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from fmvnet_core.training.losses import (
    LossWeights,
    SegmentationLoss,
    boundary_loss,
    class_weights,
    lovasz_softmax,
    weighted_cross_entropy,
)


def test_class_weights_inverse_sqrt_frequency_normalised():
    # f = (., 0.75, 0.25, 0): w ~ (1/sqrt(.75), 2) scaled so that 0.75 w1 + 0.25 w2 = 1.
    weights = class_weights(np.array([100, 75, 25, 0]))
    scale = 0.75 / math.sqrt(0.75) + 0.25 * 2.0
    expected = [0.0, 1 / math.sqrt(0.75) / scale, 2.0 / scale, 2.0 / scale]
    np.testing.assert_allclose(weights, expected, rtol=1e-6)
    assert weights[0] == 0.0  # the ignored class never weighs
    with pytest.raises(ValueError, match="no labelled pixels"):
        class_weights(np.array([10, 0, 0]))


def test_weighted_cross_entropy_hand_case():
    # pixel 1: label 1, logits (0, 0, 0) -> -log(1/3); pixel 2: label 2, logits (0, 0, ln 2)
    # -> -log(2/4); pixel 3: label 0 is ignored. Weighted mean with w1 = 1, w2 = 3.
    logits = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, math.log(2.0)], [5.0, -5.0, 0.0]]).T.reshape(1, 3, 1, 3)
    labels = torch.tensor([[[1, 2, 0]]])
    loss = weighted_cross_entropy(logits, labels, torch.tensor([0.0, 1.0, 3.0]))
    assert float(loss) == pytest.approx((math.log(3.0) + 3 * math.log(2.0)) / 4, rel=1e-6)


def _probs(rows: list[list[float]]) -> torch.Tensor:
    """Per-pixel class probabilities (P, C) -> a (1, C, 1, P) batch."""
    p = torch.tensor(rows, dtype=torch.float64)
    return p.T.reshape(1, p.shape[1], 1, p.shape[0])


def test_lovasz_softmax_two_class_toy():
    # Classes 1 and 2, three labelled pixels (labels 1, 1, 2) plus one ignored pixel.
    # Class 1: errors (0.1, 0.6, 0.3), fg (1, 1, 0). Sorted: 0.6 (fg), 0.3 (bg), 0.1 (fg);
    #   Jaccard along the sort 1 - (1/2, 1/3, 0) = (.5, .6667, 1) -> increments (.5, .1667, .3333)
    #   loss_1 = .6*.5 + .3*.1667 + .1*.3333 = 0.38333
    # Class 2: errors (0.1, 0.6, 0.3), fg (0, 0, 1). Sorted: 0.6 (bg), 0.3 (fg), 0.1 (bg);
    #   Jaccard 1 - (1/2, 0, 0) = (.5, 1, 1) -> increments (.5, .5, 0); loss_2 = .3 + .15 = 0.45
    probs = _probs([[0.0, 0.9, 0.1], [0.0, 0.4, 0.6], [0.0, 0.3, 0.7], [0.5, 0.25, 0.25]])
    labels = torch.tensor([[[1, 1, 2, 0]]])
    assert float(lovasz_softmax(probs, labels)) == pytest.approx((0.38333333 + 0.45) / 2, abs=1e-6)


def test_lovasz_softmax_of_hard_predictions_is_one_minus_iou():
    # With one-hot predictions the Lovasz extension equals the Jaccard loss itself.
    labels = torch.tensor([[[1, 1, 1, 2, 2, 0]]])
    predicted = [1, 2, 1, 2, 1, 1]
    probs = _probs([[float(c == p) for c in range(3)] for p in predicted])
    iou_1 = 2 / 4  # tp {0, 2}; union {0, 1, 2, 4}  (the ignored pixel 5 does not count)
    iou_2 = 1 / 3  # tp {3}; union {1, 3, 4}
    assert float(lovasz_softmax(probs, labels)) == pytest.approx(1 - (iou_1 + iou_2) / 2, abs=1e-9)


def _edge_labels(height: int = 8, width: int = 16, edge: int = 8) -> torch.Tensor:
    labels = torch.ones(1, height, width, dtype=torch.long)
    labels[..., edge:] = 2
    return labels


def _edge_probs(edge: int, q: float = 1.0, height: int = 8, width: int = 16) -> torch.Tensor:
    """Class 1 with probability q left of ``edge``, class 2 with probability q right of it."""
    probs = torch.zeros(1, 3, height, width, dtype=torch.float64)
    probs[:, 1, :, :edge], probs[:, 2, :, :edge] = q, 1 - q
    probs[:, 1, :, edge:], probs[:, 2, :, edge:] = 1 - q, q
    return probs


def test_boundary_loss_on_a_straight_edge():
    labels = _edge_labels()
    # Perfect and near-miss boundaries: a shift of up to theta // 2 = 2 columns is tolerated.
    for shift in (0, 1, 2):
        assert float(boundary_loss(_edge_probs(8 + shift), labels)) == pytest.approx(0.0, abs=1e-6)
    # A shift of 3 columns puts every predicted boundary outside the tolerance: BF1 = 0.
    assert float(boundary_loss(_edge_probs(11), labels)) == pytest.approx(1.0, abs=1e-6)
    # Soft prediction q = 0.8 at the true edge: the predicted class-1 boundary (column 7) has
    # strength 2q - 1 = 0.6, so P = 1, R = 0.6, BF1 = 2 * 0.6 / 1.6 = 0.75, loss 0.25 (class 2
    # likewise at column 8).
    assert float(boundary_loss(_edge_probs(8, q=0.8), labels)) == pytest.approx(0.25, abs=1e-6)


def test_boundary_loss_ignores_predictions_on_ignored_pixels():
    labels = _edge_labels()
    labels[..., :, 12:] = 0  # right part unlabelled: whatever is predicted there is free
    probs = _edge_probs(8)
    probs[:, :, :, 13] = torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)[:, None]  # a stray stripe
    assert float(boundary_loss(probs, labels)) == pytest.approx(0.0, abs=1e-6)


def test_total_loss_weights_main_and_aux_heads():
    torch.manual_seed(0)
    labels = torch.randint(0, 4, (2, 8, 16))
    main, aux3, aux4 = (torch.randn(2, 4, 8, 16) for _ in range(3))
    weights = np.array([0.0, 1.0, 2.0, 0.5], dtype=np.float32)
    criterion = SegmentationLoss(weights, LossWeights())
    total, parts = criterion(main, [aux3, aux4], labels)

    def head(logits):
        probs = logits.softmax(1)
        return (
            weighted_cross_entropy(logits, labels, torch.as_tensor(weights))
            + lovasz_softmax(probs, labels)
            + 1.5 * boundary_loss(probs, labels)
        )

    expected = head(main) + 0.4 * (head(aux3) + head(aux4))
    assert float(total) == pytest.approx(float(expected), rel=1e-5)
    assert parts["total"] == pytest.approx(float(expected), rel=1e-5)
    assert set(parts) == {"wce", "lovasz", "boundary", "aux", "total"}
