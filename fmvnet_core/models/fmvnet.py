"""FMVNet, FMVNet-BN and Fast FMVNet (Sec. VI): ConvNeXt backbone + UPer head + FCN aux heads.

The variants are named configurations of one network (``ARCHITECTURES``):

- ``fmvnet``: ConvNeXt-T depths [3,3,9,3], dims [96,192,384,768], LayerNorm, FMVNet-Stem,
  UPer head width 512 (Table I, 59.25 M parameters).
- ``fmvnet_bn``: the same with BatchNorm, channels-first throughout (Sec. VI-C).
- ``fast_fmvnet``: BatchNorm, depths [3,4,6,3], dims [128]*4, UPer width 128
  (Table III, 4.31 M parameters).
- ``cpu_fmvnet_*``: Fast FMVNet narrowed for CPUs (equal or growing stage widths, a 1x1 head
  fusion); ``python -m fmvnet_core.benchmarks.complexity`` gives their sizes.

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
    fuse_kernel: int = 3  # the UPer head's fpn_bottleneck (UPerHead.fuse_kernel)
    fpn_kernel: int = 3  # the UPer head's fpn_convs (UPerHead.fpn_kernel)
    act: str = "gelu"  # the ConvNeXt blocks' activation (layers.ACTIVATIONS)


def _cpu_variant(
    depths: tuple[int, ...], dims: tuple[int, ...], head: int, act: str = "gelu", fpn_kernel: int = 3
) -> ArchConfig:
    """A CPU-sized Fast FMVNet: the same blocks, full-resolution FMVNet-Stem (Sec. VII-D: a 4x4
    stem cost 8.5 mIoU points) and UPer head, narrower stages, and a 1x1 fusion in the head."""
    return ArchConfig(depths, dims, "bn", head_channels=head, aux_channels=max(head, dims[2] // 2),
                      drop_path_rate=0.1, fuse_kernel=1, fpn_kernel=fpn_kernel, act=act)


ARCHITECTURES: dict[str, ArchConfig] = {
    "fmvnet": ArchConfig((3, 3, 9, 3), (96, 192, 384, 768), "ln", head_channels=512, aux_channels=256),
    "fmvnet_bn": ArchConfig((3, 3, 9, 3), (96, 192, 384, 768), "bn", head_channels=512, aux_channels=256),
    "fast_fmvnet": ArchConfig(
        (3, 4, 6, 3), (128, 128, 128, 128), "bn", head_channels=128, aux_channels=128, drop_path_rate=0.1
    ),
    # The CPU family (issue 18), explored as Table III explored depths and widths for GPU speed,
    # for two AVX2 cores at 64x512: "u" keeps Fast FMVNet's equal stage widths, "p" widens with
    # depth as FIDNet and CENet do, where the pixels are fewer.
    "cpu_fmvnet_u32": _cpu_variant((3, 4, 6, 3), (32, 32, 32, 32), head=32),
    "cpu_fmvnet_u40": _cpu_variant((3, 4, 6, 3), (40, 40, 40, 40), head=40),
    "cpu_fmvnet_p24": _cpu_variant((2, 2, 6, 2), (24, 48, 96, 192), head=32),
    "cpu_fmvnet_p32": _cpu_variant((2, 3, 6, 2), (32, 64, 96, 128), head=32),
    # The profile-guided rungs (issue 24): ReLU in the blocks (ONNX Runtime fuses it into the
    # convolution; the erf GELU was a fifth of p24's time) and 1x1 FPN convolutions in the head
    # (its 3x3 at full resolution was p24's largest node), widths growing 2x per stage.
    "cpu_fmvnet_r16": _cpu_variant((2, 2, 6, 2), (16, 32, 64, 128), head=24, act="relu", fpn_kernel=1),
    "cpu_fmvnet_r20": _cpu_variant((2, 2, 6, 2), (20, 40, 80, 160), head=24, act="relu", fpn_kernel=1),
    "cpu_fmvnet_r24": _cpu_variant((2, 2, 6, 2), (24, 48, 96, 192), head=32, act="relu", fpn_kernel=1),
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
            in_channels, config.depths, config.dims, config.norm, stem, config.drop_path_rate, config.layer_scale_init,
            config.act,
        )
        self.decode_head = UPerHead(config.dims, config.head_channels, num_classes, fuse_kernel=config.fuse_kernel,
                                    fpn_kernel=config.fpn_kernel)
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

