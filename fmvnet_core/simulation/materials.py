"""The simulated materials: one per SemanticKITTI class a street holds, each with its raw id and
the remission distribution measured on real scans (config/simulator.yaml)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from ..config import config_dir, dataset_config, load_yaml
from ..config.loader import load, require
from ..errors import ConfigError

#: The classes the simulated street holds, in the order of their material codes.
MATERIALS = (
    "road", "parking", "sidewalk", "other-ground", "terrain", "building", "fence", "vegetation", "trunk",
    "pole", "traffic-sign", "car", "truck", "other-vehicle", "person", "bicyclist", "bicycle", "motorcycle",
    "motorcyclist",
)
#: Index of each material in :data:`MATERIALS` (the code the per-point arrays hold).
MATERIAL_CODE = {name: i for i, name in enumerate(MATERIALS)}


@dataclass(frozen=True)
class SimulatorFacts:
    """config/simulator.yaml as it is written."""

    remission_deciles: dict[str, tuple[float, ...]]
    remission_like: dict[str, str]

    def __post_init__(self) -> None:
        for name, deciles in self.remission_deciles.items():
            require(len(deciles) == 11 and bool(np.all(np.diff(deciles) >= 0)) and 0 <= deciles[0]
                    and deciles[-1] <= 1, f"remission_deciles.{name}", "11 non-decreasing values in [0, 1]", deciles)
        for name, like in self.remission_like.items():
            require(like in self.remission_deciles, f"remission_like.{name}", "a class of remission_deciles", like)
        missing = [m for m in MATERIALS if m not in self.remission_deciles and m not in self.remission_like]
        require(not missing, "remission_deciles", f"given for every material (missing {missing})", None)


@cache
def simulator_facts() -> SimulatorFacts:
    path = config_dir() / "simulator.yaml"
    try:
        return load(SimulatorFacts, load_yaml(path), "simulator")
    except ConfigError as err:
        raise err.located(path) from err


def remission_deciles() -> np.ndarray:
    """(materials, 11) each material's remission deciles, its own or those it is like."""
    facts = simulator_facts()
    return np.array([facts.remission_deciles[facts.remission_like.get(m, m)] for m in MATERIALS])


def material_raw_ids() -> np.ndarray:
    """(materials,) SemanticKITTI raw id of each material, looked up by class name in the dataset config."""
    classes = dataset_config("semantickitti").classes
    missing = [m for m in MATERIALS if m not in classes.names]
    if missing:
        raise ConfigError(f"simulator: classes {missing} are not in the semantickitti class map")
    return np.array([classes.raw_ids[classes.names.index(m)] for m in MATERIALS], dtype=np.uint32)


def draw_remission(rng: np.random.Generator, deciles: np.ndarray, material: np.ndarray) -> np.ndarray:
    """Remission of points of ``material`` (codes): each material's measured distribution
    function inverted at a uniform draw, linear between the deciles."""
    position = rng.random(material.shape) * (deciles.shape[1] - 1)
    low = np.minimum(position.astype(np.int64), deciles.shape[1] - 2)
    frac = position - low
    return deciles[material, low] * (1.0 - frac) + deciles[material, low + 1] * frac
