"""Every mistake in a training config is one line from ``fmvnet train`` (issue 19 item 3):
``fmvnet train: error: ...`` on stderr, exit status 1, no traceback; the line names the file and
``section.key`` (or the ``--resume`` file) and says what would be right. Each fails before a
training step: when the config is read where it can be, else when the run opens its data,
checkpoints and ranks."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml

from fmvnet_core.projection.pipeline import PipelineConfig
from fmvnet_core.training import trainer
from fmvnet_core.training.checkpoints import RESUME_KEYS
from fmvnet_core.training.distributed import DistContext
from fmvnet_ros.cli import main as fmvnet

REPO = Path(__file__).resolve().parent.parent
KNOWN_ARCHS = ("fmvnet, fmvnet_bn, fast_fmvnet, cpu_fmvnet_u32, cpu_fmvnet_u40, cpu_fmvnet_p24, cpu_fmvnet_p32, "
               "cpu_fmvnet_r16, cpu_fmvnet_r20, cpu_fmvnet_r24")
KITTI_CLASSES = (
    "unlabeled, car, bicycle, motorcycle, truck, other-vehicle, person, bicyclist, motorcyclist, road, parking, "
    "sidewalk, other-ground, building, fence, vegetation, trunk, terrain, pole, traffic-sign"
)


def _write_config(tmp_path: Path, root: Path | str) -> Path:
    """A small training config (64x512 SU++ +SK +KNNI, two scans of sequence 00, batch 2)."""
    path = tmp_path / "train.yaml"
    path.write_text(yaml.safe_dump({
        "model": {"arch": "fast_fmvnet", "stem": "fmvnet"},
        "data": {"dataset": "semantickitti", "root": str(root), "width": 512,
                 "train": [{"sequence": "00", "scans": "0-1"}], "setting": "su_sk_knni", "crop_width": 256},
        "augment": {"polarmix": 0.0, "lasermix": 0.0, "rotation": False},
        "optim": {"epochs": 1, "batch_size": 2, "warmup_steps": 1},
        "run": {"out_dir": str(tmp_path / "run"), "workers": 0, "threads": 1, "eval_every": 0, "checkpoint_every": 0},
    }))
    return path


def _one_line(capsys, argv: list[str]) -> str:
    """What ``fmvnet train ARGV`` printed on stderr: exactly one ``fmvnet train: error:`` line, after exit 1."""
    assert fmvnet(["train", *argv]) == 1
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err + captured.out
    assert captured.err.startswith("fmvnet train: error: ") and captured.err.count("\n") == 1, captured.err
    return captured.err.removeprefix("fmvnet train: error: ").removesuffix("\n")


# -- mistakes found when the config is read -------------------------------------------------
READ_MISTAKES = [
    ("run.amp=maybe", "run.amp must be one of auto, none, bf16, fp16, got 'maybe'"),
    ("run.device=gpu", "run.device must be one of auto, cpu, cuda, got 'gpu'"),
    ("run.log_every=0", "run.log_every must be an integer >= 1, got 0"),
    ("run.workers=-1", "run.workers must be an integer >= 0, got -1"),
    ("run.stop_after=0", "run.stop_after must be an integer >= 1 or null, got 0"),
    ("optim.batch_size=1", "optim.batch_size must be an integer >= 2 (BatchNorm needs 2 samples per rank), got 1"),
    ("optim.epochs=0", "optim.epochs must be an integer >= 1, got 0"),
    ("optim.lr=0", "optim.lr must be a number > 0, got 0.0"),
    ("optim.min_lr_ratio=2", "optim.min_lr_ratio must be a number in [0, 1], got 2.0"),
    ("model.arch=fastfmvnet", f"model.arch must be one of {KNOWN_ARCHS}, got 'fastfmvnet'"),
    ("model.stem=resnet", "model.stem must be one of fmvnet, pointnet, cenet, mm_a, mm_b, mm_c, got 'resnet'"),
    ("model.drop_path_rate=1.5", "model.drop_path_rate must be a number in [0, 1) or null, got 1.5"),
    ("data.dataset=kitti", "data.dataset: unknown dataset 'kitti'; known: nuscenes, semantickitti, semanticposs"),
    ("data.train=[]", "data.train lists no sequences; list the scans to train on, e.g. [{sequence: '00'}]"),
    ("data.width=0", "data.width must be an integer >= 1 or null, got 0"),
    ("data.crop_width=1024", "data.crop_width 1024 is wider than the images (512 columns); make it at most 512"),
    ("data.repeat=0", "data.repeat must be an integer >= 1, got 0"),
    ("data.train=[{sequence: '00', scan: '0-1'}]",
     "data.train[0] has unknown keys ['scan']; known: sequence, split, simulated, scans, repeat, version"),
    ("data.train=[{sequence: '00', split: train}]",
     "data.train[0] must name one of sequence, split or simulated, got {'sequence': '00', 'split': 'train'}"),
    ("data.train=[{split: training}]", "data.train[0].split 'training' is not a split of semantickitti; its splits: train, val, test"),
    ("data.train=[{sequence: '00', repeat: 0}]", "data.train[0].repeat must be an integer >= 1, got 0"),
    ("data.val=[{simulated: {seed: 1000}}]",
     "data.val[0].simulated must be a mapping with seeds (e.g. {seeds: 1000-1031}), got {'seed': 1000}"),
    ("data.train=[{simulated: {seeds: 1000-1001, scans: 0}}]", "data.train[0].simulated.scans must be an integer >= 1, got 0"),
    ("augment.flip=2", "augment.flip must be a probability in [0, 1], got 2.0"),
    ("augment.scaling=[1.1, 0.9]", "augment.scaling must be [low, high] with 0 < low <= high, got [1.1, 0.9]"),
    ("augment.polarmix_classes=[carr]",
     f"augment.polarmix_classes ['carr'] are not classes of semantickitti; its classes: {KITTI_CLASSES}"),
    ("loss.wce=-1", "loss.wce must be a number >= 0, got -1.0"),
]


@pytest.mark.parametrize("override, message", READ_MISTAKES, ids=[m[0] for m in READ_MISTAKES])
def test_a_mistake_in_a_key_is_one_line_naming_it(override, message, tmp_path, capsys):
    config = _write_config(tmp_path, tmp_path / "data")  # never opened: the config is refused when read
    assert _one_line(capsys, [str(config), override]) == f"{config}: training config: {message}"
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("override, message", [READ_MISTAKES[0], READ_MISTAKES[5]], ids=["run.amp", "optim.batch_size"])
def test_the_issues_examples_on_the_shipped_config(override, message, tmp_path, capsys):
    config = REPO / "config" / "train" / "semantickitti_fast_fmvnet_cpu_64x512.yaml"
    assert _one_line(capsys, [str(config), f"run.out_dir={tmp_path}", override]) == f"{config}: training config: {message}"


def test_a_missing_config_file_or_an_override_that_is_not_yaml(tmp_path, capsys):
    assert _one_line(capsys, [str(tmp_path / "nope.yaml")]) == f"{tmp_path / 'nope.yaml'}: no such config file"
    config = _write_config(tmp_path, tmp_path / "data")
    assert _one_line(capsys, [str(config), "optim.epochs=[1"]).startswith(
        f"{config}: override 'optim.epochs=[1': the value is not YAML: while parsing a flow sequence")


# -- mistakes found when the run opens its data, checkpoints and ranks ----------------------
def test_missing_data_root_and_sequence_folders_are_named(kitti_sequence, tmp_path, capsys):
    absent = tmp_path / "nowhere"
    config = _write_config(tmp_path, absent)
    assert _one_line(capsys, [str(config)]) == (
        f"{config}: training config: data.root {absent} is not a folder; set data.root to the dataset's folder")
    assert _one_line(capsys, [str(config), "data.root=no/such/root"]) == (
        f"{config}: training config: data.root no/such/root (from {Path.cwd()}) is not a folder; "
        "set data.root to the dataset's folder")
    root = kitti_sequence.parent.parent
    config = _write_config(tmp_path, root)
    assert _one_line(capsys, [str(config), "data.train=[{sequence: '09'}]"]) == (
        f"{config}: training config: data.train[0] names sequence '09', but there is no folder "
        f"{root / 'sequences' / '09'}; sequences there: {', '.join(sorted(p.name for p in (root / 'sequences').iterdir()))}")
    assert _one_line(capsys, [str(config), "data.val=[{sequence: '00', scans: 0-x}]"]) == (
        f"{config}: training config: data.val[0].scans '0-x': expected A-B with integer scan numbers")


def test_fewer_scans_than_a_batch(kitti_sequence, tmp_path, capsys):
    config = _write_config(tmp_path, kitti_sequence.parent.parent)
    assert _one_line(capsys, [str(config), "optim.batch_size=4"]) == (
        f"{config}: training config: data.train gives 2 training scans, fewer than one batch of 4 "
        "(optim.batch_size); lower optim.batch_size or list more scans")


def test_unlabelled_training_scans(kitti_sequence, tmp_path, capsys):
    config = _write_config(tmp_path, kitti_sequence.parent.parent)
    assert _one_line(capsys, [str(config), "data.train=[{sequence: '00', scans: 3-4}]"]) == (
        f"semantickitti scan 000003 of {kitti_sequence}: no labels to train on; list only labelled scans (data.train)")


@pytest.mark.parametrize("world, batch, message", [
    (3, 4, "optim.batch_size 4 does not split evenly over the 3 ranks; make it a multiple of 3"),
    (4, 4, "optim.batch_size 4 leaves 1 sample per rank over 4 ranks, and BatchNorm needs 2; make it at least 8"),
])
def test_a_batch_the_ranks_cannot_share(world, batch, message, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(trainer, "init_distributed", lambda device: DistContext(0, world, torch.device("cpu")))
    config = _write_config(tmp_path, tmp_path / "data")
    assert _one_line(capsys, [str(config), f"optim.batch_size={batch}"]) == f"{config}: training config: {message}"


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a CUDA GPU")
def test_cuda_asked_for_without_a_gpu(tmp_path, capsys):
    config = _write_config(tmp_path, tmp_path / "data")
    assert _one_line(capsys, [str(config), "run.device=cuda"]) == (
        f"{config}: training config: run.device is cuda, but torch sees no CUDA GPU; set run.device to auto or cpu")


def test_a_resume_checkpoint_that_does_not_exist_or_is_not_one(tmp_path, capsys):
    config = _write_config(tmp_path, tmp_path / "data")
    absent = tmp_path / "old" / "last.pt"
    assert _one_line(capsys, [str(config), "--resume", str(absent)]) == (
        f"--resume {absent}: no such checkpoint file; give the last.pt of the run to continue, "
        f"or --resume alone for {tmp_path / 'run' / 'checkpoints' / 'last.pt'} (run.out_dir)")
    not_torch = tmp_path / "notes.pt"
    not_torch.write_text("not a checkpoint")
    config = _write_config(tmp_path, tmp_path / "data")
    line = _one_line(capsys, [str(config), "--resume", str(not_torch)])
    assert line.startswith(f"--resume {not_torch}: not a checkpoint torch can read (")
    assert line.endswith("); give the last.pt of a training run")


def _checkpoint(path: Path, **fields) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {key: {} for key in RESUME_KEYS}
    state.update({"arch": "fast_fmvnet", "stem": "fmvnet", "num_classes": 20, "dataset": "semantickitti",
                  "pipeline": PipelineConfig.from_dataset("semantickitti", width=512).to_dict()})
    torch.save({**state, **fields}, path)
    return path


def test_a_resume_checkpoint_of_another_model_or_image(kitti_sequence, tmp_path, capsys):
    config = _write_config(tmp_path, kitti_sequence.parent.parent)
    other = _checkpoint(tmp_path / "other" / "last.pt", arch="fmvnet")
    fix = "resume with the config the run was started with, or choose a new run.out_dir to start afresh"
    assert _one_line(capsys, [str(config), "--resume", str(other)]) == (
        f"--resume {other}: a checkpoint of fmvnet on semantickitti, but the config trains fast_fmvnet on "
        f"semantickitti (model.arch, data.dataset); {fix}")
    wider = _checkpoint(tmp_path / "wider" / "last.pt",
                        pipeline=PipelineConfig.from_dataset("semantickitti", width=1024).to_dict())
    assert _one_line(capsys, [str(config), "--resume", str(wider)]) == (
        f"--resume {wider}: the checkpoint's range images differ from the config's (width 1024 vs 512); {fix}")
    partial = tmp_path / "weights.pt"
    torch.save({"model": {}}, partial)
    assert _one_line(capsys, [str(config), "--resume", str(partial)]) == (
        f"--resume {partial}: not a training checkpoint of fmvnet (no {', '.join(RESUME_KEYS[1:])}); "
        "give the last.pt of a training run")


def test_a_model_init_checkpoint_missing_or_of_another_model(kitti_sequence, tmp_path, capsys):
    config = _write_config(tmp_path, kitti_sequence.parent.parent)
    absent = tmp_path / "stage1" / "last.pt"
    assert _one_line(capsys, [str(config), f"model.init={absent}"]) == (
        f"{config}: training config: model.init {absent}: no such checkpoint file; give the last.pt of an earlier "
        "run to start from its weights, or leave model.init unset")
    fix = "give a checkpoint of that model.arch, model.stem and dataset, or leave model.init unset"
    for fields, holds in [({"arch": "fmvnet"}, "fmvnet (stem fmvnet) of 20 classes"),
                          ({"num_classes": 17}, "fast_fmvnet (stem fmvnet) of 17 classes"),
                          ({"stem": "cenet"}, "fast_fmvnet (stem cenet) of 20 classes")]:
        init = _checkpoint(tmp_path / "init.pt", **fields)
        assert _one_line(capsys, [str(config), f"model.init={init}"]) == (
            f"{config}: training config: model.init {init} holds a {holds}, but the config trains a fast_fmvnet "
            f"(stem fmvnet) of 20 classes (semantickitti); {fix}")
