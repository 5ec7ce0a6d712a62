"""Where the ``config/`` folder is and how its YAML files are read: the files, not what they say."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import yaml

from ..errors import ConfigError

CONFIG_ENV = "FMVNET_CONFIG_DIR"
T = TypeVar("T")


def share_candidates(relative: str | Path) -> list[Path]:
    """Where a file the package ships (``config/...``, ``models/...``) may be, in the order to look:
    the source tree, then ``share/fmvnet_ros/`` of the install (``pip install`` under
    ``sys.prefix``, ``colcon build`` under each ``$AMENT_PREFIX_PATH`` prefix)."""
    prefixes = [sys.prefix] + [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [Path(__file__).resolve().parents[2] / relative] + [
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


def in_file(path: Path, make: Callable[[], T]) -> T:
    """``make()``, one entry of a config file, its errors naming the file."""
    try:
        return make()
    except ConfigError as err:
        raise err.located(path) from err


def by_name(entries: dict[str, T], kind: str, name: str) -> T:
    if name not in entries:
        raise ConfigError(f"unknown {kind} {name!r}; known: {', '.join(sorted(entries))}")
    return entries[name]
