"""What ``config/datasets/<name>.yaml`` says about a dataset: class map, normalisation, sensor, sweep."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache, cached_property

import numpy as np

from ..errors import ConfigError
from .files import config_dir, in_file, load_yaml
from .loader import load
from .sensors import SensorProfile, sensor_profile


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
    file = in_file(path, lambda: load(_DatasetFile, load_yaml(path), name))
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
        sensor=in_file(path, lambda: sensor_profile(file.sensor)),
        classes=class_map,
        normalization=in_file(path, lambda: Normalization(file.normalization.means, file.normalization.stds, limits)),
        intensity_range=file.intensity_range,
        max_range_m=file.max_range_m,
        splits=dict(file.splits),
        sweep=file.sweep,
    )
