"""A training YAML (``config/train/*.yaml``) as typed, frozen sections holding their defaults.

Sections ``model``, ``data``, ``augment``, ``optim``, ``loss`` and ``run``: each key is a field
of its section's dataclass, so a misspelt key, a value of the wrong type or out of its range (each
section's ``__post_init__``) is a :class:`~fmvnet_core.errors.ConfigError` naming ``section.key``
and what it must be when the file is read, not a failure deep inside the trainer. What only a run
can check (folders, checkpoints, the number of ranks) the trainer checks first, in the same words
(:func:`config_error`).

The defaults are the paper's settings (Sec. VII): AdamW lr 0.002, weight decay 0.0001, batch 8,
50 epochs, seed 123, the weights of Eq. (14). :meth:`TrainConfig.to_dict` gives plain YAML/JSON
values, every key spelled out; checkpoints and ``<run.out_dir>/config.yaml`` store it and
:meth:`TrainConfig.from_dict` reads it back (an older checkpoint's dict, which lists only the
keys its file gave, too: the rest take their defaults).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields, is_dataclass
from typing import Any, Literal

from ..config import dataset_config, sensor_profile
from ..config.loader import load
from ..errors import ConfigError, DataError
from ..models import ARCHITECTURES, STEMS
from .augment import AugmentConfig
from .losses import LossWeights
from .setting import parse_setting

#: one entry of ``data.train`` / ``data.val``, as :func:`fmvnet_core.training.sequences.open_sequences` reads it
SequenceEntry = str | dict[str, Any]
#: the keys of a mapping entry of ``data.train`` / ``data.val``, and of its ``simulated:``
ENTRY_KEYS = ("sequence", "split", "simulated", "scans", "repeat", "version")
SIMULATED_KEYS = ("seeds", "scans", "speed_mps", "yaw_rate")
#: ``run.amp`` and ``run.device`` values (see optimization.amp_dtype, distributed.init_distributed)
AmpMode = Literal["auto", "none", "bf16", "fp16"]
Device = Literal["auto", "cpu", "cuda"]

#: how every error about a key of a training config starts (``fmvnet train`` puts the file before it)
CONFIG_ERROR_PREFIX = "training config:"
#: what :func:`fmvnet_core.config.loader.load` puts before the ``section.key`` it names
LABEL = f"{CONFIG_ERROR_PREFIX} "


class TrainingConfigError(ConfigError):
    """A key of the training config being run is wrong, found where only the run can see it (a
    folder, a checkpoint): ``fmvnet train`` adds the config file as its ``source``."""


def config_error(key: str, problem: str) -> TrainingConfigError:
    """The error of a training config's ``key`` (``section.key``): ``training config: KEY PROBLEM``."""
    return TrainingConfigError(f"{CONFIG_ERROR_PREFIX} {key} {problem}")


def _check(ok: bool, key: str, what: str, value: Any) -> None:
    if not ok:
        raise config_error(key, f"must be {what}, got {value!r}")


def _at_least(value: Any, key: str, minimum: int, optional: bool = False) -> None:
    """``key``'s value is an integer >= ``minimum`` (or null where ``optional``)."""
    if optional and value is None:
        return
    what = f"an integer >= {minimum}" + (" or null" if optional else "")
    _check(isinstance(value, int) and not isinstance(value, bool) and value >= minimum, key, what, value)


def check_sequence_entry(dataset: str, entry: SequenceEntry, where: str) -> None:
    """A ``data.train`` / ``data.val`` entry (``where``: ``data.train[0]``) names what it may, as
    :func:`~fmvnet_core.training.sequences.open_sequences` reads it; folders are checked there."""
    nuscenes = "must be a split of nuScenes ({split: NAME}, optional version and scans)"
    if isinstance(entry, str):
        if dataset == "nuscenes":
            raise config_error(where, f"{nuscenes}, got {entry!r}")
        return
    unknown = sorted(set(entry) - set(ENTRY_KEYS))
    if unknown:
        raise config_error(where, f"has unknown keys {unknown}; known: {', '.join(ENTRY_KEYS)}")
    kinds = [key for key in ("sequence", "split", "simulated") if key in entry]
    if dataset == "nuscenes":
        if "sequence" in entry or "simulated" in entry:
            raise config_error(where, f"{nuscenes}, got {entry!r}")
    elif len(kinds) != 1:
        raise config_error(where, f"must name one of sequence, split or simulated, got {entry!r}")
    elif "version" in entry:
        raise config_error(f"{where}.version", f"names nuScenes tables, but data.dataset is {dataset}; remove it")
    _at_least(entry.get("repeat", 1), f"{where}.repeat", 1)
    if "split" in entry and dataset != "nuscenes":
        splits = dataset_config(dataset).splits
        if entry["split"] not in splits:
            raise config_error(f"{where}.split", f"{entry['split']!r} is not a split of {dataset}; "
                               f"its splits: {', '.join(splits)}")
    if "simulated" in entry:
        if dataset != "semantickitti":
            raise config_error(where, f"simulated scans carry SemanticKITTI labels, not {dataset}'s; "
                               "list simulated scans only with data.dataset semantickitti")
        sim = entry["simulated"]
        if not isinstance(sim, dict) or "seeds" not in sim:
            raise config_error(f"{where}.simulated", f"must be a mapping with seeds (e.g. {{seeds: 1000-1031}}), got {sim!r}")
        unknown = sorted(set(sim) - set(SIMULATED_KEYS))
        if unknown:
            raise config_error(f"{where}.simulated", f"has unknown keys {unknown}; known: {', '.join(SIMULATED_KEYS)}")
        _at_least(sim.get("scans", 1), f"{where}.simulated.scans", 1)
        for key in ("speed_mps", "yaw_rate"):
            value = sim.get(key, 0.0)
            _check(isinstance(value, (int, float)) and not isinstance(value, bool), f"{where}.simulated.{key}",
                   "a number", value)


@dataclass(frozen=True)
class ModelConfig:
    """``model:``: which network (``fmvnet_core.models``) and where its weights start."""

    arch: str = "fast_fmvnet"
    stem: str = "fmvnet"
    drop_path_rate: float | None = None  # None: the architecture's own
    init: str | None = None  # a checkpoint whose weights start the run (fine-tuning), not a resume

    def __post_init__(self) -> None:
        _check(self.arch in ARCHITECTURES, "model.arch", f"one of {', '.join(ARCHITECTURES)}", self.arch)
        _check(self.stem in STEMS, "model.stem", f"one of {', '.join(STEMS)}", self.stem)
        rate = self.drop_path_rate
        _check(rate is None or 0.0 <= rate < 1.0, "model.drop_path_rate", "a number in [0, 1) or null", rate)


@dataclass(frozen=True, kw_only=True)
class DataConfig:
    """``data:``: which scans, in which input setting, made into images of what size."""

    dataset: str  # config/datasets/<dataset>.yaml
    root: str
    train: tuple[SequenceEntry, ...]
    setting: str  # one of training.setting's: sp_dsk .. su_sk_knni
    val: tuple[SequenceEntry, ...] = ()
    width: int | None = None  # image width; None: the sensor's
    crop_width: int | None = None  # train on random windows of this many columns; None: the full width
    cache_dir: str | None = None  # .npz cache of the samples built without augmentation
    repeat: int = 1  # every scan listed this many times per epoch
    sensor: str | None = None  # a profile of config/sensors.yaml; None: the dataset's sensor

    def __post_init__(self) -> None:
        try:
            dataset = dataset_config(self.dataset)
        except ConfigError as err:
            raise ConfigError(f"{CONFIG_ERROR_PREFIX} data.dataset: {err}") from err
        try:
            parse_setting(self.setting)
        except DataError as err:
            raise ConfigError(f"{CONFIG_ERROR_PREFIX} data.setting: {err}") from err
        try:
            sensor = dataset.sensor if self.sensor is None else sensor_profile(self.sensor)
        except ConfigError as err:
            raise ConfigError(f"{CONFIG_ERROR_PREFIX} data.sensor: {err}") from err
        _at_least(self.width, "data.width", 1, optional=True)
        _at_least(self.crop_width, "data.crop_width", 1, optional=True)
        width = self.width or sensor.width
        if self.crop_width is not None and self.crop_width > width:
            raise config_error("data.crop_width", f"{self.crop_width} is wider than the images ({width} columns"
                               f"{'' if self.width else ' of sensor ' + sensor.name}); make it at most {width}")
        _at_least(self.repeat, "data.repeat", 1)
        if not self.train:
            raise config_error("data.train", "lists no sequences; list the scans to train on, e.g. [{sequence: '00'}]")
        for key, entries in (("data.train", self.train), ("data.val", self.val)):
            for position, entry in enumerate(entries):
                check_sequence_entry(self.dataset, entry, f"{key}[{position}]")


@dataclass(frozen=True)
class OptimConfig:
    """``optim:``: AdamW, with a linear warm-up then a cosine decay to ``min_lr_ratio * lr``."""

    lr: float = 0.002
    weight_decay: float = 0.0001
    epochs: int = 50
    batch_size: int = 8  # global, split evenly over the ranks
    warmup_steps: int = 500
    min_lr_ratio: float = 0.01

    def __post_init__(self) -> None:
        _check(self.lr > 0, "optim.lr", "a number > 0", self.lr)
        _check(self.weight_decay >= 0, "optim.weight_decay", "a number >= 0", self.weight_decay)
        _at_least(self.epochs, "optim.epochs", 1)
        # BatchNorm after the PPM's 1x1 pooling sees one value per channel with one sample.
        _check(isinstance(self.batch_size, int) and self.batch_size >= 2, "optim.batch_size",
               "an integer >= 2 (BatchNorm needs 2 samples per rank)", self.batch_size)
        _at_least(self.warmup_steps, "optim.warmup_steps", 0)
        _check(0.0 <= self.min_lr_ratio <= 1.0, "optim.min_lr_ratio", "a number in [0, 1]", self.min_lr_ratio)


@dataclass(frozen=True)
class LossConfig(LossWeights):
    """``loss:``: the weights of Eq. (14) and the power of the WCE class weights (``losses.class_weights``)."""

    weight_power: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            _check(getattr(self, f.name) >= 0, f"loss.{f.name}", "a number >= 0", getattr(self, f.name))


@dataclass(frozen=True)
class RunConfig:
    """``run:``: where and how the run goes (outputs, seed, device, precision, logging cadence)."""

    out_dir: str = "runs/train"
    seed: int = 123
    amp: AmpMode = "auto"  # see optimization.amp_dtype
    threads: int | None = None  # torch CPU threads; None or 0: torch's choice
    workers: int = 2  # DataLoader worker processes
    log_every: int = 20  # steps between progress lines when stderr is not a terminal
    checkpoint_every: int | None = 500  # steps between mid-epoch checkpoints; None or 0: at epoch ends only
    eval_every: int | None = 1  # epochs between validations (and the last one); None or 0: never
    stop_after: int | None = None  # stop (and checkpoint) after this many steps, to --resume later
    device: Device = "auto"  # auto: cuda when there is one
    channels_last: bool = True

    def __post_init__(self) -> None:
        _at_least(self.threads, "run.threads", 0, optional=True)
        _at_least(self.workers, "run.workers", 0)
        _at_least(self.log_every, "run.log_every", 1)
        _at_least(self.checkpoint_every, "run.checkpoint_every", 0, optional=True)
        _at_least(self.eval_every, "run.eval_every", 0, optional=True)
        _at_least(self.stop_after, "run.stop_after", 1, optional=True)


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """A training YAML: sections model, data, augment, optim, loss, run (see config/train/)."""

    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig
    augment: AugmentConfig | None = field(default_factory=AugmentConfig)  # None (augment: null): no augmentation
    optim: OptimConfig = field(default_factory=OptimConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    run: RunConfig = field(default_factory=RunConfig)

    def __post_init__(self) -> None:
        names = dataset_config(self.data.dataset).classes.names
        unknown = [c for c in (self.augment.polarmix_classes if self.augment is not None else ()) if c not in names]
        if unknown:
            raise config_error("augment.polarmix_classes", f"{unknown} are not classes of {self.data.dataset}; "
                               f"its classes: {', '.join(names)}")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """The config of YAML values: a file's, or :meth:`to_dict`'s as a checkpoint stores it."""
        sections = [f.name for f in fields(cls)]
        unknown = set(data) - set(sections)
        if unknown:
            raise ConfigError(f"{CONFIG_ERROR_PREFIX} unknown sections {sorted(unknown)}; known: {', '.join(sections)}")
        augment = data.get("augment", {})
        return cls(
            model=load(ModelConfig, data.get("model"), "model", LABEL),
            data=load(DataConfig, data.get("data"), "data", LABEL),
            augment=None if augment is None else load(AugmentConfig, augment, "augment", LABEL),
            optim=load(OptimConfig, data.get("optim"), "optim", LABEL),
            loss=load(LossConfig, data.get("loss"), "loss", LABEL),
            run=load(RunConfig, data.get("run"), "run", LABEL),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain YAML/JSON values (lists for tuples), every key of every section spelled out."""
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """``section.key=value`` overrides (value parsed as YAML) applied to a config dict."""
    import yaml

    out: dict[str, Any] = json.loads(json.dumps(data))
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or "." not in key:
            raise ConfigError(f"override {item!r}: expected section.key=value")
        *path, last = key.split(".")
        node = out
        for part in path:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {item!r}: {part} is not a section")
        try:
            node[last] = yaml.safe_load(text)
        except yaml.YAMLError as err:
            raise ConfigError(f"override {item!r}: the value is not YAML: {err}") from err
    return out


def _plain(value: Any) -> Any:
    """A section (or a value in one) as plain YAML/JSON values: mappings, lists and scalars."""
    if is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    return value
