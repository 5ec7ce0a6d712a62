"""Stem modules of Sec. VII-D2 (Fig. 7): inputs (B, 6, H, W) -> (B, C, H, W).

All stems keep the input resolution (stride 1). "Basic convolution module" = conv -> norm -> GELU.
The MM (multi-modal) stems treat each input channel as its own modality: their "depthwise"
convolutions use ``groups = in_channels`` of the first module (6), with a channel multiplier,
which is what reproduces the parameter counts and MACs of Table VIII (59.34 /
59.32 / 59.27 M).
"""

from __future__ import annotations

import math

from torch import nn

from .layers import ConvNormAct, norm_2d

STEMS = ("fmvnet", "pointnet", "cenet", "mm_a", "mm_b", "mm_c")


def _basic(in_channels: int, out_channels: int, kernel_size: int, norm: str, groups: int = 1) -> nn.Module:
    # Modality groups must divide both widths (e.g. 72 -> 128 in Fast FMVNet): use the largest that does.
    groups = math.gcd(groups, in_channels, out_channels)
    return ConvNormAct(in_channels, out_channels, kernel_size, norm, act=nn.GELU, groups=groups)


def build_stem(name: str, in_channels: int, out_channels: int, norm: str) -> nn.Module:
    """The stem called ``name`` (one of ``STEMS``) with the variant's norm ("ln" or "bn")."""
    if name == "fmvnet":  # FMVNet-Stem: conv 1x1 stride 1 + norm (ConvNeXt's 4x4/4 stem made 1x1/1)
        return nn.Sequential(nn.Conv2d(in_channels, out_channels, 1), norm_2d(norm, out_channels))
    if name == "pointnet":  # three 1x1 modules, 48 -> 64 -> C
        return nn.Sequential(
            _basic(in_channels, 48, 1, norm), _basic(48, 64, 1, norm), _basic(64, out_channels, 1, norm)
        )
    if name == "cenet":  # three 3x3 modules, 32 -> 64 -> C
        return nn.Sequential(
            _basic(in_channels, 32, 3, norm), _basic(32, 64, 3, norm), _basic(64, out_channels, 3, norm)
        )
    modality_groups = in_channels
    if name == "mm_a":  # CENet-Stem with a depthwise first module widened to 48
        return nn.Sequential(
            _basic(in_channels, 48, 3, norm, groups=modality_groups),
            _basic(48, 64, 3, norm),
            _basic(64, out_channels, 3, norm),
        )
    if name == "mm_b":  # also the second module depthwise, widened to 72
        return nn.Sequential(
            _basic(in_channels, 48, 3, norm, groups=modality_groups),
            _basic(48, 72, 3, norm, groups=modality_groups),
            _basic(72, out_channels, 3, norm),
        )
    if name == "mm_c":  # every module depthwise
        return nn.Sequential(
            _basic(in_channels, 48, 3, norm, groups=modality_groups),
            _basic(48, 72, 3, norm, groups=modality_groups),
            _basic(72, out_channels, 3, norm, groups=modality_groups),
        )
    raise ValueError(f"unknown stem {name!r}; known: {', '.join(STEMS)}")
