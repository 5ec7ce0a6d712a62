"""Typed views of the files in ``config/``: class maps, normalisation and sensor profiles.

Every fact about a dataset or a sensor lives once, in a YAML file under ``config/``; this
module only reads and validates those files.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Callable, TypeVar

import numpy as np
import yaml

from .errors import FmvnetError

CONFIG_ENV = "FMVNET_CONFIG_DIR"
T = TypeVar("T")


class ConfigError(FmvnetError, ValueError):
    """A configuration file is missing or says something impossible."""


def config_dir() -> Path:
    """Where the ``config/`` folder is: ``$FMVNET_CONFIG_DIR``, the source tree, or the install.

    A source checkout and an editable install find it beside the packages; ``pip install``
    and ``colcon build`` both put it under ``<prefix>/share/fmvnet_ros/config``.
    """
    candidates = []
    if os.environ.get(CONFIG_ENV):
        candidates.append(Path(os.environ[CONFIG_ENV]))
    candidates.append(Path(__file__).resolve().parent.parent / "config")
    candidates.append(Path(sys.prefix) / "share" / "fmvnet_ros" / "config")
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / "share" / "fmvnet_ros" / "config")
    for candidate in candidates:
        if (candidate / "sensors.yaml").is_file():
            return candidate
    raise ConfigError(
        "cannot find fmvnet's config/ folder (looked in: "
        + ", ".join(str(c) for c in candidates)
        + f"); set {CONFIG_ENV}"
    )


def load_yaml(path: Path) -> dict:
    """The mapping a YAML configuration file holds, or a :class:`ConfigError` naming the file
    (missing, not YAML, not a mapping at the top level): the one reader of fmvnet's YAML files."""
    try:
        with path.open() as f:
            data = yaml.safe_load(f)
    except FileNotFoundError as err:
        raise ConfigError(f"{path}: no such config file") from err
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from err
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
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


def _require(ok: bool, where: str, key: str, what: str, value: object) -> None:
    if not ok:
        raise ConfigError(f"{where}: {key} must be {what}, got {value!r}")


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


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

    def __post_init__(self) -> None:
        where = f"sensor {self.name!r}"
        for key in ("num_rings", "width", "max_ring_points"):
            value = getattr(self, key)
            _require(_is_int(value) and value >= 1, where, key, "an integer >= 1", value)
        for key in ("fov_up_deg", "fov_down_deg", "scan_period_s"):
            _require(_is_number(getattr(self, key)), where, key, "a number", getattr(self, key))
        _require(self.scan_period_s > 0, where, "scan_period_s", "positive", self.scan_period_s)
        _require(self.fov_up_deg > self.fov_down_deg, where, "fov_up_deg",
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

    def __post_init__(self) -> None:
        where = f"driver {self.name!r}"
        for key in ("package", "layout", "ring_field"):
            _require(isinstance(getattr(self, key), str) and bool(getattr(self, key)), where, key,
                     "a non-empty string", getattr(self, key))
        for key, choices in (("ring_numbering", RING_NUMBERINGS), ("intensity_dtype", INTENSITY_DTYPES),
                             ("missing_returns", MISSING_RETURNS)):
            _require(getattr(self, key) in choices, where, key, f"one of {', '.join(choices)}", getattr(self, key))
        _require(_is_number(self.intensity_max) and self.intensity_max > 0, where, "intensity_max",
                 "a positive number", self.intensity_max)
        _require(isinstance(self.organized, bool), where, "organized", "true or false", self.organized)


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
        return np.asarray(self.raw_ids, dtype=np.uint32)[np.asarray(train_ids)]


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


def _entry(path: Path, kind: str, name: str, make: Callable[[], T]) -> T:
    """``make()``, one entry of a config file, its errors prefixed by the file and the entry."""
    try:
        return make()
    except TypeError as err:  # a key the entry does not have, or one missing
        raise ConfigError(f"{path}: {kind} {name!r}: {err}") from err
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from err


def _named(entries: dict[str, T], kind: str, name: str) -> T:
    if name not in entries:
        raise ConfigError(f"unknown {kind} {name!r}; known: {', '.join(sorted(entries))}")
    return entries[name]


@lru_cache(maxsize=None)
def driver_facts() -> dict[str, DriverFacts]:
    """Every driver in config/drivers.yaml, by name."""
    path = config_dir() / "drivers.yaml"
    drivers = {}
    for name, fields in load_yaml(path).items():
        if not isinstance(fields, dict):
            raise ConfigError(f"{path}: driver {name!r}: expected a mapping of its facts, got {fields!r}")
        drivers[name] = _entry(path, "driver", name, lambda: DriverFacts(name=name, **fields))
    return drivers


def driver(name: str) -> DriverFacts:
    return _named(driver_facts(), "driver", name)


def _sensor_profile(name: str, fields: dict) -> SensorProfile:
    """One profile from its mapping, the beam table and drivers checked against the rest."""
    fields = dict(fields)
    if "beam_blocks_deg" in fields:
        fields["beam_blocks_deg"] = tuple(tuple(block) for block in fields["beam_blocks_deg"])
    if "laser_elevations_deg" in fields:
        fields["laser_elevations_deg"] = tuple(float(e) for e in fields["laser_elevations_deg"])
    fields["drivers"] = tuple(fields.get("drivers", ()))
    profile = SensorProfile(name=name, **fields)
    where = f"sensor {name!r}"
    if profile.laser_elevations_deg is not None and profile.beam_blocks_deg is not None:
        raise ConfigError(f"{where}: give laser_elevations_deg or beam_blocks_deg, not both")
    beams = len(profile.beam_elevations_deg())
    if beams != profile.num_rings:
        key = "laser_elevations_deg" if profile.laser_elevations_deg is not None else "beam_blocks_deg"
        raise ConfigError(f"{where}: {key} gives {beams} beams but num_rings is {profile.num_rings}")
    known = driver_facts()
    unknown = [d for d in profile.drivers if d not in known]
    if unknown:
        raise ConfigError(f"{where}: drivers {unknown} are not in config/drivers.yaml (known: {', '.join(sorted(known))})")
    return profile


@lru_cache(maxsize=None)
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
            raise ConfigError(f"{path}: sensor {name!r}: expected a mapping or the name of another sensor, got {fields!r}")
        profiles[name] = _entry(path, "sensor", name, lambda: _sensor_profile(name, fields))
    for alias, target in aliases.items():
        if target not in profiles:
            raise ConfigError(f"{path}: sensor {alias!r} is an alias of {target!r}, which is not a profile")
        profiles[alias] = profiles[target]
    return profiles


def sensor_profile(name: str) -> SensorProfile:
    return _named(sensor_profiles(), "sensor profile", name)


def dataset_names() -> list[str]:
    return sorted(p.stem for p in (config_dir() / "datasets").glob("*.yaml"))


@lru_cache(maxsize=None)
def dataset_config(name: str) -> DatasetConfig:
    path = config_dir() / "datasets" / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown dataset {name!r}; known: {', '.join(dataset_names())}")
    data = load_yaml(path)
    try:
        classes = data["classes"]
        learning_map = {int(k): int(v) for k, v in data["learning_map"].items()}
        norm = data["normalization"]
        class_map = ClassMap(
            names=tuple(c["name"] for c in classes),
            colors=np.array([c["color"] for c in classes], dtype=np.uint8),
            learning_map=learning_map,
            raw_ids=tuple(int(c["raw_id"]) for c in classes),
        )
        try:
            normalization = Normalization(
                tuple(norm["means"]), tuple(norm["stds"]), input_limits(data["max_range_m"], data["intensity_range"])
            )
        except ConfigError as err:
            raise ConfigError(f"{path}: {err}") from err
        config = DatasetConfig(
            name=data["name"],
            sensor=sensor_profile(data["sensor"]),
            classes=class_map,
            normalization=normalization,
            intensity_range=tuple(data["intensity_range"]),
            max_range_m=float(data["max_range_m"]),
            splits={k: tuple(v) for k, v in data["splits"].items()},
            sweep=SweepConvention(**data["sweep"]) if "sweep" in data else None,
        )
    except KeyError as err:
        raise ConfigError(f"{path}: missing key {err}") from err
    except TypeError as err:
        raise ConfigError(f"{path}: {err}") from err
    if max(learning_map.values()) >= class_map.num_classes:
        raise ConfigError(f"{path}: learning_map names a train id beyond the class list")
    return config
