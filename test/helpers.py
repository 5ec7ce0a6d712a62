"""Plain helpers shared by several test modules (no fixtures, no middleware)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from fmvnet_core.scan.pointcloud import CloudBuffer, array_to_cloud

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def points_xyzi(xyz, intensity: float = 0.0) -> np.ndarray:
    """(N, 4) float32 points: the given x y z and one intensity for all."""
    xyz = np.asarray(xyz, dtype=np.float32)
    return np.concatenate([xyz, np.full((len(xyz), 1), intensity, np.float32)], axis=1)


def structured_cloud(points: np.ndarray, dtype: np.dtype, **fields: np.ndarray) -> np.ndarray:
    """A zeroed structured array of ``dtype``: x y z intensity from the columns of ``points``
    (N, 4), the other named fields (ring, channel, ...) from ``fields``."""
    cloud = np.zeros(len(points), dtype=dtype)
    for i, name in enumerate(("x", "y", "z", "intensity")):
        cloud[name] = points[:, i]
    for name, values in fields.items():
        cloud[name] = values
    return cloud


def cloud_buffer(cloud: np.ndarray, height: int = 1) -> CloudBuffer:
    """The :class:`CloudBuffer` of the structured array ``cloud`` in ``height`` packed rows, as a
    PointCloud2 message would carry it."""
    fields, step, data = array_to_cloud(cloud)
    width = len(cloud) // height
    return CloudBuffer(data, tuple(fields), width, height, step, width * step)


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from the IHDR chunk of a PNG file, checking its signature."""
    data = Path(path).read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    assert data[12:16] == b"IHDR", f"{path}: first chunk is {data[12:16]!r}, not IHDR"
    return struct.unpack(">II", data[16:24])
