"""Building blocks shared by the FMVNet variants: norms, drop path, exportable adaptive pooling."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class LayerNorm2d(nn.LayerNorm):
    """LayerNorm over the channel axis of a (B, C, H, W) tensor (ConvNeXt's channels-first LN)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.permute(0, 2, 3, 1)
        x = F.layer_norm(x, self.normalized_shape, self.weight, self.bias, self.eps)
        return x.permute(0, 3, 1, 2)


def norm_2d(kind: str, channels: int) -> nn.Module:
    """The channels-first norm of a variant: "ln" (LayerNorm2d, eps 1e-6 as ConvNeXt) or "bn"."""
    if kind == "ln":
        return LayerNorm2d(channels, eps=1e-6)
    if kind == "bn":
        return nn.BatchNorm2d(channels)
    raise ValueError(f"unknown norm {kind!r}; expected 'ln' or 'bn'")


ACTIVATIONS = ("gelu", "relu")


def activation(kind: str) -> nn.Module:
    """The ConvNeXt blocks' activation: "gelu" (exact, as ConvNeXt) or "relu"."""
    if kind == "gelu":
        return nn.GELU()
    if kind == "relu":
        return nn.ReLU()
    raise ValueError(f"unknown activation {kind!r}; expected one of {', '.join(ACTIVATIONS)}")


class DropPath(nn.Module):
    """Stochastic depth: drop a whole residual branch per sample while training."""

    def __init__(self, rate: float) -> None:
        super().__init__()
        self.rate = rate

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.rate == 0.0:
            return x
        keep = 1.0 - self.rate
        mask = x.new_empty((x.shape[0],) + (1,) * (x.ndim - 1)).bernoulli_(keep)
        return x * mask / keep


def _pool_matrix(size_in: torch.Tensor | int, size_out: int, like: torch.Tensor) -> torch.Tensor:
    """(size_out, size_in) averaging matrix of adaptive average pooling along one axis.

    Bin i covers [floor(i*n/s), ceil((i+1)*n/s)), exactly as ``F.adaptive_avg_pool2d``; built
    from the traced shape so the ONNX graph stays valid for any (dynamic) input size.
    """
    index_in = torch.arange(size_in, device=like.device)  # type: ignore[arg-type]  # a traced size is a 0-d tensor
    index_out = torch.arange(size_out, device=like.device)
    start = torch.div(index_out * size_in, size_out, rounding_mode="floor")
    end = torch.div((index_out + 1) * size_in + size_out - 1, size_out, rounding_mode="floor")
    inside = (index_in[None, :] >= start[:, None]) & (index_in[None, :] < end[:, None])
    return inside.to(like.dtype) / (end - start)[:, None].to(like.dtype)


def adaptive_avg_pool2d(x: torch.Tensor, output_size: int) -> torch.Tensor:
    """``F.adaptive_avg_pool2d`` as two matrix products (P_h @ x @ P_w^T).

    Why: ``torch.onnx.export`` rejects adaptive pooling whose output does not divide the input
    (UPer PPM scales 3 and 6 on the 8-row last stage of a 64-row range image); the matrix form
    is exact for any size and exports as MatMul.
    """
    height, width = x.shape[-2], x.shape[-1]
    pool_h = _pool_matrix(height, output_size, x)
    pool_w = _pool_matrix(width, output_size, x)
    return torch.matmul(torch.matmul(pool_h, x), pool_w.transpose(0, 1))


class ConvNormAct(nn.Sequential):
    """conv (no bias, a norm follows) -> norm -> activation: mmseg's ConvModule."""

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        kernel_size: int,
        norm: str,
        act: type[nn.Module] = nn.ReLU,
        groups: int = 1,
    ) -> None:
        super().__init__(
            nn.Conv2d(in_channels, out_channels, kernel_size, padding=kernel_size // 2, groups=groups, bias=False),
            norm_2d(norm, out_channels),
            act(),
        )
