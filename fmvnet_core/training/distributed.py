"""One CPU .. many GPUs: the process group under ``torchrun`` (``WORLD_SIZE`` > 1, ``env://``,
gloo on CPU and nccl on GPU), each rank's share of the batch, and sums over the ranks."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as dist

from .train_config import config_error


@dataclass(frozen=True)
class DistContext:
    rank: int
    world: int
    device: torch.device

    @property
    def distributed(self) -> bool:
        return self.world > 1

    @property
    def main(self) -> bool:
        return self.rank == 0

    def all_sum(self, values: np.ndarray) -> np.ndarray:
        if not self.distributed:
            return values
        tensor = torch.as_tensor(values, dtype=torch.float64, device=self.device)
        dist.all_reduce(tensor)
        return tensor.cpu().numpy()


def init_distributed(device_name: str) -> DistContext:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    use_cuda = torch.cuda.is_available() if device_name == "auto" else device_name == "cuda"
    if use_cuda and not torch.cuda.is_available():
        raise config_error("run.device", "is cuda, but torch sees no CUDA GPU; set run.device to auto or cpu")
    device = torch.device(f"cuda:{local_rank}" if use_cuda else "cpu")
    if use_cuda:
        torch.cuda.set_device(device)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if use_cuda else "gloo", init_method="env://")
    return DistContext(rank, world, device)


def rank_batch(batch: int, world: int) -> int:
    """Each rank's share of ``optim.batch_size`` (>= 2, checked when read) over ``world`` ranks."""
    if batch % world:
        raise config_error("optim.batch_size", f"{batch} does not split evenly over the {world} ranks; "
                           f"make it a multiple of {world}")
    if batch // world < 2:
        # BatchNorm after the PPM's 1x1 pooling sees one value per channel with one sample.
        raise config_error("optim.batch_size", f"{batch} leaves {batch // world} sample per rank over {world} ranks, "
                           f"and BatchNorm needs 2; make it at least {2 * world}")
    return batch // world
