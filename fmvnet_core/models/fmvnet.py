"""FMVNet, FMVNet-BN and Fast FMVNet (Sec. VI): ConvNeXt backbone + UPer head + FCN aux heads.

The variants are named configurations of one network (``ARCHITECTURES``):

- ``fmvnet``: ConvNeXt-T depths [3,3,9,3], dims [96,192,384,768], LayerNorm, FMVNet-Stem,
  UPer head width 512 (Table I, 59.25 M parameters).
- ``fmvnet_bn``: the same with BatchNorm, channels-first throughout (Sec. VI-C).
- ``fast_fmvnet``: BatchNorm, depths [3,4,6,3], dims [128]*4, UPer width 128
  (Table III, 4.31 M parameters).

Auxiliary FCN heads on stages 3 and 4 (Sec. VII-D1) only run in training;
they are not part of the inference graph (``create_model(..., aux_heads=False)`` leaves them out).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from .convnext import ConvNeXt
from .heads import FCNHead, UPerHead, resize


@dataclass(frozen=True)
class ArchConfig:
    depths: tuple[int, ...]
    dims: tuple[int, ...]
    norm: str  # "ln" | "bn"
    head_channels: int
    aux_channels: int
    aux_stages: tuple[int, ...] = (2, 3)  # zero-based: stages 3 and 4
    # mmseg's UPerNet-ConvNeXt-T recipe: drop path 0.4, layer scale initialised to 1.0. The paper
    # does not give Fast FMVNet's drop path; 0.1 is our choice for the small model.
    drop_path_rate: float = 0.4
    layer_scale_init: float = 1.0


ARCHITECTURES: dict[str, ArchConfig] = {
    "fmvnet": ArchConfig((3, 3, 9, 3), (96, 192, 384, 768), "ln", head_channels=512, aux_channels=256),
    "fmvnet_bn": ArchConfig((3, 3, 9, 3), (96, 192, 384, 768), "bn", head_channels=512, aux_channels=256),
    "fast_fmvnet": ArchConfig(
        (3, 4, 6, 3), (128, 128, 128, 128), "bn", head_channels=128, aux_channels=128, drop_path_rate=0.1
    ),
}


class FMVNet(nn.Module):
    """Range image (B, in_channels, H, W) -> per-pixel logits (B, num_classes, H, W).

    ``eval()``: returns the logits. ``train()``: returns ``(logits, [aux_stage3, aux_stage4])``,
    every output upsampled (bilinear) to the input resolution.
    """

    def __init__(
        self, config: ArchConfig, num_classes: int, in_channels: int, stem: str, aux_heads: bool
    ) -> None:
        super().__init__()
        self.config = config
        self.backbone = ConvNeXt(
            in_channels, config.depths, config.dims, config.norm, stem, config.drop_path_rate, config.layer_scale_init
        )
        self.decode_head = UPerHead(config.dims, config.head_channels, num_classes)
        self.aux_heads = nn.ModuleList(
            [FCNHead(config.dims[i], config.aux_channels, num_classes) for i in config.aux_stages] if aux_heads else []
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor | tuple[torch.Tensor, list[torch.Tensor]]:
        size = x.shape[2:]
        features = self.backbone(x)
        logits = resize(self.decode_head(features), size)
        if not self.training:
            return logits
        aux = [resize(head(features[i]), size) for head, i in zip(self.aux_heads, self.config.aux_stages)]
        return logits, aux

