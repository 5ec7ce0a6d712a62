"""Typed views of the files in ``config/``: class maps, normalisation and sensor profiles.

Every fact about a dataset or a sensor lives once, in a YAML file under ``config/``; this
module only reads and validates those files.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache, cached_property
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import yaml

from .errors import ConfigError
from .settings import load, require, require_choice

CONFIG_ENV = "FMVNET_CONFIG_DIR"
T = TypeVar("T")


def share_candidates(relative: str | Path) -> list[Path]:
    """Where a file the package ships (``config/...``, ``models/...``) may be, in the order to look:
    the source tree, then ``share/fmvnet_ros/`` of the install (``pip install`` under
    ``sys.prefix``, ``colcon build`` under each ``$AMENT_PREFIX_PATH`` prefix)."""
    prefixes = [sys.prefix] + [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [Path(__file__).resolve().parent.parent / relative] + [
        Path(prefix) / "share" / "fmvnet_ros" / relative for prefix in prefixes
    ]


def config_dir() -> Path:
    """Where the ``config/`` folder is: ``$FMVNET_CONFIG_DIR``, else the first of
    :func:`share_candidates` that holds one (a source checkout and an editable install find it
    beside the packages)."""
    candidates = [Path(os.environ[CONFIG_ENV])] if os.environ.get(CONFIG_ENV) else []
    candidates += share_candidates("config")
    for candidate in candidates:
        if (candidate / "sensors.yaml").is_file():
            return candidate
    raise ConfigError(
        "cannot find fmvnet's config/ folder (looked in: "
        + ", ".join(str(c) for c in candidates)
        + f"); set {CONFIG_ENV}"
    )


def load_yaml(path: Path) -> dict[str, Any]:
    """The mapping a YAML configuration file holds, or a :class:`ConfigError` naming the file
    (missing, not YAML, not a mapping at the top level): the reader of config/ and training YAMLs."""
    try:
        with path.open() as f:
            data = yaml.safe_load(f)
    except FileNotFoundError as err:
        raise ConfigError("no such config file", str(path)) from err
    except yaml.YAMLError as err:
        raise ConfigError(f"not valid YAML: {err}", str(path)) from err
    if not isinstance(data, dict):
        raise ConfigError("expected a mapping at the top level", str(path))
    return data


@dataclass(frozen=True)
class SweepConvention:
    """When each azimuth of a sweep is fired, relative to the pose the scan is expressed in.

    ``clockwise``: the atan2 azimuth decreases with time (Velodyne spin direction).
    ``start_azimuth_deg``: atan2 azimuth of the first firing of the sweep.
    ``reference_fraction``: fraction of the sweep at which the deskewed frame is the sensor frame.
    """

    clockwise: bool
    start_azimuth_deg: float
    reference_fraction: float


#: How a driver numbers rings (config/drivers.yaml ``ring_numbering``).
RING_NUMBERINGS = ("top_first", "bottom_first", "laser_id")
#: The intensity types drivers publish (config/drivers.yaml ``intensity_dtype``).
INTENSITY_DTYPES = ("uint8", "uint16", "float32")
#: What drivers do with a ray that returned nothing (config/drivers.yaml ``missing_returns``).
MISSING_RETURNS = ("nan", "dropped", "zeros")


@dataclass(frozen=True)
class SensorProfile:
    """Range-image geometry of one LiDAR model, its beams and the drivers that publish it."""

    name: str
    num_rings: int
    width: int
    fov_up_deg: float
    fov_down_deg: float
    max_ring_points: int
    scan_period_s: float
    #: beam elevations as blocks of evenly spaced values (first, last, count), highest first
    beam_blocks_deg: tuple[tuple[float, float, int], ...] | None = None
    #: one elevation per laser, in laser-id order (the sensor's calibration table)
    laser_elevations_deg: tuple[float, ...] | None = None
    #: names in config/drivers.yaml, the vendor's driver first
    drivers: tuple[str, ...] = ()

    def __post_init__(self) -> None:  # the types are the loader's (settings.load)
        for key in ("num_rings", "width", "max_ring_points"):
            require(getattr(self, key) >= 1, f"{self.name}.{key}", "an integer >= 1", getattr(self, key))
        require(self.scan_period_s > 0, f"{self.name}.scan_period_s", "positive", self.scan_period_s)
        require(self.fov_up_deg > self.fov_down_deg, f"{self.name}.fov_up_deg",
                f"above fov_down_deg {self.fov_down_deg}", self.fov_up_deg)

    def beam_elevations_deg(self) -> np.ndarray:
        """(beams,) beam elevations, highest first: the laser table sorted, else the blocks,
        else ``num_rings`` beams evenly spread over the vertical FOV."""
        if self.laser_elevations_deg is not None:
            return np.sort(np.asarray(self.laser_elevations_deg, dtype=np.float64))[::-1]
        if self.beam_blocks_deg is not None:
            return np.concatenate([np.linspace(first, last, int(count)) for first, last, count in self.beam_blocks_deg])
        return np.linspace(self.fov_up_deg, self.fov_down_deg, self.num_rings)

    def laser_rows(self) -> np.ndarray:
        """(beams,) int64 beam row (0 = highest) of each laser id; without a laser table the
        lasers are numbered from the top, so laser id = row."""
        if self.laser_elevations_deg is None:
            return np.arange(len(self.beam_elevations_deg()))
        rows = np.empty(len(self.laser_elevations_deg), dtype=np.int64)
        rows[np.argsort(-np.asarray(self.laser_elevations_deg), kind="stable")] = np.arange(rows.size)
        return rows


@dataclass(frozen=True)
class DriverFacts:
    """How one ROS 2 driver lays out the clouds it publishes (config/drivers.yaml)."""

    name: str
    package: str
    layout: str
    ring_field: str
    ring_numbering: str
    intensity_dtype: str
    intensity_max: float
    organized: bool
    missing_returns: str

    def __post_init__(self) -> None:  # the types are the loader's (settings.load)
        for key in ("package", "layout", "ring_field"):
            require(bool(getattr(self, key)), f"{self.name}.{key}", "a non-empty string", getattr(self, key))
        for key, choices in (("ring_numbering", RING_NUMBERINGS), ("intensity_dtype", INTENSITY_DTYPES),
                             ("missing_returns", MISSING_RETURNS)):
            require_choice(getattr(self, key), choices, f"{self.name}.{key}")
        require(self.intensity_max > 0, f"{self.name}.intensity_max", "a positive number", self.intensity_max)


@dataclass(frozen=True)
class Normalization:
    """Per-channel means and stds of (range, x, y, z, intensity); the mask is not normalised.

    ``limits`` are the (low, high) values of each channel the model can have been trained on
    (:func:`input_limits`); the network input is clamped to them before normalising, since a
    value far outside (an intensity of FLT_MAX, a point at 1e20 m) drives the network to
    arbitrary labels or NaN. None: not known, nothing is clamped.
    """

    means: tuple[float, float, float, float, float]
    stds: tuple[float, float, float, float, float]
    limits: tuple[tuple[float, float], ...] | None = None

    def __post_init__(self) -> None:
        if len(self.means) != 5 or len(self.stds) != 5:
            raise ConfigError(f"normalization needs 5 means and 5 stds, got {len(self.means)} and {len(self.stds)}")
        if min(self.stds) <= 0:
            raise ConfigError(f"normalization stds must be positive, got {list(self.stds)}")
        if self.limits is not None and (
            len(self.limits) != 5 or any(len(pair) != 2 or not pair[0] < pair[1] for pair in self.limits)
        ):
            raise ConfigError(f"normalization limits need 5 (low, high) pairs with low < high, got {self.limits}")


def input_limits(max_range_m: float, intensity_range: tuple[float, float]) -> tuple[tuple[float, float], ...]:
    """(low, high) of (range, x, y, z, intensity) for returns within ``max_range_m``."""
    reach = (-float(max_range_m), float(max_range_m))
    return ((0.0, float(max_range_m)), reach, reach, reach, (float(intensity_range[0]), float(intensity_range[1])))


@dataclass(frozen=True)
class ClassMap:
    """Train ids of one dataset: names, RGB colours, raw id <-> train id. Train id 0 is ignored."""

    names: tuple[str, ...]
    colors: np.ndarray  # (num_classes, 3) uint8, RGB
    learning_map: dict[int, int]  # raw id -> train id
    raw_ids: tuple[int, ...]  # train id -> raw id

    @property
    def num_classes(self) -> int:
        return len(self.names)

    @cached_property
    def _raw_to_train_lut(self) -> np.ndarray:
        lut = np.zeros(max(self.learning_map) + 1, dtype=np.uint16)
        for raw, train in self.learning_map.items():
            lut[raw] = train
        return lut

    def to_train(self, raw_labels: np.ndarray) -> np.ndarray:
        """Raw semantic ids (instance bits already removed or not) -> train ids (uint16)."""
        semantic = np.asarray(raw_labels).astype(np.uint32) & 0xFFFF
        lut = self._raw_to_train_lut
        out = np.zeros(semantic.shape, dtype=np.uint16)
        known = semantic < lut.size
        out[known] = lut[semantic[known]]
        return out

    def to_raw(self, train_ids: np.ndarray) -> np.ndarray:
        """Train ids -> raw ids (uint32), for writing SemanticKITTI-style label files."""
        raw: np.ndarray = np.asarray(self.raw_ids, dtype=np.uint32)[np.asarray(train_ids)]
        return raw


@dataclass(frozen=True)
class DatasetConfig:
    """Everything ``config/datasets/<name>.yaml`` says about one dataset."""

    name: str
    sensor: SensorProfile
    classes: ClassMap
    normalization: Normalization
    intensity_range: tuple[float, float]
    max_range_m: float  # farthest return the training scans can hold
    splits: dict[str, tuple[str, ...]]
    #: when the scans' azimuths were fired, where the dataset documents or shows it (``sweep:``)
    sweep: SweepConvention | None = None


def _entry(path: Path, make: Callable[[], T]) -> T:
    """``make()``, one entry of a config file, its errors naming the file."""
    try:
        return make()
    except ConfigError as err:
        raise err.located(path) from err


def _named(entries: dict[str, T], kind: str, name: str) -> T:
    if name not in entries:
        raise ConfigError(f"unknown {kind} {name!r}; known: {', '.join(sorted(entries))}")
    return entries[name]


@dataclass(frozen=True)
class ModelFamily:
    """``family:`` of config/models.yaml: the shipped models ``model_path: auto`` chooses from."""

    candidates: tuple[str, ...]  # model files relative to the project, most accurate first
    free_share: float  # of the sensor's period the chosen model must leave free
    rounds: int  # timed rounds per candidate

    def __post_init__(self) -> None:
        require(len(self.candidates) >= 1, "family.candidates", "a list of at least one model file", self.candidates)
        require(0.0 <= self.free_share < 1.0, "family.free_share", "a number in [0, 1)", self.free_share)
        require(self.rounds >= 1, "family.rounds", "an integer >= 1", self.rounds)


@cache
def model_family() -> ModelFamily:
    """The shipped model family, from config/models.yaml."""
    path = config_dir() / "models.yaml"
    return _entry(path, lambda: load(ModelFamily, load_yaml(path).get("family"), "family"))


@cache
def driver_facts() -> dict[str, DriverFacts]:
    """Every driver in config/drivers.yaml, by name."""
    path = config_dir() / "drivers.yaml"
    drivers = {}
    for name, fields in load_yaml(path).items():
        if not isinstance(fields, dict):
            raise ConfigError(f"driver {name!r}: expected a mapping of its facts, got {fields!r}", str(path))
        drivers[name] = _entry(path, lambda: load(DriverFacts, {"name": name, **fields}, name))
    return drivers


def driver(name: str) -> DriverFacts:
    return _named(driver_facts(), "driver", name)


def _sensor_profile(name: str, fields: dict[str, Any]) -> SensorProfile:
    """One profile from its mapping, the beam table and drivers checked against the rest."""
    profile = load(SensorProfile, {"name": name, **fields}, name)
    if profile.laser_elevations_deg is not None and profile.beam_blocks_deg is not None:
        raise ConfigError(f"{name}: give laser_elevations_deg or beam_blocks_deg, not both")
    beams = len(profile.beam_elevations_deg())
    if beams != profile.num_rings:
        key = "laser_elevations_deg" if profile.laser_elevations_deg is not None else "beam_blocks_deg"
        raise ConfigError(f"{name}.{key} gives {beams} beams but num_rings is {profile.num_rings}")
    known = driver_facts()
    unknown = [d for d in profile.drivers if d not in known]
    if unknown:
        raise ConfigError(f"{name}.drivers {unknown} are not in config/drivers.yaml (known: {', '.join(sorted(known))})")
    return profile


@cache
def sensor_profiles() -> dict[str, SensorProfile]:
    """Every profile in config/sensors.yaml by name, aliases included (they map to the profile
    they name); keys starting with ``_`` hold shared values, not profiles."""
    path = config_dir() / "sensors.yaml"
    data = load_yaml(path)
    profiles: dict[str, SensorProfile] = {}
    aliases = {}
    for name, fields in data.items():
        if name.startswith("_"):
            continue
        if isinstance(fields, str):
            aliases[name] = fields
            continue
        if not isinstance(fields, dict):
            raise ConfigError(f"sensor {name!r}: expected a mapping or the name of another sensor, got {fields!r}",
                              str(path))
        profiles[name] = _entry(path, lambda: _sensor_profile(name, fields))
    for alias, target in aliases.items():
        if target not in profiles:
            raise ConfigError(f"sensor {alias!r} is an alias of {target!r}, which is not a profile", str(path))
        profiles[alias] = profiles[target]
    return profiles


def sensor_profile(name: str) -> SensorProfile:
    return _named(sensor_profiles(), "sensor profile", name)


def dataset_names() -> list[str]:
    return sorted(p.stem for p in (config_dir() / "datasets").glob("*.yaml"))


@dataclass(frozen=True)
class _ClassEntry:
    """One entry of a dataset file's ``classes:`` list (train id = its place in the list)."""

    name: str
    raw_id: int
    color: tuple[int, int, int]  # RGB


@dataclass(frozen=True)
class _NormalizationEntry:
    means: tuple[float, float, float, float, float]
    stds: tuple[float, float, float, float, float]


@dataclass(frozen=True)
class _DatasetFile:
    """``config/datasets/<name>.yaml`` as it is written, typed by the settings loader."""

    name: str
    sensor: str
    intensity_range: tuple[float, float]
    max_range_m: float
    splits: dict[str, tuple[str, ...]]
    classes: tuple[_ClassEntry, ...]
    learning_map: dict[int, int]  # raw id -> train id
    normalization: _NormalizationEntry
    sweep: SweepConvention | None = None


@cache
def dataset_config(name: str) -> DatasetConfig:
    path = config_dir() / "datasets" / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown dataset {name!r}; known: {', '.join(dataset_names())}")
    file = _entry(path, lambda: load(_DatasetFile, load_yaml(path), name))
    class_map = ClassMap(
        names=tuple(c.name for c in file.classes),
        colors=np.array([c.color for c in file.classes], dtype=np.uint8),
        learning_map=dict(file.learning_map),
        raw_ids=tuple(c.raw_id for c in file.classes),
    )
    if max(file.learning_map.values()) >= class_map.num_classes:
        raise ConfigError(f"{name}.learning_map names a train id beyond the class list", str(path))
    limits = input_limits(file.max_range_m, file.intensity_range)
    return DatasetConfig(
        name=file.name,
        sensor=_entry(path, lambda: sensor_profile(file.sensor)),
        classes=class_map,
        normalization=_entry(path, lambda: Normalization(file.normalization.means, file.normalization.stds, limits)),
        intensity_range=file.intensity_range,
        max_range_m=file.max_range_m,
        splits=dict(file.splits),
        sweep=file.sweep,
    )
