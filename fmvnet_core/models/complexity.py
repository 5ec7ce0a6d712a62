"""Model size and cost: inference parameters and multiply-accumulates, as the paper reports them.

The paper's "FLOPs" (Table III: Fast FMVNet 190.60 G at 6x64x2048) are
multiply-accumulates, as mmcv's ``get_flops`` counts them; ``torch.utils.flop_counter`` counts
2 FLOPs per MAC, so ``macs = flops / 2``.
"""

from __future__ import annotations

import torch
from torch.utils.flop_counter import FlopCounterMode

from . import create_model


def count_macs(name: str, num_classes: int, shape: tuple[int, int, int], stem: str = "fmvnet") -> int:
    """Multiply-accumulates of one eval forward of an input (C, H, W), counted on the meta device

    (shapes only, no arithmetic: instant even for FMVNet at 64x2048). Convolutions and matrix
    products only; norms, activations and resampling (< 1 % here) are not counted.
    """
    with torch.device("meta"):
        model = create_model(name, num_classes, in_channels=shape[0], stem=stem, aux_heads=False).eval()
        x = torch.zeros(1, *shape)
    counter = FlopCounterMode(display=False)
    with counter, torch.no_grad():
        model(x)
    return counter.get_total_flops() // 2


def parameter_count(name: str, num_classes: int, stem: str = "fmvnet") -> int:
    """Parameters of the inference graph (built without the training-only aux heads, on the meta device)."""
    with torch.device("meta"):
        return sum(p.numel() for p in create_model(name, num_classes, stem=stem, aux_heads=False).parameters())


# The paper's figures (M parameters, G "FLOPs" = G MACs at 6x64x2048, 20 SemanticKITTI classes):
# Table I, Table III, Table VIII, Table XV.
PAPER_FIGURES: dict[tuple[str, str], tuple[float, float | None]] = {
    ("fast_fmvnet", "fmvnet"): (4.31, 190.60),
    ("fmvnet_bn", "fmvnet"): (59.3, None),
    ("fmvnet", "fmvnet"): (59.25, 1869.53),
    ("fmvnet", "pointnet"): (59.26, 1870.70),
    ("fmvnet", "cenet"): (59.33, 1879.34),
    ("fmvnet", "mm_a"): (59.34, 1880.38),
    ("fmvnet", "mm_b"): (59.32, 1878.34),
    ("fmvnet", "mm_c"): (59.27, 1871.55),
}
