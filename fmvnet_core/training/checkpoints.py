"""Training checkpoints (``<out>/checkpoints/last.pt``, the format of ``fmvnet_core.inference.export``):
reading one back with its keys checked, finding the one ``--resume`` continues, writing one
atomically, and the torch RNG states they carry."""

from __future__ import annotations

import os
import pickle
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from ..errors import ConfigError

#: what :meth:`~fmvnet_core.training.trainer.Trainer.checkpoint` writes and a resumed run reads back
RESUME_KEYS = ("model", "arch", "dataset", "pipeline", "optimizer", "scheduler", "scaler", "rng", "step", "epoch",
               "epoch_sums", "history", "class_weights")
RESUME_FIX = "resume with the config the run was started with, or choose a new run.out_dir to start afresh"


def read_checkpoint(path: Path, what: str, keys: Sequence[str], device: torch.device | str = "cpu") -> dict[str, Any]:
    """A training checkpoint (``torch.load``, weights only) holding ``keys``, or a ConfigError
    naming ``what`` (``model.init``, ``--resume``) and the file."""
    try:
        state = torch.load(path, map_location=device, weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError) as err:
        raise ConfigError(f"{what} {path}: not a checkpoint torch can read ({' '.join(str(err).split())[:200]}); "
                          "give the last.pt of a training run") from err
    missing = [key for key in keys if not isinstance(state, dict) or key not in state]
    if missing:
        raise ConfigError(f"{what} {path}: not a training checkpoint of fmvnet (no {', '.join(missing)}); "
                          "give the last.pt of a training run")
    checkpoint: dict[str, Any] = state
    return checkpoint


def resumed_checkpoint(
    resume: str | Path | None, out_dir: Path, arch: str, dataset: str, device: torch.device | str
) -> tuple[Path, dict[str, Any]] | None:
    """The checkpoint ``--resume`` continues and what it holds: ``"auto"``:
    ``<out_dir>/checkpoints/last.pt`` if there is one; a path: that file, which must exist
    and hold a run of ``arch`` (model.arch) on ``dataset`` (data.dataset)."""
    if resume is None:
        return None
    path = out_dir / "checkpoints" / "last.pt" if resume == "auto" else Path(resume)
    if not path.is_file():
        if resume == "auto":
            return None
        raise ConfigError(f"--resume {resume}: no such checkpoint file; give the last.pt of the run to continue, "
                          f"or --resume alone for {out_dir / 'checkpoints' / 'last.pt'} (run.out_dir)")
    state = read_checkpoint(path, "--resume", RESUME_KEYS, device)
    if (state["arch"], state["dataset"]) != (arch, dataset):
        raise ConfigError(f"--resume {path}: a checkpoint of {state['arch']} on {state['dataset']}, but the config "
                          f"trains {arch} on {dataset} (model.arch, data.dataset); {RESUME_FIX}")
    return path, state


def save_atomic(obj: dict[str, Any], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def rng_states() -> dict[str, Any]:
    states: dict[str, Any] = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        states["cuda"] = torch.cuda.get_rng_state_all()
    return states


def set_rng_states(states: dict[str, Any]) -> None:
    torch.set_rng_state(states["torch"])
    if "cuda" in states and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(states["cuda"])
