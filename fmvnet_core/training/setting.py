"""The paper's input settings (numpy only; shared by training and evaluation).

A setting names projection, skewing and KNNI (Sec. VII, Fig. 8):
``sp_dsk``, ``sp_sk``, ``su_dsk``, ``su_sk``, ``su_sk_knni`` (see ``training/data.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..config import dataset_config
from ..datasets import Scan, ScanSequence
from ..errors import DataError
from ..projection.pipeline import PipelineConfig, ProjectionKind
from ..scan.skew import skew_sequence_scan

PAPER_SETTINGS = ("sp_dsk", "sp_sk", "su_dsk", "su_sk", "su_sk_knni")


@dataclass(frozen=True)
class Setting:
    name: str
    projection: ProjectionKind
    skewed: bool
    knni: bool


def parse_setting(name: str) -> Setting:
    """``{sp|su}_{dsk|sk}[_knni]`` -> :class:`Setting`; anything else is an error naming it."""
    parts = name.split("_")
    ok = len(parts) in (2, 3) and parts[0] in ("sp", "su") and parts[1] in ("dsk", "sk")
    if not ok or (len(parts) == 3 and parts[2] != "knni"):
        raise DataError(f"unknown input setting {name!r}; the paper's: {', '.join(PAPER_SETTINGS)}")
    return Setting(name, "sp" if parts[0] == "sp" else "su++", parts[1] == "sk", len(parts) == 3)


def setting_pipeline_config(base: PipelineConfig, setting: Setting) -> PipelineConfig:
    """The pipeline config of a setting: projection and KNNI from the setting, the rest from ``base``."""
    variant = (base.knni_variant if base.knni_variant != "none" else "A") if setting.knni else "none"
    return replace(base, projection=setting.projection, knni_variant=variant)


def can_skew(sequence: ScanSequence) -> bool:
    """Whether :func:`scan_points` can give ``sequence``'s scans skewed: the adapter has the true
    raw sweeps, or poses and times to skew its deskewed scans with."""
    return hasattr(sequence, "raw_points") or (
        getattr(sequence, "poses_lidar", None) is not None and getattr(sequence, "times", None) is not None)


def scan_points(sequence: ScanSequence, index: int, setting: Setting) -> tuple[Scan, np.ndarray]:
    """The scan and its points as the setting wants them (skewed for ``*_sk``).

    Adapters that store deskewed scans (SemanticKITTI) are skewed with :mod:`fmvnet_core.scan.skew`
    from their poses and times; an adapter that has the true raw sweep offers
    ``raw_points(index)`` (same point order as ``scan.points``), which ``*_sk`` then uses as is.
    """
    scan = sequence[index]
    if not setting.skewed:
        return scan, scan.points
    if not can_skew(sequence):
        raise DataError(
            f"setting {setting.name!r} skews the scans, which needs poses and times; "
            f"{type(sequence).__name__} {getattr(sequence, 'path', '')} has none (use a *_dsk setting)"
        )
    raw = getattr(sequence, "raw_points", None)
    if raw is not None:  # the adapter has the true raw sweep (the simulator): no skew model needed
        return scan, raw(index)
    poses, times = sequence.poses_lidar, sequence.times  # type: ignore[attr-defined]  # can_skew saw them
    number = sequence.scan_number(index) if hasattr(sequence, "scan_number") else index
    period = dataset_config(sequence.dataset).sensor.scan_period_s
    return scan, skew_sequence_scan(scan.points, poses, times, number, period)
