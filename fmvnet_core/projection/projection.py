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

from ..errors import DataError
from ..scan.angles import atan_octant32
from ..scan.readers import check_point_shape
from ..scan.rings import azimuth_deg
from ..support.compiled import inline, kernel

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


#: The key of a pixel that no point claimed (:func:`_claim`): above every point's.
_UNCLAIMED = np.uint64(2**64 - 1)


@inline
def _claim(keys: np.ndarray, pixel: int, range_bits: np.uint32, point: int) -> None:
    """The nearest point owns a pixel, the lowest index of equally near ones: each pixel keeps
    the smallest ``(range bits << 32) | point`` of the points on it, as the bits of a
    non-negative float32 order as its value (a NaN range ranks after every other), whatever
    order the points come in. A minimum needs neither a branch on which point is nearer nor a
    read of the owner's range, which "strictly nearer replaces" did: at 64x512 several
    consecutive points share a pixel, and each waited for the one before."""
    keys[pixel] = min(keys[pixel], (np.uint64(range_bits) << np.uint64(32)) | np.uint64(point))


@inline
def _pixel_points(keys: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H, W) int32 owner of each pixel of :func:`_claim`'s ``keys``, EMPTY where none claimed it."""
    pixel_point = np.empty(keys.shape[0], dtype=np.int32)
    for pixel in range(keys.shape[0]):
        key = keys[pixel]
        pixel_point[pixel] = EMPTY if key == _UNCLAIMED else np.int32(key & np.uint64(0xFFFFFFFF))
    return pixel_point.reshape(height, width)


@kernel
def _owners(v: np.ndarray, u: np.ndarray, point_range: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H, W) int32: per pixel the nearest point (lowest index on equal range), else EMPTY."""
    keys = np.full(height * width, _UNCLAIMED, dtype=np.uint64)
    range_bits = point_range.view(np.uint32)
    for i in range(v.shape[0]):
        _claim(keys, v[i] * width + u[i], range_bits[i], i)
    return _pixel_points(keys, height, width)


#: Azimuth error (rad) below which :func:`_azimuth_columns` trusts its own column: 125 float32
#: ulps at pi. Its float32 azimuth is within 2e-6 rad (angles.ATAN32_ERROR_RAD, the float32 pi
#: and 2 pi and their subtractions, the product with the columns per radian); numpy's float32
#: arctan2 within a few ulps (glibc's 1, its SVML loops' a few), its degrees and the product
#: with the columns per degree within 1.5e-6 rad more.
AZIMUTH_MARGIN_RAD = 3e-5
_PI_2_32, _PI_32, _TWO_PI_32 = np.float32(np.pi / 2), np.float32(np.pi), np.float32(2 * np.pi)


@kernel
def _azimuth_columns(xyzi: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(N,) int32 column of Eq. (7) of each point of the flat (N * 4,) x, y, z, intensity
    ``xyzi``, and (N,) bool: the points whose column this does not decide, as their azimuth
    lies within AZIMUTH_MARGIN_RAD of a column edge (the 0/360 deg seam included; signed zeros
    and points on an axis always do) or is not finite.

    ``u = floor(theta / 360 * W)`` from a float32 arctan2 of the point's x, y that vectorises
    (:func:`fmvnet_core.scan.angles.atan_octant32`), where numpy's float32 arctan2 calls libm per
    point on CPUs without AVX-512. A column decided here is the one of ``azimuth_deg``'s: the two
    angles are closer than the margin. The caller computes the others as ``azimuth_deg`` does.
    """
    num_points = xyzi.shape[0] // 4
    columns = np.empty(num_points, dtype=np.int32)
    unsure = np.empty(num_points, dtype=np.bool_)
    columns_per_radian = np.float32(width / (2.0 * np.pi))
    margin = np.float32(AZIMUTH_MARGIN_RAD * width / (2.0 * np.pi))
    # Without branches, so that it vectorises: both sides of every choice are computed and
    # selected. The points come flat, as a 2-D array's row stride is known only at run time,
    # and LLVM then runs the vector loop only where that stride is one float.
    for i in range(num_points):
        x, y = xyzi[4 * i], xyzi[4 * i + 1]
        ax, ay = abs(x), abs(y)
        steep = ay > ax
        angle = atan_octant32(ax if steep else ay, ay if steep else ax)
        angle = _PI_2_32 - angle if steep else angle
        angle = _PI_32 - angle if x < 0 else angle
        angle = _TWO_PI_32 - angle if y < 0 else angle
        column = angle * columns_per_radian
        whole = np.floor(column)
        fraction = column - whole
        unsure[i] = not ((fraction > margin) & (fraction < 1 - margin) & (column >= 0) & (column < width))
        columns[i] = np.int32(whole if (whole >= 0) & (whole < width) else np.float32(0.0))
    return columns, unsure


def _exact_columns(points: np.ndarray, width: int) -> np.ndarray:
    """Eq. (7)'s columns as :func:`_unfold` computes them from ``azimuth_deg``, numpy's float32 arctan2."""
    return np.minimum((azimuth_deg(points) * np.float32(width / 360.0)).astype(np.int32), width - 1)


@kernel
def _unfold(
    points: np.ndarray, ring_index: np.ndarray, theta: np.ndarray, columns: np.ndarray, height: int, width: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """SU++'s LUT: (u, point_range, (H, W) pixel_point, -1), or at the first point whose ring
    index is not a row of the image, (..., that point's index).

    The column of each point is ``columns[i]``, or where ``columns`` is empty Eq. (7) of its
    azimuth ``theta[i]`` (degrees). The same results as ``point_ranges`` + Eq. (7) +
    ``_owners``, in two passes over the points: ranges and columns (a loop that vectorises),
    then the pixels' owners.
    """
    num_points = points.shape[0]
    u = np.empty(num_points, dtype=np.int32)
    point_range = np.empty(num_points, dtype=np.float32)
    columns_per_degree = np.float32(width / 360.0)
    given = columns.shape[0] > 0
    for i in range(num_points):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        point_range[i] = np.sqrt(x * x + y * y + z * z)
        u[i] = columns[i] if given else min(np.int32(theta[i] * columns_per_degree), width - 1)
    keys = np.full(height * width, _UNCLAIMED, dtype=np.uint64)
    range_bits = point_range.view(np.uint32)
    for i in range(num_points):
        if ring_index[i] < 0 or ring_index[i] >= height:
            return u, point_range, _pixel_points(keys, height, width), i
        _claim(keys, ring_index[i] * width + u[i], range_bits[i], i)
    return u, point_range, _pixel_points(keys, height, width), -1


_NO_VALUES = np.zeros(0, dtype=np.float32)
_NO_COLUMNS = np.zeros(0, dtype=np.int32)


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
    laser, so ``height`` must exceed every ring index. Computed here, it comes from a vectorised
    arctan2 wherever that decides the column and from ``azimuth_deg`` elsewhere: the columns
    are ``azimuth_deg``'s.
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
    if azimuth is not None and azimuth.shape != (points.shape[0],):
        raise DataError(f"{who}: azimuth has shape {azimuth.shape}, expected ({points.shape[0]},)")
    _check_point_count(points.shape[0])
    v = ring_index.astype(np.int32, copy=False)
    theta, columns = _NO_VALUES, _NO_COLUMNS
    if azimuth is not None:
        theta = np.asarray(azimuth, dtype=np.float32)
    elif points.dtype == np.float32 and points.shape[1] == 4 and points.flags.c_contiguous:
        columns, unsure = _azimuth_columns(points.reshape(-1), width)
        redo = np.flatnonzero(unsure)  # numpy's is SIMD, numba's a loop
        if redo.size:
            columns[redo] = _exact_columns(points[redo], width)
    else:
        theta = azimuth_deg(points)
    u, point_range, pixel_point, outside = _unfold(
        np.asarray(points, dtype=np.float32), v, theta, columns, height, width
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
