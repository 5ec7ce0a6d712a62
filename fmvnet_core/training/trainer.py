"""The trainer: one CPU .. many GPUs (torchrun, DistributedDataParallel), resumable bit for bit.

Settings of Sec. VII: AdamW (lr 0.002, weight decay 0.0001), seed 123, batch 8, 50
epochs; loss Eq. (14). The schedule (not given by the paper) is a linear warm-up followed
by a cosine decay to ``min_lr_ratio * lr``, stepped every iteration.

Distributed: under ``torchrun`` (``WORLD_SIZE`` > 1) the process group comes from ``env://``,
gloo on CPU and nccl on GPU; each rank draws its share of every epoch through a
``DistributedSampler`` (``batch_size`` is the global batch, split evenly over the ranks), and
losses and confusion matrices are summed over the ranks. The same code path runs with one
process (a sampler of one replica), so a one-CPU run and a torchrun run differ only in size.

Checkpoints (``<out>/checkpoints/last.pt``, the format of ``fmvnet_core.inference.export``) hold the
model, optimizer, scheduler, grad scaler, torch RNG states, the epoch, the global step and the
epoch's running sums; the sample order and the augmentation draw from (seed, epoch, index), so
a run resumed from a checkpoint continues exactly as an uninterrupted one would.
Mixed precision on GPU: bf16 autocast where the GPU supports it, else fp16 autocast with a
GradScaler (``run.amp: auto``); on CPU full fp32 unless ``run.amp: bf16``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, DistributedSampler

from .. import __version__
from ..datasets import ScanSequence
from ..errors import ConfigError
from ..evaluation.metrics import ConfusionMatrix
from ..models import create_model
from ..projection.pipeline import PipelineConfig
from ..projection.range_image import INPUT_CHANNELS
from ..support.progress import Progress
from .checkpoints import RESUME_FIX, read_checkpoint, resumed_checkpoint, rng_states, save_atomic, set_rng_states
from .data import RangeImageDataset
from .distributed import init_distributed, rank_batch
from .evaluate import Predictor, evaluate_sequences
from .losses import SegmentationLoss, class_weights
from .optimization import amp_dtype, warmup_cosine
from .sequences import open_sequences
from .train_config import DataConfig, ModelConfig, OptimConfig, RunConfig, TrainConfig, config_error


class Trainer:
    def __init__(self, config: TrainConfig, resume: str | Path | None = None, stream: TextIO = sys.stderr):
        """Set up a run of ``config`` in its phases: the ranks, the data, the model, the optimizer,
        then a fresh start or the state ``resume`` (``"auto"`` or a checkpoint) continues."""
        self.config = config
        self.stream = stream
        run = config.run
        self.ctx = init_distributed(run.device)
        if run.threads:
            torch.set_num_threads(run.threads)
        self.out_dir = Path(run.out_dir)
        self.seed = run.seed
        torch.manual_seed(self.seed)

        resumed = resumed_checkpoint(resume, self.out_dir, config.model.arch, config.data.dataset, self.ctx.device)
        if config.model.init and not Path(config.model.init).is_file():
            raise config_error("model.init", f"{config.model.init}: no such checkpoint file; give the last.pt of "
                               "an earlier run to start from its weights, or leave model.init unset")
        self.rank_batch = rank_batch(config.optim.batch_size, self.ctx.world)
        self._open_data(config.data, config.optim)
        self._build_model(config.model, run)
        self._build_optimizer(config.optim, run)
        self.step, self.epoch = 0, 0
        self.epoch_sums: dict[str, float] = {}
        self.history: list[dict[str, Any]] = []
        self.class_weights = (
            self._load(*resumed) if resumed is not None else self._class_weights(config.loss.weight_power)
        )
        self.criterion = SegmentationLoss(self.class_weights, config.loss).to(self.ctx.device)  # a LossConfig is LossWeights

    def _open_data(self, data: DataConfig, optim: OptimConfig) -> None:
        """The training scans as range images, the validation sequences, and each rank's share of
        every epoch (a ConfigError where they do not fill one batch)."""
        self.dataset_name = data.dataset
        self.train_set = RangeImageDataset(
            open_sequences(self.dataset_name, data.root, data.train, sensor=data.sensor), data.setting,
            PipelineConfig.from_dataset(self.dataset_name, width=data.width, sensor=data.sensor),
            self.config.augment, data.crop_width, data.cache_dir, self.seed, data.repeat,
        )
        self.classes, self.setting = self.train_set.classes, self.train_set.setting
        self.pipeline_config = self.train_set.pipeline_config
        self.val_sequences = open_sequences(self.dataset_name, data.root, data.val, "data.val", data.sensor)
        self.sensor = data.sensor

        self.sampler: DistributedSampler[int] = DistributedSampler(
            self.train_set, num_replicas=self.ctx.world, rank=self.ctx.rank, shuffle=True, seed=self.seed, drop_last=True
        )
        self.steps_per_epoch = len(self.sampler) // self.rank_batch
        if self.steps_per_epoch == 0:
            raise config_error("data.train", f"gives {len(self.train_set)} training scans, fewer than one batch of "
                               f"{optim.batch_size} (optim.batch_size); lower optim.batch_size or list more scans")
        self.epochs = optim.epochs
        self.total_steps = self.epochs * self.steps_per_epoch

    def _build_model(self, model_config: ModelConfig, run: RunConfig) -> None:
        """The network (from ``model.init``'s weights where given) on the rank's device, wrapped
        for DistributedDataParallel when there are several ranks."""
        self.arch, self.stem = model_config.arch, model_config.stem
        model = create_model(self.arch, self.classes.num_classes, in_channels=len(INPUT_CHANNELS), stem=self.stem,
                             drop_path_rate=model_config.drop_path_rate)
        if model_config.init:  # start from another run's weights (fine-tuning), not a resume
            self._load_init(model, Path(model_config.init))
        # channels-last: oneDNN's depthwise 7x7 convolutions run 2-3x faster in NHWC on CPU
        # (measured here: 11 vs 25-33 CPU-s per 2x6x64x256 step); also the fast layout for AMP on GPU.
        self.memory_format = torch.channels_last if run.channels_last else torch.contiguous_format
        model.to(self.ctx.device, memory_format=self.memory_format)  # type: ignore[call-overload]  # Module.to takes it; the stubs do not say so
        if self.ctx.distributed and self.ctx.device.type == "cuda":
            model = torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)  # type: ignore[no-untyped-call]  # torch leaves it unannotated
        self.model = model
        self.ddp = (
            DistributedDataParallel(model, device_ids=[self.ctx.device] if self.ctx.device.type == "cuda" else None)
            if self.ctx.distributed else model
        )

    def _build_optimizer(self, optim: OptimConfig, run: RunConfig) -> None:
        """AdamW on the model's parameters, its warm-up + cosine schedule, the autocast type and
        the grad scaler (enabled for fp16 only)."""
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=optim.lr, weight_decay=optim.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(
            self.optimizer, warmup_cosine(self.total_steps, optim.warmup_steps, optim.min_lr_ratio)
        )
        self.amp_dtype = amp_dtype(run.amp, self.ctx.device)
        self.scaler = torch.amp.GradScaler(self.ctx.device.type, enabled=self.amp_dtype == torch.float16)

    def _load_init(self, model: torch.nn.Module, path: Path) -> None:
        """``model.init``'s weights into ``model``: a checkpoint of the same architecture, stem and classes."""
        init = read_checkpoint(path, "model.init", ("model", "arch", "num_classes"))
        have = (init["arch"], init.get("stem", "fmvnet"), init["num_classes"])
        want = (self.arch, self.stem, self.classes.num_classes)
        if have != want:
            raise config_error("model.init", f"{path} holds a {have[0]} (stem {have[1]}) of {have[2]} classes, but the "
                               f"config trains a {want[0]} (stem {want[1]}) of {want[2]} classes ({self.dataset_name}); "
                               "give a checkpoint of that model.arch, model.stem and dataset, or leave model.init unset")
        model.load_state_dict(init["model"])

    def _class_weights(self, power: float) -> np.ndarray:
        """WCE weights from the training labels, counted on rank 0 and shared with the others."""
        counts = [self.train_set.label_counts() if self.ctx.main else None]
        if self.ctx.distributed:
            dist.broadcast_object_list(counts, src=0)
        return class_weights(np.asarray(counts[0]), power)

    # -- checkpoints ---------------------------------------------------------------------
    def checkpoint(self) -> dict[str, Any]:
        return {
            "model": self.model.state_dict(),
            "arch": self.arch,
            "stem": self.stem,
            "num_classes": self.classes.num_classes,
            "dataset": self.dataset_name,
            "sensor": self.sensor,  # None = the dataset's; export records it in the model
            "pipeline": self.pipeline_config.to_dict(),
            "setting": self.setting.name,
            "epoch": self.epoch,
            "step": self.step,
            "training_data": self.training_data(),
            "fmvnet_version": __version__,
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "scaler": self.scaler.state_dict(),
            "rng": rng_states(),
            "class_weights": torch.as_tensor(self.class_weights),
            "epoch_sums": dict(self.epoch_sums),
            "history": self.history,
            "config": self.config.to_dict(),
        }

    def training_data(self) -> str:
        """What the weights were trained on, for checkpoints and the ONNX metadata: each distinct
        sequence once (``x R`` where ``repeat`` lists it R times) and the ``model.init`` start."""
        distinct = {id(s): s for s in self.train_set.sequences}  # in the order they first appear
        repeats = Counter(id(s) for s in self.train_set.sequences)
        scans = ", ".join(
            f"{getattr(s, 'description', None) or getattr(s, 'path', s.dataset)} [{s.scan_ids[0]}..{s.scan_ids[-1]}]"
            + (f" x {repeats[key]}" if repeats[key] > 1 else "")
            for key, s in distinct.items()
        )
        init = self.config.model.init
        return (
            f"{self.dataset_name}: {len(self.train_set)} scans ({scans}); setting {self.setting.name}; "
            f"crop width {self.config.data.crop_width or 'full'}; {self.step} steps of batch "
            f"{self.config.optim.batch_size} ({self.step / self.steps_per_epoch:.1f} epochs)"
            + (f", starting from the weights of {init}" if init else "")
        )

    def save(self) -> Path:
        path = self.out_dir / "checkpoints" / "last.pt"
        if self.ctx.main:
            save_atomic(self.checkpoint(), path)
        return path

    def _load(self, path: Path, state: dict[str, Any]) -> np.ndarray:
        """Continue the run of ``state`` (:func:`~fmvnet_core.training.checkpoints.resumed_checkpoint`);
        returns its class weights."""
        pipeline, stored = self.pipeline_config.to_dict(), state["pipeline"]
        differ = [f"{key} {stored.get(key)!r} vs {pipeline.get(key)!r}" for key in {**stored, **pipeline}
                  if stored.get(key) != pipeline.get(key)]
        if differ:
            raise ConfigError(f"--resume {path}: the checkpoint's range images differ from the config's "
                              f"({', '.join(differ)}); {RESUME_FIX}")
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])
        self.scaler.load_state_dict(state["scaler"])
        set_rng_states({k: (v.cpu() if k == "torch" else [t.cpu() for t in v]) for k, v in state["rng"].items()})
        self.step, self.epoch = int(state["step"]), int(state["epoch"])
        self.epoch_sums = dict(state["epoch_sums"])
        self.history = list(state["history"])
        self.log(f"resumed from {path} at epoch {self.epoch}, step {self.step}")
        weights: np.ndarray = state["class_weights"].cpu().numpy()
        return weights

    # -- logging -------------------------------------------------------------------------
    def log(self, text: str) -> None:
        if self.ctx.main:
            self.stream.write(text + "\n")
            self.stream.flush()

    def _progress(self, done: int) -> Progress | None:
        """The epoch's progress bar from ``done`` steps (rank 0 only): redrawn on a terminal, a
        line every ``run.log_every`` steps and at the epoch's end otherwise."""
        if not self.ctx.main:
            return None
        return Progress(self.steps_per_epoch, f"epoch {self.epoch + 1}/{self.epochs}", self.stream,
                        initial=done, every=self.config.run.log_every)

    def _status(self, done: int, first: int, start_time: float, parts: dict[str, float]) -> str:
        """Step, losses, learning rate and seconds per step, for the progress bar."""
        rate = (time.perf_counter() - start_time) / max(done - first, 1)
        return (
            f"step {self.step}/{self.total_steps} "
            f"loss {parts['total']:.3f} (wce {parts['wce']:.3f} ls {parts['lovasz']:.3f} bd {parts['boundary']:.3f} "
            f"aux {parts['aux']:.3f}) lr {self.scheduler.get_last_lr()[0]:.2e} {rate:.2f} s/step"
        )

    # -- training ------------------------------------------------------------------------
    def train_step(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        inputs = batch["input"].to(self.ctx.device, non_blocking=True).contiguous(memory_format=self.memory_format)
        labels = batch["labels"].to(self.ctx.device, non_blocking=True)
        self.ddp.train()
        with torch.autocast(self.ctx.device.type, dtype=self.amp_dtype or torch.float32, enabled=self.amp_dtype is not None):
            logits, aux = self.ddp(inputs)
        parts: dict[str, float]
        loss, parts = self.criterion(logits, aux, labels)
        self.optimizer.zero_grad(set_to_none=True)
        self.scaler.scale(loss).backward()
        self.scaler.step(self.optimizer)
        self.scaler.update()
        self.scheduler.step()
        self.step += 1
        return parts

    def _loader(self, skip_batches: int) -> DataLoader[dict[str, torch.Tensor]]:
        self.sampler.set_epoch(self.epoch)
        self.train_set.set_epoch(self.epoch)
        indices = list(self.sampler)[: self.steps_per_epoch * self.rank_batch][skip_batches * self.rank_batch :]
        workers = self.config.run.workers
        return DataLoader(
            self.train_set, batch_size=self.rank_batch, sampler=indices, num_workers=workers,
            pin_memory=self.ctx.device.type == "cuda", generator=torch.Generator().manual_seed(self.seed),
            persistent_workers=False,
        )

    def fit(self) -> dict[str, Any]:
        """Train to the configured epochs (or to ``run.stop_after`` steps); returns the last metrics."""
        stop_after = self.config.run.stop_after
        eval_every = self.config.run.eval_every or 0
        checkpoint_every = self.config.run.checkpoint_every or 0
        self.log(
            f"training {self.arch} on {len(self.train_set)} scans ({self.setting.name}, "
            f"{self.pipeline_config.height}x{self.config.data.crop_width or self.pipeline_config.width}), "
            f"{self.ctx.world} rank(s) on {self.ctx.device}, {self.steps_per_epoch} steps/epoch x {self.epochs} epochs"
        )
        while self.epoch < self.epochs:
            done = first = self.step - self.epoch * self.steps_per_epoch
            start = time.perf_counter()
            progress = self._progress(done)
            for batch in self._loader(done):
                parts = self.train_step(batch)
                for key, value in parts.items():
                    self.epoch_sums[key] = self.epoch_sums.get(key, 0.0) + value
                done += 1
                if progress is not None:
                    progress.update(done, self._status(done, first, start, parts))
                if checkpoint_every and self.step % checkpoint_every == 0 and done < self.steps_per_epoch:
                    self.save()
                if stop_after is not None and self.step >= stop_after:
                    if done < self.steps_per_epoch:
                        if progress is not None:
                            progress.close()
                        self.save()
                        self.log(f"stopped after step {self.step} (run.stop_after); resume with --resume")
                        return {"step": self.step, "epoch": self.epoch, "stopped": True}
                    break
            seconds = time.perf_counter() - start
            self._end_epoch(seconds, eval_every)
            if stop_after is not None and self.step >= stop_after:
                self.log(f"stopped after step {self.step} (run.stop_after)")
                break
        self.check_replicas()
        return self.history[-1] if self.history else {}

    def parameter_digest(self) -> str:
        """SHA-256 of every parameter's bytes, in state-dict order."""
        digest = hashlib.sha256()
        for tensor in self.model.parameters():
            digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
        return digest.hexdigest()

    def check_replicas(self) -> None:
        """DDP keeps the replicas equal; verify it (a desync would silently train garbage)."""
        if not self.ctx.distributed:
            return
        digests: list[str | None] = [None] * self.ctx.world
        dist.all_gather_object(digests, self.parameter_digest())
        self.log(f"weights digest per rank: {' '.join(str(d)[:16] for d in digests)}")
        if len(set(digests)) != 1:
            raise RuntimeError(f"the {self.ctx.world} ranks ended with different weights: {digests}")

    def _end_epoch(self, seconds: float, eval_every: int) -> None:
        keys = sorted(self.epoch_sums)
        sums = self.ctx.all_sum(np.array([self.epoch_sums[k] for k in keys]))
        metrics: dict[str, Any] = {"epoch": self.epoch + 1, "step": self.step, "lr": self.scheduler.get_last_lr()[0],
                                   "seconds": round(seconds, 2)}
        metrics.update({f"loss_{k}": float(v) / (self.steps_per_epoch * self.ctx.world) for k, v in zip(keys, sums)})
        self.epoch += 1
        self.epoch_sums = {}
        if self.val_sequences and eval_every and (self.epoch % eval_every == 0 or self.epoch == self.epochs):
            matrix = self.evaluate(self.val_sequences)
            scores = matrix.scores(self.classes.names)
            metrics["val_miou"], metrics["val_iou"] = scores["miou"], scores["iou"]
            self.log(matrix.table(self.classes.names))
        self.history.append(metrics)
        self.log(
            f"epoch {metrics['epoch']}/{self.epochs} done in {seconds:.0f} s: loss {metrics.get('loss_total', float('nan')):.4f}"
            + (f", val mIoU {100 * metrics['val_miou']:.2f} %" if "val_miou" in metrics else "")
        )
        self.write_metrics()
        self.save()

    def write_metrics(self) -> None:
        if not self.ctx.main:
            return
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "metrics.json").write_text(json.dumps(self.history, indent=1))
        columns = sorted({k for row in self.history for k, v in row.items() if not isinstance(v, dict)})
        with (self.out_dir / "metrics.csv").open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(self.history)

    # -- evaluation ----------------------------------------------------------------------
    def predictor(self) -> Predictor:
        return torch_predictor(self.model, self.ctx.device, self.amp_dtype)

    def evaluate(self, sequences: list[ScanSequence]) -> ConfusionMatrix:
        """Per-point confusion over the sequences' scans (sharded over ranks, summed)."""
        matrix = evaluate_sequences(
            sequences, self.setting.name, self.pipeline_config, self.predictor(), self.classes.num_classes,
            shard=(self.ctx.rank, self.ctx.world),
        )
        matrix.counts = np.rint(self.ctx.all_sum(matrix.counts)).astype(np.int64)
        return matrix


def torch_predictor(model: torch.nn.Module, device: torch.device, amp_dtype: torch.dtype | None = None) -> Predictor:
    """(6, H, W) float32 -> ((H, W) uint16 argmax labels, (H, W) float32 max softmax), eval mode."""

    @torch.no_grad()
    def predict(tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        was_training = model.training
        model.eval()
        with torch.autocast(device.type, dtype=amp_dtype or torch.float32, enabled=amp_dtype is not None):
            logits = model(torch.from_numpy(tensor)[None].to(device).contiguous(memory_format=torch.channels_last))
        model.train(was_training)
        probs = logits.float().softmax(1)[0]
        confidence, labels = probs.max(0)
        return labels.to(torch.int32).cpu().numpy().astype(np.uint16), confidence.cpu().numpy()

    return predict
