"""Ring values -> range-image rows, top beam in row 0, by the elevation of each ring's points.

SU++ takes the ring number as the row (Eq. (7), v = ring numbers), and the paper's rings
are RIG's on KITTI: ring 0 is the first laser in storage order, the top beam. Drivers number
rings otherwise (the ROS Velodyne drivers and nuScenes bottom-first, raw laser ids of a
VLP-32C not even sorted by elevation), so before Eq. (7) each ring value is mapped to the row
its elevation says: top beam in row 0, whatever the numbering.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from ..errors import DataError
from ..support.compiled import kernel
from .angles import atan_octant

#: How ring values become range-image rows (the node's ``ring_order`` parameter).
RingOrderMode = Literal["auto", "top_first", "bottom_first", "by_elevation"]
RING_ORDERS: tuple[str, ...] = get_args(RingOrderMode)

#: Fewest rings with points, as a fraction of the rings, that a learned order is trusted on.
MIN_POPULATED_FRACTION = 0.5
#: |Spearman rank correlation| of ring value and median elevation above which ``auto`` takes the
#: numbering as exactly top-first or bottom-first. Real top-first rings are not strictly sorted:
#: near an Ouster, the beams' offset from the sensor origin swaps neighbouring rings' medians
#: (the OS-0-128 frame in ../shared/data: -0.9996, not strict); laser ids correlate far less
#: (VLP-16, VLP-32C and HDL-32E tables: 0.50 to 0.59).
MONOTONIC_RANK_CORRELATION = 0.9
#: Subsample strides of :func:`learn_ring_order` and :meth:`RingOrder.consistent`: a few hundred
#: points per ring suffice for a median. Primes, because unorganised Velodyne and Hesai clouds
#: store each firing's lasers in turn: a stride sharing a factor with the ring count (8 of 32)
#: would see a few lasers only.
LEARN_STRIDE = 7
CHECK_STRIDE = 13
#: Elevations lie in [-90, 90] deg; ``ring * _RING_KEY_SPAN + elevation`` sorts by ring, then
#: by elevation, in one float sort.
_RING_KEY_SPAN = 256.0


def ring_elevations_deg(points: np.ndarray, ring_index: np.ndarray, num_values: int, stride: int = 1) -> np.ndarray:
    """(num_values,) float64 median elevation (deg above the horizontal plane through the
    sensor) of the points of each ring value ``0..num_values-1``, NaN for a value without points.

    ``stride`` > 1 measures every ``stride``-th point only (prime to the ring count, see
    :data:`LEARN_STRIDE`). Ring values must lie in
    ``0..num_values-1`` (:func:`learn_ring_order` checks that for data from outside).
    """
    if stride < 1:
        raise ValueError(f"ring_elevations_deg: stride must be >= 1, got {stride}")
    xyz = np.asarray(points[::stride, :3], dtype=np.float64)
    elevation = np.degrees(np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1])))
    return _median_per_ring(elevation, np.asarray(ring_index[::stride], dtype=np.int64), num_values)


def _median_per_ring(elevation: np.ndarray, ring: np.ndarray, num_values: int) -> np.ndarray:
    """(num_values,) median of ``elevation`` per ``ring`` value, NaN for a value without any."""
    # One sort of (ring, elevation) keys instead of a sort per ring or a lexsort.
    keys = np.sort(ring * _RING_KEY_SPAN + elevation)
    counts = np.bincount(ring, minlength=num_values)
    if counts.size > num_values:
        raise ValueError(f"ring_elevations_deg: ring value {counts.size - 1} is not below num_values {num_values}")
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    medians = np.full(num_values, np.nan)
    has = counts > 0
    # np.median's convention: the mean of the two middle values of an even count.
    low = keys[starts[has] + (counts[has] - 1) // 2]
    high = keys[starts[has] + counts[has] // 2]
    medians[has] = (low + high) / 2 - np.flatnonzero(has) * _RING_KEY_SPAN
    return medians


#: How far (deg) :func:`_approximate_elevations_deg`, and so the medians of its values, may be
#: from numpy's: its arctan2's error (angles.ATAN_ERROR_RAD, 2.3e-7 deg) with room for the rounding.
ELEVATION_MARGIN_DEG = 1e-5


@kernel
def _approximate_elevations_deg(points: np.ndarray, stride: int) -> tuple[np.ndarray, bool]:
    """(elevation of every ``stride``-th point as :func:`ring_elevations_deg` computes it, to
    within ELEVATION_MARGIN_DEG; whether all were finite), from
    :func:`~fmvnet_core.scan.angles.atan_octant` instead of numpy's float64 arctan2 and hypot
    (libm calls, point by point, on CPUs without AVX-512)."""
    elevations = np.empty((points.shape[0] + stride - 1) // stride, dtype=np.float64)
    finite = True
    for j in range(elevations.shape[0]):
        i = j * stride
        x, y, z = np.float64(points[i, 0]), np.float64(points[i, 1]), np.float64(points[i, 2])
        horizontal, height = np.sqrt(x * x + y * y), abs(z)
        steep = height > horizontal
        angle = atan_octant(horizontal if steep else height, height if steep else horizontal)
        angle = np.pi / 2 - angle if steep else angle
        elevations[j] = np.degrees(-angle if z < 0 else angle)
        finite = finite and np.isfinite(elevations[j])
    return elevations, finite


def _check_ring_values(ring_index: np.ndarray, num_rings: int, source: str) -> None:
    """A DataError naming ``source`` when a ring value is negative or has no row."""
    if ring_index.size == 0:
        return
    lowest, highest = int(ring_index.min()), int(ring_index.max())
    if lowest < 0 or highest >= num_rings:
        raise DataError(
            f"{source}: ring values {lowest}..{highest} do not fit {num_rings} rows (values 0..{num_rings - 1}); "
            f"the cloud has more rings than the range image: use a model exported for this sensor "
            f"(fmvnet export --sensor ...) or the sensor's profile (sensor_profile)"
        )


def _kind(lut: np.ndarray) -> str:
    rows = np.arange(lut.size)
    if np.array_equal(lut, rows):
        return "top-first"
    if np.array_equal(lut, rows[::-1]):
        return "bottom-first"
    return "interleaved"


@dataclass(frozen=True)
class RingOrder:
    """Ring value -> range-image row, top beam in row 0 (the SU++ convention, Eq. (7))."""

    lut: np.ndarray  # (num_rings,) int32 row of each ring value, a permutation of 0..num_rings-1
    kind: str  # "top-first" | "bottom-first" | "interleaved"
    elevations_deg: np.ndarray  # (num_rings,) median elevation of each ring value when learned, NaN without points

    @property
    def num_rings(self) -> int:
        return int(self.lut.size)

    def rows(self, ring_index: np.ndarray, source: str = "scan") -> np.ndarray:
        """(N,) int32 row of each point's ring value; a DataError naming ``source`` for a
        value that has no row."""
        ring_index = np.asarray(ring_index)
        _check_ring_values(ring_index, self.num_rings, source)
        if self.kind == "top-first":  # the values are the rows: no gather on every scan
            return ring_index.astype(np.int32, copy=False)
        rows: np.ndarray = self.lut[ring_index]
        return rows

    def describe(self) -> str:
        """One line for the log, e.g. ``ring order: bottom-first, 32 rings, elevations -25.0..15.0 deg``."""
        measured = self.elevations_deg[np.isfinite(self.elevations_deg)]
        span = f"{measured.min():.1f}..{measured.max():.1f} deg" if measured.size else "unknown"
        return f"ring order: {self.kind}, {self.num_rings} rings, elevations {span}"

    def consistent(self, points: np.ndarray, ring_index: np.ndarray, stride: int = CHECK_STRIDE) -> bool:
        """Whether this order still sorts the rings of a scan by elevation, top row highest (rank
        correlation of row and median elevation <= -:data:`MONOTONIC_RANK_CORRELATION`),
        measured on every ``stride``-th point; rings without points there are not judged.
        False as well for a ring value that has no row."""
        ring_index = np.asarray(ring_index)
        if ring_index.size and (int(ring_index.min()) < 0 or int(ring_index.max()) >= self.num_rings):
            return False
        if stride < 1:
            raise ValueError(f"RingOrder.consistent: stride must be >= 1, got {stride}")
        # Only the medians' order counts, and a median moves by no more than the values it is the
        # median of: approximate ones order as numpy's do wherever no two lie within twice the
        # approximation's error of each other, as real rings (a tenth of a degree apart) do not.
        elevation, finite = _approximate_elevations_deg(points, stride)
        medians = _median_per_ring(elevation, np.asarray(ring_index[::stride], dtype=np.int64), self.num_rings)
        measured = np.sort(medians[np.isfinite(medians)])
        if not (finite and (np.diff(measured) > 2 * ELEVATION_MARGIN_DEG).all()):
            medians = ring_elevations_deg(points, ring_index, self.num_rings, stride)
        by_row = np.empty(self.num_rings)
        by_row[self.lut] = medians
        populated = np.isfinite(by_row)
        return bool(_rank_correlation(np.flatnonzero(populated), by_row[populated]) <= -MONOTONIC_RANK_CORRELATION)


def _rank_correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rank correlation of two equally long sequences (1 for one value or none)."""
    if a.size < 2:
        return 1.0
    ranks_a, ranks_b = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ranks_a, ranks_b)[0, 1])


def _rows_by_elevation(elevations: np.ndarray) -> np.ndarray:
    """Ring value -> row: rings without points first, in ring-value order (a beam with no
    return in the learning scans most likely points at the sky), then the others from the
    highest median elevation down (stable, so equal medians keep ring-value order)."""
    empty = np.isnan(elevations)
    order = np.concatenate((np.flatnonzero(empty), np.flatnonzero(~empty)[np.argsort(-elevations[~empty], kind="stable")]))
    lut = np.empty(elevations.size, dtype=np.int32)
    lut[order] = np.arange(elevations.size, dtype=np.int32)
    return lut


def learn_ring_order(
    points: np.ndarray,
    ring_index: np.ndarray,
    num_rings: int,
    mode: str = "auto",
    source: str = "scan",
    stride: int = LEARN_STRIDE,
) -> RingOrder:
    """The :class:`RingOrder` of a sensor, from the points of one or more scans and their ring
    values (``0..num_rings-1``), measured on every ``stride``-th point; ``source`` names them
    in errors.

    ``mode`` (one of :data:`RING_ORDERS`):

    * ``top_first``: ring value = row (KITTI, RIG, Ouster); ``bottom_first``: reversed (the ROS
      Velodyne drivers, nuScenes). Neither needs the data; its elevations are still measured
      for :meth:`RingOrder.describe`.
    * ``by_elevation``: rows by the median elevation of each ring value's points, highest in
      row 0; ring values without points take the top rows, in ring-value order.
    * ``auto``: ``by_elevation``, except that when the medians of the rings with points fall
      with the ring value (rank correlation <= -:data:`MONOTONIC_RANK_CORRELATION`) it is
      exactly ``top_first``, and when they rise so, exactly ``bottom_first``: then a ring
      without points keeps the row its number says instead of moving to the top, and
      neighbouring rings whose medians swap (parallax near the sensor) keep their rows.

    The learned modes need at least :data:`MIN_POPULATED_FRACTION` of the rings (and two) to
    have points, else a DataError says to pin the order.
    """
    if mode not in RING_ORDERS:
        raise ValueError(f"learn_ring_order: mode {mode!r} is not one of {RING_ORDERS}")
    if num_rings < 1:
        raise ValueError(f"learn_ring_order: num_rings must be >= 1, got {num_rings}")
    ring_index = np.asarray(ring_index)
    if ring_index.shape != (len(points),):
        raise DataError(f"{source}: {ring_index.shape} ring values for {len(points)} points (one per point)")
    _check_ring_values(ring_index, num_rings, source)
    elevations = ring_elevations_deg(points, ring_index, num_rings, stride)
    rows = np.arange(num_rings, dtype=np.int32)
    if mode == "top_first":
        lut = rows
    elif mode == "bottom_first":
        lut = rows[::-1].copy()
    else:
        measured = elevations[np.isfinite(elevations)]
        if measured.size < max(2, MIN_POPULATED_FRACTION * num_rings):
            raise DataError(
                f"{source}: only {measured.size} of {num_rings} rings have points, too few to order the rings "
                f"by elevation (ring_order: {mode}); give scans with returns on most rings, or pin the order "
                f"with ring_order: top_first (ring 0 is the top beam) or bottom_first (ring 0 is the bottom beam)"
            )
        trend = _rank_correlation(np.flatnonzero(np.isfinite(elevations)), measured)
        if mode == "auto" and trend <= -MONOTONIC_RANK_CORRELATION:
            lut = rows
        elif mode == "auto" and trend >= MONOTONIC_RANK_CORRELATION:
            lut = rows[::-1].copy()
        else:
            lut = _rows_by_elevation(elevations)
    return RingOrder(lut=lut, kind=_kind(lut), elevations_deg=elevations)


def top_first_rows(points: np.ndarray, ring_index: np.ndarray, num_rings: int, source: str = "scan") -> np.ndarray:
    """(N,) int32 rows of a scan's stored ring values, top beam in row 0, learned from the scan
    itself (``learn_ring_order`` in ``auto`` mode): what every dataset adapter gives as
    ``Scan.ring_index``, so a model sees the same image whatever the source's numbering."""
    return learn_ring_order(points, ring_index, num_rings, "auto", source).rows(ring_index, source)
