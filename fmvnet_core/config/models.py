"""The shipped model family of ``config/models.yaml``."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from .files import config_dir, in_file, load_yaml
from .loader import load, require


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
    return in_file(path, lambda: load(ModelFamily, load_yaml(path).get("family"), "family"))
