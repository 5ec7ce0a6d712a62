"""Point cloud -> range image projections and their look-up table (LUT).

Two ways to give every point a pixel ``(v, u)``:

* :func:`spherical_projection` (SP): RangeNet++'s projection, rows from the pitch angle inside
  a fixed vertical field of view, columns from the yaw angle.
* :func:`scan_unfolding` (SU++): the paper's Eq. (7), columns from the azimuth and rows
  from the ring (laser) index, so each laser fills exactly one row.

Both return a :class:`Projection`, which is the paper's LUT (Fig. 4): point index ->
``(v, u)``, and the inverse pixel -> the point that owns it. Several points may fall on one
pixel; the nearest one owns it (as in RangeNet++, which writes points far to near), ties going
to the lower point index. Empty pixels are ``-1`` so that point 0 is never taken for empty
(RangeNet++ tests ``proj_idx > 0`` and loses it).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..support.compiled import kernel
from ..errors import DataError
from ..scan.readers import check_point_shape
from ..scan.rings import azimuth_deg

#: Marks a pixel that no point projects to, in :attr:`Projection.pixel_point`.
EMPTY = -1


@dataclass(frozen=True)
class Projection:
    """The LUT of one scan: where each point lands and which point owns each pixel."""

    height: int
    width: int
    v: np.ndarray  # (N,) int32 row of each point
    u: np.ndarray  # (N,) int32 column of each point
    pixel_point: np.ndarray  # (H, W) int32 index of the point owning the pixel, EMPTY = -1
    point_range: np.ndarray  # (N,) float32 range of each point (decides who owns a pixel)

    @property
    def num_points(self) -> int:
        return int(self.v.shape[0])

    @cached_property
    def pixel_index(self) -> np.ndarray:
        """(N,) int64 flat pixel index ``v * W + u`` of every point."""
        return self.v.astype(np.int64) * self.width + self.u

    @cached_property
    def kept(self) -> np.ndarray:
        """(N,) bool: the point owns its pixel, i.e. it is stored in the range image."""
        owner = self.pixel_point.ravel()[self.pixel_index]
        return owner == np.arange(self.num_points, dtype=owner.dtype)


@kernel
def _point_ranges(points: np.ndarray) -> np.ndarray:
    point_range = np.empty(points.shape[0], dtype=np.float32)
    for i in range(points.shape[0]):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        point_range[i] = np.sqrt(x * x + y * y + z * z)
    return point_range


def point_ranges(points: np.ndarray) -> np.ndarray:
    """Euclidean range ``sqrt(x^2 + y^2 + z^2)`` of each point, float32."""
    return _point_ranges(np.asarray(points, dtype=np.float32))


def _check_size(height: int, width: int, who: str) -> None:
    if height <= 0 or width <= 0:
        raise DataError(f"{who}: the range image must be at least 1x1, got {height}x{width}")


@kernel
def _owners(v: np.ndarray, u: np.ndarray, point_range: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H, W) int32: per pixel the nearest point (lowest index on equal range), else EMPTY.

    One pass in point order; a point takes its pixel if the pixel is empty or it is strictly
    nearer than the pixel's point, so the lowest index wins ties, whatever order the sensor
    stored its points in. (The rule is written out again in ``_unfold``: a shared helper made
    both 6x slower.)
    """
    pixel_point = np.full(height * width, EMPTY, dtype=np.int32)
    for i in range(v.shape[0]):
        pixel = v[i] * width + u[i]
        owner = pixel_point[pixel]
        if owner == EMPTY or point_range[i] < point_range[owner]:
            pixel_point[pixel] = i
    return pixel_point.reshape(height, width)


@kernel
def _unfold(
    points: np.ndarray, ring_index: np.ndarray, theta: np.ndarray, height: int, width: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """SU++'s LUT in one pass over the points: (u, point_range, (H, W) pixel_point, -1), or
    at the first point whose ring index is not a row of the image, (..., that point's index).

    The same results as ``point_ranges`` + Eq. (7) + ``_owners``, without their
    scan-sized passes and temporaries: at 64x2048 every pass costs, as the scan (2 MB) and
    its images outgrow the core's 2 MB cache.
    """
    num_points = points.shape[0]
    u = np.empty(num_points, dtype=np.int32)
    point_range = np.empty(num_points, dtype=np.float32)
    pixel_point = np.full(height * width, EMPTY, dtype=np.int32)
    columns_per_degree = np.float32(width / 360.0)
    for i in range(num_points):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        distance = np.sqrt(x * x + y * y + z * z)
        column = min(np.int32(theta[i] * columns_per_degree), width - 1)
        point_range[i] = distance
        u[i] = column
        if ring_index[i] < 0 or ring_index[i] >= height:
            return u, point_range, pixel_point.reshape(height, width), i
        pixel = ring_index[i] * width + column
        owner = pixel_point[pixel]
        if owner == EMPTY or distance < point_range[owner]:  # _owners' rule
            pixel_point[pixel] = i
    return u, point_range, pixel_point.reshape(height, width), -1


def _check_point_count(num_points: int) -> None:
    if num_points >= 2**31 - 1:
        raise DataError(f"{num_points} points do not fit the int32 point indices of the LUT")


def spherical_projection(
    points: np.ndarray,
    height: int,
    width: int,
    fov_up_deg: float,
    fov_down_deg: float,
) -> Projection:
    """SP, the RangeNet++ baseline (lidar-bonnetal ``laserscan.py``; HDL-64E: fov 3 / -25 deg).

    ``u = floor(0.5 (1 - yaw / pi) W)`` with ``yaw = atan2(y, x)``, ``v = floor((1 - (pitch +
    |fov_down|) / fov) H)`` with ``pitch = asin(z / r)``; both clamped into the image, so
    points outside the vertical field of view pile up on the first or last row, as there.
    """
    who = "spherical_projection"
    check_point_shape(points, who)
    _check_size(height, width, who)
    fov_up = np.radians(fov_up_deg)
    fov_down = np.radians(fov_down_deg)
    fov = abs(fov_up) + abs(fov_down)
    if fov <= 0:
        raise DataError(f"{who}: empty vertical field of view ({fov_up_deg}, {fov_down_deg} deg)")
    point_range = point_ranges(points)
    yaw = np.arctan2(points[:, 1], points[:, 0])
    # A point at the origin has no pitch; give it 0 rather than NaN.
    sin_pitch = np.divide(points[:, 2], point_range, out=np.zeros_like(point_range), where=point_range > 0)
    pitch = np.arcsin(np.clip(sin_pitch, -1.0, 1.0))
    u = np.floor(0.5 * (1.0 - yaw / np.pi) * width)
    v = np.floor((1.0 - (pitch + abs(fov_down)) / fov) * height)
    u = np.clip(u, 0, width - 1).astype(np.int32)
    v = np.clip(v, 0, height - 1).astype(np.int32)
    _check_point_count(v.shape[0])
    return Projection(height, width, v, u, _owners(v, u, point_range, height, width), point_range)


def scan_unfolding(
    points: np.ndarray,
    ring_index: np.ndarray,
    height: int,
    width: int,
    azimuth: np.ndarray | None = None,
) -> Projection:
    """SU++ (Eq. (7)): ``u = floor(theta / 360 * W)``, ``v = ring index``.

    ``theta`` is the azimuth in [0, 360) (:func:`fmvnet_core.scan.rings.azimuth_deg`), computed here
    unless given (RIG computes it too: ``RingReport.azimuth``); the image has one row per
    laser, so ``height`` must exceed every ring index.
    """
    who = "scan_unfolding"
    check_point_shape(points, who)
    _check_size(height, width, who)
    ring_index = np.asarray(ring_index)
    if ring_index.shape != (points.shape[0],):
        raise DataError(
            f"{who}: ring_index has shape {ring_index.shape}, expected ({points.shape[0]},) (one per point)"
        )
    if not np.issubdtype(ring_index.dtype, np.integer):
        raise DataError(f"{who}: ring_index must be integers, got dtype {ring_index.dtype}")
    if azimuth is None:
        theta = azimuth_deg(points)
    elif azimuth.shape != (points.shape[0],):
        raise DataError(f"{who}: azimuth has shape {azimuth.shape}, expected ({points.shape[0]},)")
    else:
        theta = azimuth
    _check_point_count(points.shape[0])
    v = ring_index.astype(np.int32, copy=False)
    u, point_range, pixel_point, outside = _unfold(
        np.asarray(points, dtype=np.float32), v, np.asarray(theta, dtype=np.float32), height, width
    )
    if outside >= 0:  # the kernel checks the rings as it goes: numpy's min and max cost two passes
        lowest, highest = int(ring_index.min()), int(ring_index.max())
        if lowest < 0:
            raise DataError(f"{who}: negative ring index {lowest}")
        raise DataError(
            f"{who}: ring index {highest} does not fit a range image of height {height} "
            f"(the scan has at least {highest + 1} rings)"
        )
    return Projection(height, width, v, u, pixel_point, point_range)
