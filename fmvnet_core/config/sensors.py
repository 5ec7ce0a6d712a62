"""Sensor profiles (``config/sensors.yaml``) and the drivers that publish them (``config/drivers.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any, Literal, get_args

import numpy as np

from ..errors import ConfigError
from .files import by_name, config_dir, in_file, load_yaml
from .loader import load, require, require_literals

#: How a driver numbers rings (config/drivers.yaml ``ring_numbering``).
RingNumbering = Literal["top_first", "bottom_first", "laser_id"]
RING_NUMBERINGS: tuple[str, ...] = get_args(RingNumbering)
#: The intensity types drivers publish (config/drivers.yaml ``intensity_dtype``).
IntensityDtype = Literal["uint8", "uint16", "float32"]
INTENSITY_DTYPES: tuple[str, ...] = get_args(IntensityDtype)
#: What drivers do with a ray that returned nothing (config/drivers.yaml ``missing_returns``).
MissingReturns = Literal["nan", "dropped", "zeros"]
MISSING_RETURNS: tuple[str, ...] = get_args(MissingReturns)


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
    ring_numbering: RingNumbering
    intensity_dtype: IntensityDtype
    intensity_max: float
    organized: bool
    missing_returns: MissingReturns

    def __post_init__(self) -> None:  # the types are the loader's (settings.load)
        for key in ("package", "layout", "ring_field"):
            require(bool(getattr(self, key)), f"{self.name}.{key}", "a non-empty string", getattr(self, key))
        require_literals(self, self.name)
        require(self.intensity_max > 0, f"{self.name}.intensity_max", "a positive number", self.intensity_max)


@cache
def driver_facts() -> dict[str, DriverFacts]:
    """Every driver in config/drivers.yaml, by name."""
    path = config_dir() / "drivers.yaml"
    drivers = {}
    for name, fields in load_yaml(path).items():
        if not isinstance(fields, dict):
            raise ConfigError(f"driver {name!r}: expected a mapping of its facts, got {fields!r}", str(path))
        drivers[name] = in_file(path, lambda: load(DriverFacts, {"name": name, **fields}, name))
    return drivers


def driver(name: str) -> DriverFacts:
    return by_name(driver_facts(), "driver", name)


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
        profiles[name] = in_file(path, lambda: _sensor_profile(name, fields))
    for alias, target in aliases.items():
        if target not in profiles:
            raise ConfigError(f"sensor {alias!r} is an alias of {target!r}, which is not a profile", str(path))
        profiles[alias] = profiles[target]
    return profiles


def sensor_profile(name: str) -> SensorProfile:
    return by_name(sensor_profiles(), "sensor profile", name)
