"""ConvNeXt backbone (Liu et al. 2022) as revised into FMVNet (Sec. VI).

One implementation serves every variant: ``norm="ln"`` is ConvNeXt's block (channels-last
LayerNorm + Linear layers, FMVNet); ``norm="bn"`` is the channels-first block of
Sec. VI-C (BatchNorm + 1x1 convs, no permutes; FMVNet-BN and Fast FMVNet).
"""

from __future__ import annotations

import torch
from torch import nn

from .layers import DropPath, activation, norm_2d
from .stems import build_stem


class ConvNeXtBlock(nn.Module):
    """dwconv 7x7 -> norm -> pointwise 4x -> activation -> pointwise -> layer scale -> drop path + skip.

    The activation is ConvNeXt's exact GELU, or ReLU for the CPU family: ONNX Runtime fuses a ReLU
    into the convolution before it, while the erf GELU runs as a node of its own over the 4x
    widened tensor.
    """

    def __init__(self, channels: int, norm: str, drop_path: float, layer_scale_init: float, act: str = "gelu") -> None:
        super().__init__()
        self.channels_last = norm == "ln"
        self.dwconv = nn.Conv2d(channels, channels, 7, padding=3, groups=channels)
        if self.channels_last:
            self.norm: nn.Module = nn.LayerNorm(channels, eps=1e-6)
            self.pwconv1: nn.Module = nn.Linear(channels, 4 * channels)
            self.pwconv2: nn.Module = nn.Linear(4 * channels, channels)
        else:
            self.norm = nn.BatchNorm2d(channels)
            self.pwconv1 = nn.Conv2d(channels, 4 * channels, 1)
            self.pwconv2 = nn.Conv2d(4 * channels, channels, 1)
        self.act = activation(act)
        scale_shape = (channels,) if self.channels_last else (channels, 1, 1)
        self.gamma = nn.Parameter(torch.full(scale_shape, layer_scale_init))
        self.drop_path = DropPath(drop_path)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.dwconv(x)
        if self.channels_last:
            y = y.permute(0, 2, 3, 1)
        y = self.gamma * self.pwconv2(self.act(self.pwconv1(self.norm(y))))
        if self.channels_last:
            y = y.permute(0, 3, 1, 2)
        return x + self.drop_path(y)


class ConvNeXt(nn.Module):
    """Stem + four stages; returns the four stage outputs, each normalised (Sec. VI-B3)."""

    def __init__(
        self,
        in_channels: int,
        depths: tuple[int, ...],
        dims: tuple[int, ...],
        norm: str,
        stem: str,
        drop_path_rate: float,
        layer_scale_init: float,
        act: str = "gelu",
    ) -> None:
        super().__init__()
        if len(depths) != len(dims):
            raise ValueError(f"depths {depths} and dims {dims} must have the same length")
        self.downsamples = nn.ModuleList([build_stem(stem, in_channels, dims[0], norm)])
        for i in range(1, len(dims)):
            self.downsamples.append(nn.Sequential(norm_2d(norm, dims[i - 1]), nn.Conv2d(dims[i - 1], dims[i], 2, 2)))
        total = sum(depths)  # drop path grows linearly with depth, 0 -> drop_path_rate
        rates = [drop_path_rate * i / max(total - 1, 1) for i in range(total)]
        self.stages = nn.ModuleList()
        start = 0
        for depth, dim in zip(depths, dims):
            self.stages.append(
                nn.Sequential(*[ConvNeXtBlock(dim, norm, rates[start + j], layer_scale_init, act) for j in range(depth)])
            )
            start += depth
        self.out_norms = nn.ModuleList([norm_2d(norm, dim) for dim in dims])

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        outputs = []
        for downsample, stage, out_norm in zip(self.downsamples, self.stages, self.out_norms):
            x = stage(downsample(x))
            outputs.append(out_norm(x))
        return outputs
