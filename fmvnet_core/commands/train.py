"""``fmvnet train CONFIG.yaml [section.key=value ...] [--resume [PATH]]``.

Runs on one CPU as is and on many GPUs under torchrun, e.g.
``torchrun --nproc_per_node 4 -m fmvnet_ros.cli train config/train/semantickitti_fast_fmvnet.yaml``.
Writes ``<run.out_dir>/checkpoints/last.pt``, ``metrics.csv``, ``metrics.json`` and ``config.yaml``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
import yaml

from ..config import load_yaml
from ..errors import ConfigError
from ..training.train_config import TrainConfig, TrainingConfigError, apply_overrides
from ..training.trainer import Trainer


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", type=Path, help="training YAML (config/train/*.yaml)")
    parser.add_argument("overrides", nargs="*", help="section.key=value overrides, e.g. optim.epochs=2")
    parser.add_argument("--sensor", help="sensor profile of config/sensors.yaml to train for (sets data.sensor: "
                        "range-image height = its rings, simulated scans of its beams), e.g. vlp32c")
    parser.add_argument(
        "--resume", nargs="?", const="auto", default=None,
        help="continue from a checkpoint (default: <out_dir>/checkpoints/last.pt if it exists)",
    )


def load_config(path: Path, overrides: list[str]) -> TrainConfig:
    """The training config of a YAML file with ``section.key=value`` overrides applied; every
    mistake a :class:`ConfigError` naming the file and ``section.key``."""
    data = load_yaml(path)
    try:
        return TrainConfig.from_dict(apply_overrides(data, overrides))
    except ConfigError as err:
        raise err.located(path) from err


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config, args.overrides + ([f"data.sensor={args.sensor}"] if args.sensor else []))
    try:
        trainer = Trainer(config, resume=args.resume)
    except TrainingConfigError as err:  # what only the run can check (folders, checkpoints, ranks)
        raise err.located(args.config) from err
    if trainer.ctx.main:
        trainer.out_dir.mkdir(parents=True, exist_ok=True)
        (trainer.out_dir / "config.yaml").write_text(yaml.safe_dump(config.to_dict(), sort_keys=False))
    try:
        trainer.fit()
        if torch.distributed.is_initialized():
            # Every rank done before any tears the group down: without it, gloo now and then
            # aborted rank 0 at exit ("terminate called without an active exception").
            torch.distributed.barrier()
    finally:
        if torch.distributed.is_initialized():
            torch.distributed.destroy_process_group()
    return 0
