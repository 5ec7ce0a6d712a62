"""Shared fixtures. Real recordings come from ``../shared/data`` (or ``$FMVNET_DATA``) through
the one ``shared_data`` fixture; tests that need them skip, saying why, only when absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
DATA_ENV = "FMVNET_DATA"


def _data_root() -> Path:
    return Path(os.environ.get(DATA_ENV, REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    root = _data_root()
    if not (root / "SOURCES.md").is_file():
        pytest.skip(f"real LiDAR data not found at {root} (set ${DATA_ENV} to its folder)")
    return root


@pytest.fixture(scope="session")
def kitti_sequence(shared_data: Path) -> Path:
    """SemanticKITTI sequence 00: scans 000000-000005, labels for 000000-000002."""
    path = shared_data / "semantickitti" / "sequences" / "00"
    if not (path / "velodyne" / "000000.bin").is_file():
        pytest.skip(f"SemanticKITTI sequence 00 not found under {shared_data}")
    return path


@pytest.fixture(scope="session")
def nuscenes_scan(shared_data: Path) -> Path:
    scans = sorted((shared_data / "nuscenes" / "samples" / "LIDAR_TOP").glob("*.pcd.bin"))
    if not scans:
        pytest.skip(f"nuScenes sample not found under {shared_data}")
    return scans[0]
