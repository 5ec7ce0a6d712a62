"""Decode heads: UPer head (Xiao et al. 2018, as in mmseg's UPerNet-ConvNeXt) and FCN auxiliary head."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .layers import ConvNormAct, adaptive_avg_pool2d


def resize(x: torch.Tensor, size: tuple[int, int] | torch.Size) -> torch.Tensor:
    return F.interpolate(x, size=size, mode="bilinear", align_corners=False)


class UPerHead(nn.Module):
    """Pyramid pooling on the last stage + FPN over all stages, fused at the first stage's size."""

    def __init__(
        self,
        in_channels: tuple[int, ...],
        channels: int,
        num_classes: int,
        pool_scales: tuple[int, ...] = (1, 2, 3, 6),
        dropout: float = 0.1,
        fuse_kernel: int = 3,
        fpn_kernel: int = 3,
    ) -> None:
        super().__init__()
        self.pool_scales = tuple(pool_scales)
        self.ppm = nn.ModuleList([ConvNormAct(in_channels[-1], channels, 1, "bn") for _ in pool_scales])
        self.bottleneck = ConvNormAct(in_channels[-1] + len(pool_scales) * channels, channels, 3, "bn")
        self.lateral_convs = nn.ModuleList([ConvNormAct(c, channels, 1, "bn") for c in in_channels[:-1]])
        # fpn_convs[0] runs at full resolution: as a 3x3 it is the CPU family's largest head node.
        self.fpn_convs = nn.ModuleList([ConvNormAct(channels, channels, fpn_kernel, "bn") for _ in in_channels[:-1]])
        # The fusion runs at the first stage's (full) resolution over all stages' channels: with
        # a 3x3 kernel it is 40 % of Fast FMVNet's arithmetic, so the CPU variants fuse with a 1x1.
        self.fpn_bottleneck = ConvNormAct(len(in_channels) * channels, channels, fuse_kernel, "bn")
        self.dropout = nn.Dropout2d(dropout)
        self.classifier = nn.Conv2d(channels, num_classes, 1)

    def _psp(self, x: torch.Tensor) -> torch.Tensor:
        size = x.shape[2:]
        pooled = [resize(conv(adaptive_avg_pool2d(x, scale)), size) for scale, conv in zip(self.pool_scales, self.ppm)]
        return self.bottleneck(torch.cat([x, *pooled], dim=1))

    def forward(self, features: list[torch.Tensor]) -> torch.Tensor:
        laterals = [conv(f) for conv, f in zip(self.lateral_convs, features)] + [self._psp(features[-1])]
        for i in range(len(laterals) - 1, 0, -1):
            laterals[i - 1] = laterals[i - 1] + resize(laterals[i], laterals[i - 1].shape[2:])
        outs = [conv(lat) for conv, lat in zip(self.fpn_convs, laterals[:-1])] + [laterals[-1]]
        size = outs[0].shape[2:]
        fused = torch.cat([outs[0]] + [resize(o, size) for o in outs[1:]], dim=1)
        return self.classifier(self.dropout(self.fpn_bottleneck(fused)))


class FCNHead(nn.Module):
    """Auxiliary head on one stage: conv 3x3 -> BN -> ReLU -> dropout -> 1x1 classifier."""

    def __init__(self, in_channels: int, channels: int, num_classes: int, dropout: float = 0.1) -> None:
        super().__init__()
        self.conv = ConvNormAct(in_channels, channels, 3, "bn")
        self.dropout = nn.Dropout2d(dropout)
        self.classifier = nn.Conv2d(channels, num_classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.classifier(self.dropout(self.conv(x)))
