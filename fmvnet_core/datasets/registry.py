"""The dataset adapter for a config name: ``open_folder("semantickitti", path)`` and so on."""

from __future__ import annotations

from pathlib import Path

from ..readers import DataError
from . import ScanSequence
from .nuscenes import NuScenesSequence
from .semantickitti import SemanticKittiSequence
from .semanticposs import SemanticPossSequence


def open_folder(dataset: str, folder: Path, scans: str | None) -> ScanSequence:
    """The adapter of ``dataset`` on one folder (a sequence folder, or a nuScenes root)."""
    if dataset == "nuscenes":
        return NuScenesSequence(folder, scans=scans)
    adapter = {"semantickitti": SemanticKittiSequence, "semanticposs": SemanticPossSequence}.get(dataset)
    if adapter is None:
        raise DataError(f"no dataset adapter for {dataset!r}")
    return adapter(folder, scans)
