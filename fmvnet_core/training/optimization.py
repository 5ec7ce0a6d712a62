"""The optimizer's schedule and the autocast precision: a linear warm-up followed by a cosine
decay to ``min_lr_ratio * lr`` (not given by the paper), stepped every iteration; bf16 or fp16
autocast from ``run.amp``."""

from __future__ import annotations

import math
from collections.abc import Callable

import torch


def warmup_cosine(total_steps: int, warmup_steps: int, min_ratio: float) -> Callable[[int], float]:
    """LR factor at a step: linear warm-up from 1/warmup to 1, then cosine down to ``min_ratio``."""
    warmup_steps = min(warmup_steps, max(total_steps - 1, 0))

    def factor(step: int) -> float:
        if step < warmup_steps:
            return (step + 1) / warmup_steps
        progress = min((step - warmup_steps) / max(total_steps - warmup_steps, 1), 1.0)
        return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))

    return factor


def amp_dtype(amp: str, device: torch.device) -> torch.dtype | None:
    """The autocast type of ``run.amp`` (a train_config.AmpMode, checked when read) on
    ``device``: ``auto`` is bf16 where the GPU supports it, else fp16, and none on CPU."""
    if amp == "none":
        return None
    if amp == "auto":
        if device.type != "cuda":
            return None
        return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
    return torch.bfloat16 if amp == "bf16" else torch.float16
