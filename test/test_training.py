"""Training data (five settings, cache, crops), augmentation, evaluation, resume and torchrun."""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from fmvnet_core.commands.eval import run_model
from fmvnet_core.commands.train import load_config
from fmvnet_core.config import dataset_config
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.errors import ConfigError
from fmvnet_core.models import model_names
from fmvnet_core.projection.pipeline import PipelineConfig
from fmvnet_core.training.augment import (
    AugmentConfig,
    LabelledPoints,
    lasermix,
    polarmix,
    random_flip,
    random_rotation,
    random_scaling,
)
from fmvnet_core.training.data import RangeImageDataset
from fmvnet_core.training.evaluate import evaluate_sequences
from fmvnet_core.training.setting import PAPER_SETTINGS, parse_setting
from fmvnet_core.training.train_config import TrainConfig, apply_overrides
from fmvnet_core.training.trainer import Trainer

REPO = Path(__file__).resolve().parent.parent
KITTI = PipelineConfig.from_dataset("semantickitti")


@pytest.fixture(scope="module")
def sequence(kitti_sequence) -> SemanticKittiSequence:
    return SemanticKittiSequence(kitti_sequence, "0-2")


def test_five_settings_on_real_scans(sequence):
    kept = {}
    for setting in PAPER_SETTINGS:
        data = RangeImageDataset([sequence], setting, KITTI)
        item = data[0]
        assert item["input"].shape == (6, 64, 2048) and item["input"].dtype == torch.float32
        assert item["labels"].shape == (64, 2048) and item["labels"].dtype == torch.int64
        mask = item["input"][5]
        assert set(mask.unique().tolist()) <= {0.0, 1.0}
        assert ((item["labels"] > 0) <= (mask > 0)).all()  # a labelled pixel always holds a value
        kept[setting] = float(mask.mean())
    # SU++ keeps more pixels than SP, skewing keeps more than deskewed, KNNI fills more still.
    assert kept["su_dsk"] > kept["sp_dsk"] and kept["su_sk"] > kept["su_dsk"] > 0.8
    assert kept["su_sk_knni"] > kept["su_sk"]
    with pytest.raises(ValueError, match="unknown input setting 'su_raw'"):
        parse_setting("su_raw")


def _tagged(scan: LabelledPoints, offset: int = 0) -> LabelledPoints:
    """Use the ring field to carry each point's original index through the transforms."""
    return LabelledPoints(scan.points, scan.labels, np.arange(len(scan.labels), dtype=np.int32) + offset)


def test_augmentations_keep_points_and_labels_together(sequence):
    data = RangeImageDataset([sequence], "su_dsk", KITTI)
    a, b = _tagged(data.labelled_points(0)), _tagged(data.labelled_points(1), offset=10**6)
    rng = np.random.default_rng(0)
    rng_a = np.linalg.norm(a.points[:, :3], axis=1)
    for transform in (random_rotation, lambda s, r: random_flip(s, r, 1.0), random_scaling):
        out = transform(a, rng)
        ids = out.ring_index
        np.testing.assert_array_equal(out.labels, a.labels[ids])
        np.testing.assert_array_equal(out.points[:, 3], a.points[ids, 3])
        ratio = np.linalg.norm(out.points[:, :3], axis=1) / rng_a[ids]
        assert np.ptp(ratio) < 1e-4 and 0.95 - 1e-6 <= ratio[0] <= 1.05 + 1e-6  # rigid or one scale
    cars = np.array([dataset_config("semantickitti").classes.names.index("car")], dtype=np.uint16)
    for mixed in (polarmix(a, b, rng, cars), lasermix(a, b, rng)):
        from_a = mixed.ring_index < 10**6
        ids_a, ids_b = mixed.ring_index[from_a], mixed.ring_index[~from_a] - 10**6
        np.testing.assert_array_equal(mixed.labels[from_a], a.labels[ids_a])
        np.testing.assert_array_equal(mixed.labels[~from_a], b.labels[ids_b])
        np.testing.assert_array_equal(mixed.points[from_a, 3], a.points[ids_a, 3])
        np.testing.assert_array_equal(mixed.points[~from_a, 3], b.points[ids_b, 3])
        assert from_a.any() and (~from_a).any()
    pasted = polarmix(a, b, rng, cars)
    copies = np.bincount(pasted.ring_index[pasted.ring_index >= 10**6] - 10**6, minlength=len(b.labels))
    is_car = b.labels == cars[0]
    # 3 rotated copies of every car point of b, plus the original where it lies in the swapped sector.
    assert set(np.unique(copies[is_car])) == {3, 4} and copies[~is_car].max() == 1


def test_augmented_samples_are_reproducible_and_cropped(sequence):
    config = AugmentConfig(polarmix=1.0, lasermix=1.0, polarmix_classes=("car",))
    data = RangeImageDataset([sequence], "su_sk_knni", KITTI, config, crop_width=128, seed=5)
    x1, y1 = data.sample(1)
    x2, y2 = data.sample(1)
    assert x1.shape == (6, 64, 128) and y1.shape == (64, 128)
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(y1, y2)
    data.set_epoch(1)
    assert not np.array_equal(data.sample(1)[0], x1)  # another epoch draws another augmentation


def test_cache_serves_only_matching_images(kitti_sequence, tmp_path):
    seq_dir = tmp_path / "00"
    for sub in ("velodyne", "labels"):
        (seq_dir / sub).mkdir(parents=True)
        src = kitti_sequence / sub / ("000000.bin" if sub == "velodyne" else "000000.label")
        (seq_dir / sub / src.name).write_bytes(src.read_bytes())
    cache = tmp_path / "cache"
    seq = SemanticKittiSequence(seq_dir)
    first = RangeImageDataset([seq], "su_dsk", KITTI, cache_dir=cache)
    x, y = first.sample(0)
    assert len(list(cache.glob("*.npz"))) == 1
    np.testing.assert_array_equal(RangeImageDataset([seq], "su_dsk", KITTI, cache_dir=cache).sample(0)[1], y)
    # Another setting or pipeline config is another entry, never the cached one.
    knni = RangeImageDataset([seq], "su_dsk_knni", KITTI, cache_dir=cache).sample(0)[0]
    assert not np.array_equal(knni[5], x[5])
    narrow = RangeImageDataset([seq], "su_dsk", replace(KITTI, width=1024), cache_dir=cache).sample(0)[0]
    assert narrow.shape == (6, 64, 1024) and len(list(cache.glob("*.npz"))) == 3
    # Changed labels on disk: the stale entry is not served.
    labels_file = seq_dir / "labels" / "000000.label"
    raw = np.fromfile(labels_file, dtype=np.uint32)
    raw[:] = 40  # everything road
    raw.tofile(labels_file)
    os.utime(labels_file, ns=(1, 1))
    fresh = RangeImageDataset([seq], "su_dsk", KITTI, cache_dir=cache).sample(0)[1]
    road = dataset_config("semantickitti").classes.names.index("road")
    assert set(np.unique(fresh)) == {0, road}


def test_evaluate_with_an_oracle_predictor(sequence):
    """Per-point evaluation through the pipeline: the true label image scores near the paper's
    SU++ +SK upper bound (NLA recovers most points that lost their pixel)."""
    config = replace(KITTI, knni_variant="none")
    data = RangeImageDataset([sequence], "su_sk", config)
    images = [data.sample(i)[1] for i in range(1)]
    one = SemanticKittiSequence(sequence.path, "0")
    matrix = evaluate_sequences([one], "su_sk", config, lambda t: (images.pop(0), np.ones(t.shape[1:], np.float32)), 20)
    assert matrix.counts.sum() == int((dataset_config("semantickitti").classes.to_train(one[0].labels) > 0).sum())
    assert matrix.miou(present_only=True) > 0.95


def _config(kitti_sequence: Path, out_dir: Path, **run) -> dict:
    return {
        "model": {"arch": "fast_fmvnet"},
        "data": {
            "dataset": "semantickitti", "root": str(kitti_sequence.parent.parent),
            "train": [{"sequence": "00", "scans": "0-2"}], "setting": "su_sk_knni", "crop_width": 64, "repeat": 2,
        },
        "augment": {"polarmix": 0.5, "lasermix": 0.5, "polarmix_classes": ["car"]},
        "optim": {"epochs": 2, "batch_size": 2, "warmup_steps": 2},
        "run": {"out_dir": str(out_dir), "workers": 0, "log_every": 1, "checkpoint_every": 0, **run},
    }


def test_config_overrides_and_errors():
    data = apply_overrides({"optim": {"epochs": 50}}, ["optim.epochs=2", "data.crop_width=256", "run.amp=bf16"])
    assert data == {"optim": {"epochs": 2}, "data": {"crop_width": 256}, "run": {"amp": "bf16"}}
    with pytest.raises(ValueError, match="unknown keys in optim"):
        TrainConfig.from_dict({"data": {"dataset": "semantickitti", "root": "x", "train": ["00"], "setting": "su_sk"},
                               "optim": {"lr0": 1}})
    with pytest.raises(ValueError, match="data.setting is required"):
        TrainConfig.from_dict({"data": {"dataset": "x", "root": "x", "train": []}})


# The config of a checkpoint written by fmvnet 0.1.0 (/work/runs/fast_fmvnet_cpu_64x512): the
# keys its YAML gave, optim and run filled in, loss empty.
OLD_CHECKPOINT_CONFIG = {
    "model": {"arch": "fast_fmvnet", "stem": "fmvnet"},
    "data": {"dataset": "semantickitti", "root": "../shared/data/semantickitti", "width": 512,
             "train": [{"sequence": "00", "scans": "0-1", "repeat": 8}, {"simulated": {"seeds": "1000-1031", "scans": 1}}],
             "val": [{"sequence": "00", "scans": "2"}], "setting": "su_sk_knni", "crop_width": 256},
    "augment": {"scaling": [0.95, 1.05], "flip": 0.5, "rotation": False, "polarmix": 0.0, "lasermix": 0.0},
    "optim": {"lr": 0.002, "weight_decay": 0.0001, "epochs": 5, "batch_size": 2, "warmup_steps": 10, "min_lr_ratio": 0.01},
    "loss": {},
    "run": {"out_dir": "/work/runs/fast_fmvnet_cpu_64x512", "seed": 123, "amp": "auto", "threads": 2, "workers": 0,
            "log_every": 4, "checkpoint_every": 8, "eval_every": 2, "stop_after": None, "device": "auto", "channels_last": True},
}


def test_config_round_trips_through_checkpoints_and_yaml(tmp_path):
    for path in sorted((REPO / "config" / "train").glob("*.yaml")):
        config = TrainConfig.from_dict(yaml.safe_load(path.read_text()))
        assert TrainConfig.from_dict(config.to_dict()) == config, path.name
        assert TrainConfig.from_dict(yaml.safe_load(yaml.safe_dump(config.to_dict()))) == config, path.name
    # A checkpoint is read with weights_only=True: its config must be plain values.
    torch.save({"config": config.to_dict()}, tmp_path / "last.pt")
    assert TrainConfig.from_dict(torch.load(tmp_path / "last.pt", weights_only=True)["config"]) == config
    old = TrainConfig.from_dict(OLD_CHECKPOINT_CONFIG)
    assert old.data.train[1] == {"simulated": {"seeds": "1000-1031", "scans": 1}} and old.data.val[0]["scans"] == "2"
    assert old.data.repeat == 1 and old.data.sensor is None and old.model.init is None
    assert old.augment == AugmentConfig(scaling=(0.95, 1.05), rotation=False, polarmix=0.0, lasermix=0.0)
    assert (old.loss.wce, old.loss.boundary, old.loss.weight_power) == (1.0, 1.5, 0.5)  # Eq. (14)'s defaults
    assert (old.optim.epochs, old.run.threads, old.run.stop_after) == (5, 2, None)
    assert TrainConfig.from_dict(old.to_dict()) == old


def test_config_overrides_are_type_checked_and_errors_name_the_key(tmp_path):
    base = OLD_CHECKPOINT_CONFIG

    def parsed(*overrides: str) -> TrainConfig:
        return TrainConfig.from_dict(apply_overrides(base, list(overrides)))

    config = parsed("optim.lr=1e-3", "optim.epochs=2", "loss.wce=2", "data.sensor=hdl64e")
    assert config.optim.lr == 0.001 and config.optim.epochs == 2 and config.loss.wce == 2.0  # YAML reads 1e-3 as text
    assert config.data.sensor == "hdl64e" and config.augment is not None
    assert TrainConfig.from_dict({**base, "augment": None}).augment is None  # augment: null turns it off
    for override, message in [
        ("optim.epochs=two", "optim.epochs must be an integer, got 'two'"),
        ("run.channels_last=1", "run.channels_last must be true or false"),
        ("augment.scaling=[1, x]", "augment.scaling must be a list of 2"),
        ("data.train=[0]", r"data.train\[0\] must be a string or a mapping"),
        ("data.sensor=hdl64", "data.sensor: unknown sensor profile 'hdl64'"),
        ("data.setting=su_raw", "data.setting: unknown input setting 'su_raw'"),
        ("model.arch2=x", r"unknown keys in model: \['arch2'\] \(model.arch2\)"),
        ("loss.lovasz_weight=1", r"unknown keys in loss: .*; known: wce, lovasz, boundary, aux, weight_power"),
    ]:
        with pytest.raises(ValueError, match=message):
            parsed(override)
    with pytest.raises(ValueError, match="data.dataset, data.root, data.train, data.setting are required"):
        TrainConfig.from_dict({})
    # fmvnet train names the file as well.
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(base))
    with pytest.raises(ConfigError, match=f"{path}: training config: run.workers must be an integer"):
        load_config(path, ["run.workers=2.5"])


def _parameters(trainer: Trainer) -> list[torch.Tensor]:
    return [p.detach().clone() for p in trainer.model.parameters()]


@pytest.mark.slow
def test_resumed_run_equals_uninterrupted_run(kitti_sequence, tmp_path, capsys):
    torch.set_num_threads(2)
    def config(out: str, **run) -> TrainConfig:
        data = _config(kitti_sequence, tmp_path / out, **run)
        data["optim"]["epochs"] = 1
        data["augment"]["lasermix"] = 0.0  # PolarMix alone exercises the mixing draws; keeps CI time low
        data["data"]["val"] = [{"sequence": "00", "scans": "2"}]
        return TrainConfig.from_dict(data)

    whole = Trainer(config("whole"))
    assert whole.steps_per_epoch == 3
    whole.fit()
    assert whole.step == 3
    interrupted = Trainer(config("split", stop_after=2))
    result = interrupted.fit()
    assert result["stopped"] and interrupted.step == 2  # mid-way through the epoch
    resumed = Trainer(config("split"), resume="auto")
    assert resumed.step == 2 and resumed.epoch == 0
    resumed.fit()
    assert resumed.step == 3
    for a, b in zip(_parameters(whole), _parameters(resumed)):
        assert torch.equal(a, b)
    untimed = [[{k: v for k, v in row.items() if k != "seconds"} for row in run.history] for run in (whole, resumed)]
    assert untimed[0] == untimed[1]  # per-epoch losses and learning rates too
    csv_rows = (tmp_path / "split" / "metrics.csv").read_text().splitlines()
    assert len(csv_rows) == 2 and "loss_total" in csv_rows[0]
    # fmvnet eval on the checkpoint: per-point IoU of all 19 classes on a real labelled scan.
    args = argparse.Namespace(source=tmp_path / "split" / "checkpoints" / "last.pt", data=kitti_sequence,
                              scans="2", json=True, setting=None, providers=None, precision="auto",
                              simulated=None)
    capsys.readouterr()
    assert run_model(args) == 0
    scores = json.loads(capsys.readouterr().out)
    assert scores["scans"] == ["000002"] and scores["setting"] == "su_sk_knni" and len(scores["iou"]) == 19
    assert scores["points"] == int((dataset_config("semantickitti").classes.to_train(SemanticKittiSequence(kitti_sequence, "2")[0].labels) > 0).sum())
    # The checkpoint, scored by fmvnet eval, scores what the trainer's own validation gave.
    val = resumed.history[-1]
    assert set(val["val_iou"]) == set(scores["iou"]) and "unlabeled" not in scores["iou"]
    assert scores["miou"] == pytest.approx(val["val_miou"], abs=1e-9)


@pytest.mark.slow
def test_torchrun_two_cpu_ranks_end_with_identical_weights(kitti_sequence, tmp_path):
    config = _config(kitti_sequence, tmp_path / "ddp")
    config["optim"]["batch_size"] = 4  # 2 per rank
    config["optim"]["epochs"] = 1
    path = tmp_path / "ddp.yaml"
    path.write_text(yaml.safe_dump(config))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "fmvnet_ros.cli", "train", str(path)]
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    match = re.search(r"weights digest per rank: (\w+) (\w+)", done.stderr)
    assert match, done.stderr[-3000:]
    assert match.group(1) == match.group(2)
    assert "2 rank(s) on cpu, 1 steps/epoch" in done.stderr
    checkpoint = torch.load(tmp_path / "ddp" / "checkpoints" / "last.pt", weights_only=True)
    assert checkpoint["step"] == 1 and checkpoint["arch"] == "fast_fmvnet"


@pytest.mark.parametrize("path", sorted((REPO / "config" / "train").glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_training_configs_are_valid(path):
    config = TrainConfig.from_dict(yaml.safe_load(path.read_text()))
    names = dataset_config(config.data.dataset).classes.names
    augment = config.augment or AugmentConfig()
    assert set(augment.polarmix_classes) <= set(names)
    assert config.model.arch in model_names()
    assert config.optim.batch_size >= 2
