"""The training loss of Eq. (14): L = w1 WCE + w2 Lovasz-softmax + w3 boundary, plus aux heads.

Loss = L(main) + w4 * sum_i L(aux_i), with w1, w2, w3, w4 = 1, 1, 1.5, 0.4 (paper). Train id 0
("unlabeled", and every empty range-image pixel) is ignored by all three terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

IGNORE = 0


def class_weights(counts: np.ndarray, power: float = 0.5) -> np.ndarray:
    """WCE class weights from label counts: w_c = f_c^-power (1/sqrt(freq) by default), normalised.

    f_c is the frequency of class c among the labelled (non-zero) pixels. Weights are scaled so
    that the frequency-weighted mean weight sum_c f_c w_c is 1, i.e. the weighted loss keeps the
    scale of plain cross-entropy. Class 0 gets weight 0; a class that never occurs gets the
    largest weight of the classes that do (it has no pixels to weigh, but must stay finite).
    """
    counts = np.asarray(counts, dtype=np.float64).copy()
    counts[IGNORE] = 0
    total = counts.sum()
    if total <= 0:
        raise ValueError("class_weights: no labelled pixels (all counts of classes >= 1 are zero)")
    freq = counts / total
    present = freq > 0
    weights = np.zeros_like(freq)
    weights[present] = freq[present] ** -power
    weights /= (freq * weights).sum()
    weights[~present] = weights[present].max()
    weights[IGNORE] = 0.0
    return weights.astype(np.float32)


def weighted_cross_entropy(logits: torch.Tensor, labels: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Class-weighted cross-entropy (weighted mean over non-ignored pixels)."""
    return F.cross_entropy(logits, labels, weight=weights, ignore_index=IGNORE)


def lovasz_softmax(probs: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Lovasz-softmax (Berman et al., CVPR 2018) over all non-ignored pixels of the batch.

    For each class c present in ``labels``: errors e_i = |[y_i = c] - p_ic| sorted in decreasing
    order, dotted with the gradient of the Lovasz extension of the Jaccard loss at the sorted
    ground truth; the loss is the mean over present classes (ignored class excluded).
    ``probs`` (B, C, H, W) softmax probabilities, ``labels`` (B, H, W) int64.
    """
    num_classes = probs.shape[1]
    flat_probs = probs.permute(0, 2, 3, 1).reshape(-1, num_classes)
    flat_labels = labels.reshape(-1)
    valid = flat_labels != IGNORE
    flat_probs, flat_labels = flat_probs[valid], flat_labels[valid]
    if flat_labels.numel() == 0:
        return probs.sum() * 0.0
    present = torch.unique(flat_labels)
    # (K, P): one row per present class, sorted along the contiguous last dimension.
    fg = (present[:, None] == flat_labels[None, :]).to(flat_probs.dtype)
    errors = (fg - flat_probs[:, present].T).abs()
    errors_sorted, order = torch.sort(errors, dim=1, descending=True)
    fg_sorted = torch.gather(fg, 1, order)
    gts = fg_sorted.sum(1, keepdim=True)
    intersection = gts - fg_sorted.cumsum(1)
    union = gts + (1.0 - fg_sorted).cumsum(1)
    jaccard = 1.0 - intersection / union
    jaccard = torch.cat([jaccard[:, :1], jaccard[:, 1:] - jaccard[:, :-1]], dim=1)
    return (errors_sorted * jaccard).sum(1).mean()


def _boundaries(maps: torch.Tensor, kernel: int) -> torch.Tensor:
    """Soft inner boundary of each class map: maxpool(1 - m) - (1 - m) over a kernel x kernel window."""
    inverse = 1.0 - maps
    return F.max_pool2d(inverse, kernel, stride=1, padding=kernel // 2) - inverse


def boundary_loss(probs: torch.Tensor, labels: torch.Tensor, theta0: int = 3, theta: int = 5) -> torch.Tensor:
    """Boundary loss (Bokhovkin & Burnaev 2019, as used by LiteHDSeg and CENet): 1 - BF1 score.

    Per image and class: gt/pred boundaries (theta0 window), each dilated by a theta window;
    precision P = sum(pred_b * gt_b_ext) / sum(pred_b), recall R = sum(pred_b_ext * gt_b) /
    sum(gt_b), BF1 = 2PR / (P + R). Loss = mean of (1 - BF1) over the (image, class) pairs whose
    class (>= 1) occurs in that image's labels. Ignored pixels (unlabelled points and the
    range image's empty pixels) count as every class, for ground truth and prediction alike, so
    no boundary forms against them: only borders between two labelled classes are scored.
    """
    num_classes = probs.shape[1]
    ignored = (labels == IGNORE).unsqueeze(1)
    one_hot = F.one_hot(labels, num_classes).permute(0, 3, 1, 2).to(probs.dtype)[:, 1:]
    present = one_hot.sum((2, 3)) > 0
    one_hot = one_hot.masked_fill(ignored, 1.0)
    probs = probs[:, 1:].masked_fill(ignored, 1.0)
    gt_b = _boundaries(one_hot, theta0)
    pred_b = _boundaries(probs, theta0)
    gt_b_ext = F.max_pool2d(gt_b, theta, stride=1, padding=theta // 2)
    pred_b_ext = F.max_pool2d(pred_b, theta, stride=1, padding=theta // 2)
    eps = 1e-7
    precision = (pred_b * gt_b_ext).sum((2, 3)) / (pred_b.sum((2, 3)) + eps)
    recall = (pred_b_ext * gt_b).sum((2, 3)) / (gt_b.sum((2, 3)) + eps)
    bf1 = 2 * precision * recall / (precision + recall + eps)
    if not present.any():
        return probs.sum() * 0.0
    return (1.0 - bf1)[present].mean()


@dataclass(frozen=True)
class LossWeights:
    """w1 (WCE), w2 (Lovasz), w3 (boundary), w4 (each auxiliary head) of Eq. (14)."""

    wce: float = 1.0
    lovasz: float = 1.0
    boundary: float = 1.5
    aux: float = 0.4


class SegmentationLoss(torch.nn.Module):
    """Eq. (14) over the main logits and the auxiliary heads' logits (all at input size)."""

    class_weights: torch.Tensor  # a buffer (register_buffer)

    def __init__(self, weights: np.ndarray, loss_weights: LossWeights = LossWeights()):
        super().__init__()
        self.register_buffer("class_weights", torch.as_tensor(weights, dtype=torch.float32))
        self.loss_weights = loss_weights

    def head_terms(self, logits: torch.Tensor, labels: torch.Tensor) -> dict[str, torch.Tensor]:
        logits = logits.float()  # the losses in fp32 also under autocast
        probs = logits.softmax(1)
        return {
            "wce": weighted_cross_entropy(logits, labels, self.class_weights),
            "lovasz": lovasz_softmax(probs, labels),
            "boundary": boundary_loss(probs, labels),
        }

    def head_loss(self, terms: dict[str, torch.Tensor]) -> torch.Tensor:
        w = self.loss_weights
        return w.wce * terms["wce"] + w.lovasz * terms["lovasz"] + w.boundary * terms["boundary"]

    def forward(
        self, logits: torch.Tensor, aux_logits: list[torch.Tensor], labels: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """-> (total loss, {"wce", "lovasz", "boundary" (main head), "aux", "total"} as floats)."""
        main_terms = self.head_terms(logits, labels)
        main = self.head_loss(main_terms)
        aux = sum((self.head_loss(self.head_terms(a, labels)) for a in aux_logits), torch.zeros((), device=logits.device))
        total = main + self.loss_weights.aux * aux
        parts = {k: float(v.detach()) for k, v in main_terms.items()}
        parts["aux"] = float(aux.detach())
        parts["total"] = float(total.detach())
        return total, parts
