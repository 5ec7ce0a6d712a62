"""FMVNet models in torch (training and export only; the runtime path uses ``fmvnet_core.inference.engine``)."""

from __future__ import annotations

from dataclasses import replace

from ..projection.range_image import INPUT_CHANNELS
from .fmvnet import ARCHITECTURES, ArchConfig, FMVNet
from .stems import STEMS

__all__ = ["ARCHITECTURES", "STEMS", "ArchConfig", "FMVNet", "create_model", "model_names"]


def model_names() -> list[str]:
    return list(ARCHITECTURES)


def create_model(
    name: str,
    num_classes: int,
    in_channels: int = len(INPUT_CHANNELS),
    stem: str = "fmvnet",
    aux_heads: bool = True,
    *,
    drop_path_rate: float | None = None,
) -> FMVNet:
    """Build the named variant (one of :data:`ARCHITECTURES`) with the given stem."""
    if name not in ARCHITECTURES:
        raise ValueError(f"unknown model {name!r}; known: {', '.join(ARCHITECTURES)}")
    if stem not in STEMS:
        raise ValueError(f"unknown stem {stem!r}; known: {', '.join(STEMS)}")
    if num_classes < 2:
        raise ValueError(f"num_classes must be >= 2, got {num_classes}")
    config = ARCHITECTURES[name]
    if drop_path_rate is not None:
        config = replace(config, drop_path_rate=drop_path_rate)
    return FMVNet(config, num_classes, in_channels, stem, aux_heads)
