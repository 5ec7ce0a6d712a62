"""A training YAML (``config/train/*.yaml``) as typed, frozen sections holding their defaults.

Sections ``model``, ``data``, ``augment``, ``optim``, ``loss`` and ``run``: each key is a field
of its section's dataclass, so a misspelt key or a value of the wrong type is an error naming
``section.key`` when the file is read, not a failure deep inside the trainer. The defaults are
the paper's settings (Sec. VII): AdamW lr 0.002, weight decay 0.0001, batch 8, 50 epochs, seed
123, the weights of Eq. (14). :meth:`TrainConfig.to_dict` gives plain YAML/JSON values, every
key spelled out; checkpoints and ``<run.out_dir>/config.yaml`` store it and
:meth:`TrainConfig.from_dict` reads it back (an older checkpoint's dict, which lists only the
keys its file gave, too: the rest take their defaults).
"""

from __future__ import annotations

import json
import types
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from typing import Any, TypeVar, Union, get_args, get_origin, get_type_hints

from ..config import ConfigError, sensor_profile
from ..errors import DataError
from .augment import AugmentConfig
from .losses import LossWeights
from .setting import parse_setting

#: one entry of ``data.train`` / ``data.val``, as :func:`fmvnet_core.training.trainer.open_sequences` reads it
SequenceEntry = str | dict[str, Any]

Section = TypeVar("Section")


@dataclass(frozen=True)
class ModelConfig:
    """``model:``: which network (``fmvnet_core.models``) and where its weights start."""

    arch: str = "fast_fmvnet"
    stem: str = "fmvnet"
    drop_path_rate: float | None = None  # None: the architecture's own
    init: str | None = None  # a checkpoint whose weights start the run (fine-tuning), not a resume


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
            parse_setting(self.setting)
        except DataError as err:
            raise ConfigError(f"training config: data.setting: {err}") from err
        if self.sensor is not None:
            try:
                sensor_profile(self.sensor)
            except ConfigError as err:
                raise ConfigError(f"training config: data.sensor: {err}") from err


@dataclass(frozen=True)
class OptimConfig:
    """``optim:``: AdamW, with a linear warm-up then a cosine decay to ``min_lr_ratio * lr``."""

    lr: float = 0.002
    weight_decay: float = 0.0001
    epochs: int = 50
    batch_size: int = 8  # global, split evenly over the ranks
    warmup_steps: int = 500
    min_lr_ratio: float = 0.01


@dataclass(frozen=True)
class LossConfig(LossWeights):
    """``loss:``: the weights of Eq. (14) and the power of the WCE class weights (``losses.class_weights``)."""

    weight_power: float = 0.5


@dataclass(frozen=True)
class RunConfig:
    """``run:``: where and how the run goes (outputs, seed, device, precision, logging cadence)."""

    out_dir: str = "runs/train"
    seed: int = 123
    amp: str = "auto"  # auto, none, bf16 or fp16 (see Trainer._amp_dtype)
    threads: int | None = None  # torch CPU threads; None or 0: torch's choice
    workers: int = 2  # DataLoader worker processes
    log_every: int = 20  # steps between progress lines when stderr is not a terminal
    checkpoint_every: int | None = 500  # steps between mid-epoch checkpoints; None or 0: at epoch ends only
    eval_every: int | None = 1  # epochs between validations (and the last one); None or 0: never
    stop_after: int | None = None  # stop (and checkpoint) after this many steps, to --resume later
    device: str = "auto"  # auto (cuda when there is one), cpu or cuda
    channels_last: bool = True


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """A training YAML: sections model, data, augment, optim, loss, run (see config/train/)."""

    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig
    augment: AugmentConfig | None = field(default_factory=AugmentConfig)  # None (augment: null): no augmentation
    optim: OptimConfig = field(default_factory=OptimConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    run: RunConfig = field(default_factory=RunConfig)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """The config of YAML values: a file's, or :meth:`to_dict`'s as a checkpoint stores it."""
        sections = [f.name for f in fields(cls)]
        unknown = set(data) - set(sections)
        if unknown:
            raise ConfigError(f"training config: unknown sections {sorted(unknown)}; known: {', '.join(sections)}")
        augment = data.get("augment", {})
        return cls(
            model=_section(ModelConfig, "model", data.get("model")),
            data=_section(DataConfig, "data", data.get("data")),
            augment=None if augment is None else _section(AugmentConfig, "augment", augment),
            optim=_section(OptimConfig, "optim", data.get("optim")),
            loss=_section(LossConfig, "loss", data.get("loss")),
            run=_section(RunConfig, "run", data.get("run")),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain YAML/JSON values (lists for tuples), every key of every section spelled out."""
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """``section.key=value`` overrides (value parsed as YAML) applied to a config dict."""
    import yaml

    out = json.loads(json.dumps(data))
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
        node[last] = yaml.safe_load(text)
    return out


def _section(cls: type[Section], name: str, values: Any) -> Section:
    """One section from its YAML mapping (None: all defaults), each value checked against its field."""
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise ConfigError(f"training config: section {name} must be a mapping of keys, got {values!r}")
    section_fields = fields(cls)  # type: ignore[arg-type]  # every Section is a dataclass
    known = [f.name for f in section_fields]
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ConfigError(
            f"training config: unknown keys in {name}: {unknown} ({', '.join(f'{name}.{k}' for k in unknown)}); "
            f"known: {', '.join(known)}"
        )
    missing = [
        f"{name}.{f.name}" for f in section_fields
        if f.name not in values and f.default is MISSING and f.default_factory is MISSING
    ]
    if missing:
        raise ConfigError(f"training config: {', '.join(missing)} {'is' if len(missing) == 1 else 'are'} required")
    hints = get_type_hints(cls)
    return cls(**{key: _typed(value, hints[key], f"{name}.{key}") for key, value in values.items()})


def _typed(value: Any, hint: Any, where: str) -> Any:
    """``value`` as the type ``hint`` (a list for a tuple, an int for a float), or a ConfigError naming ``where``."""
    origin, args = get_origin(hint), get_args(hint)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for option in (a for a in args if a is not type(None)):
            try:
                return _typed(value, option, where)
            except ConfigError:
                continue
    elif hint is Any:
        return value
    elif hint is bool or hint is str:
        if isinstance(value, hint):
            return value
    elif hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):  # YAML 1.1 reads an exponent without a dot (1e-3) as text
            try:
                return float(value)
            except ValueError:
                pass
    elif origin is dict:
        if isinstance(value, dict):
            return dict(value)
    elif origin is tuple:
        if isinstance(value, (list, tuple)):
            if len(args) == 2 and args[1] is Ellipsis:
                return tuple(_typed(item, args[0], f"{where}[{i}]") for i, item in enumerate(value))
            if len(value) == len(args):
                return tuple(_typed(item, arg, f"{where}[{i}]") for i, (item, arg) in enumerate(zip(value, args)))
    else:
        raise TypeError(f"{where}: no rule for fields of type {hint}")
    raise ConfigError(f"training config: {where} must be {_describe(hint)}, got {value!r}")


def _describe(hint: Any) -> str:
    """What a value of type ``hint`` looks like in YAML, for error messages."""
    origin, args = get_origin(hint), get_args(hint)
    if origin in (Union, types.UnionType):
        return " or ".join(_describe(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list, each item {_describe(args[0])}"
        return f"a list of {len(args)} ({', '.join(_describe(a) for a in args)})"
    if origin is dict:
        return "a mapping"
    names = {type(None): "null", bool: "true or false", int: "an integer", float: "a number", str: "a string"}
    return names.get(hint, str(hint))


def _plain(value: Any) -> Any:
    """A section (or a value in one) as plain YAML/JSON values: mappings, lists and scalars."""
    if is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    return value
