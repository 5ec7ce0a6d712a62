"""The dataset adapter for a config name: ``open_folder("semantickitti", path)`` and so on."""

from __future__ import annotations

from pathlib import Path

from ..errors import DataError
from . import ScanSequence
from .nuscenes import NuScenesSequence
from .semantickitti import SemanticKittiSequence
from .semanticposs import SemanticPossSequence


def open_folder(
    dataset: str,
    folder: Path,
    scans: str | None,
    *,
    option: str = "--scans",
    version: str = "v1.0-trainval",
    split: str | None = None,
) -> ScanSequence:
    """The adapter of ``dataset`` on one folder (a sequence folder, or a nuScenes root).

    ``option`` names where ``scans`` came from, for error messages; ``version`` and ``split``
    pick nuScenes tables and scenes (see :class:`NuScenesSequence`; other datasets ignore them).
    """
    if dataset == "nuscenes":
        return NuScenesSequence(folder, version, split, scans, option)
    adapter = {"semantickitti": SemanticKittiSequence, "semanticposs": SemanticPossSequence}.get(dataset)
    if adapter is None:
        raise DataError(f"no dataset adapter for {dataset!r}")
    return adapter(folder, scans, option)
