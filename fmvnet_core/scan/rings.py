"""Ring Indices Generation (RIG, the paper's Alg. 1) for scans stored in sensor order.

KITTI / SemanticKITTI scans carry no ring field, but their points are stored laser by laser,
each laser's points by increasing azimuth from about 0 deg to 360 deg. A new ring therefore
starts wherever the azimuth falls back by a large amount.

Alg. 1 as printed keeps a point on the current ring only if ``theta_i >= theta_{i-1}`` *and*
``|theta_i - theta_{i-1}| <= t``. Read literally, that starts a new ring at every small backward
step, and real scans have hundreds of them (sequence 00 scan 000000: 376 backward steps of
at most 7 deg besides the 63 wraps). Such a reading contradicts the paper's own assumption (2)
("partial unordered points from the same laser are assigned to the same ring number") and
its result of 64 rings, so this module implements the stated intent: a new ring starts
where the azimuth *drops* by more than ``t``. Forward gaps (occlusions, up to ~70 deg in
sequence 00) stay on the ring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DataError
from ..support.compiled import kernel

#: Backward azimuth step (deg) that starts a new ring. Within a ring the largest backward step
#: seen in sequence 00 is 7 deg; between rings the drop is ~340 deg (last point -> first point).
DEFAULT_THRESHOLD_DEG = 45.0

@dataclass(frozen=True)
class RingReport:
    """The outcome of RIG on one scan and the paper's two validation rules."""

    ring_index: np.ndarray  # (N,) int32, 0 = first laser in storage order
    num_rings: int
    max_ring_points: int
    fixed_up_points: int  # trailing points folded into the last ring (the paper's fix-up)
    azimuth: np.ndarray  # (N,) float32 azimuth_deg(points), for reuse by SU++

    def problems(self, max_rings: int, max_ring_points: int) -> list[str]:
        """The validation rules of Sec. ``LiDAR Ring Index`` that this scan breaks."""
        problems = []
        if self.num_rings > max_rings:
            problems.append(f"{self.num_rings} rings, the sensor has {max_rings}")
        if self.max_ring_points > max_ring_points:
            problems.append(
                f"a ring holds {self.max_ring_points} points, more than {max_ring_points}"
            )
        return problems


_DEGREES_PER_RADIAN = np.float32(180.0 / np.pi)
_FULL_TURN = np.float32(360.0)


@kernel
def _to_degrees(theta: np.ndarray) -> None:
    """In place: arctan2's (-pi, pi] radians -> [0, 360) degrees, float32 like numpy would."""
    for i in range(theta.shape[0]):
        degrees = theta[i] * _DEGREES_PER_RADIAN
        if degrees < 0:
            degrees += _FULL_TURN
        # arctan2 of a tiny negative y can round to exactly 360 after the shift.
        if degrees >= _FULL_TURN:
            degrees = np.float32(0.0)
        theta[i] = degrees


def azimuth_deg(points: np.ndarray) -> np.ndarray:
    """Horizontal angle in [0, 360) degrees (Alg. 1 lines 1-4), float32."""
    # numpy's arctan2 is SIMD; the conversion is one compiled pass instead of three.
    theta: np.ndarray = np.arctan2(points[:, 1], points[:, 0]).astype(np.float32, copy=False)
    _to_degrees(theta)
    return theta


@kernel
def _rings_from_drops(theta: np.ndarray, threshold: np.float32) -> tuple[np.ndarray, int]:
    """(ring index of every point, points on the longest ring): a new ring starts wherever the
    azimuth drops by more than ``threshold`` from one point to the next. One pass; numpy needs
    five (differences, comparison, boundaries, lengths, repeat) and their temporaries."""
    ring = np.empty(theta.shape[0], dtype=np.int32)
    current, ring_start, longest = 0, 0, 0
    for i in range(theta.shape[0]):
        if i > 0 and theta[i - 1] - theta[i] > threshold:
            longest = max(longest, i - ring_start)
            current += 1
            ring_start = i
        ring[i] = current
    return ring, max(longest, theta.shape[0] - ring_start)


def ring_indices(
    points: np.ndarray,
    max_rings: int = 64,
    threshold_deg: float = DEFAULT_THRESHOLD_DEG,
) -> RingReport:
    """Alg. 1 (RIG), compiled: a ring index for every point of a scan in sensor order.

    The paper's fix-up: when the last ring boundaries fall within the final points of the
    scan and would push the count past ``max_rings`` (scan 002698 of sequence 13, whose last
    point has azimuth 0), those trailing points are put on the last ring. A scan that needs
    more than that is reported by :meth:`RingReport.problems`, not silently clamped.
    """
    if len(points) == 0:
        raise DataError("ring_indices: the scan has no points")
    theta = azimuth_deg(points)
    ring, max_ring_points = _rings_from_drops(theta, np.float32(threshold_deg))

    fixed_up = 0
    if ring[-1] >= max_rings:
        # Only a short tail (fewer than 1% of one ring's points) counts as the paper's
        # last-point noise; anything longer is a real RIG failure left for problems().
        first_excess = int(np.searchsorted(ring, max_rings))
        tail = len(points) - first_excess
        if tail <= max(1, len(points) // (100 * max_rings)):
            ring[first_excess:] = max_rings - 1
            fixed_up = tail
            max_ring_points = int(np.bincount(ring).max())
    return RingReport(
        ring_index=ring,
        num_rings=int(ring[-1]) + 1,
        max_ring_points=int(max_ring_points),
        fixed_up_points=fixed_up,
        azimuth=theta,
    )


def checked_ring_indices(
    points: np.ndarray, max_rings: int, max_ring_points: int, source: str = "scan"
) -> RingReport:
    """:func:`ring_indices`, or a :class:`DataError` naming ``source`` when the scan breaks one
    of the paper's validation rules (:meth:`RingReport.problems`)."""
    report = ring_indices(points, max_rings=max_rings)
    problems = report.problems(max_rings, max_ring_points)
    if problems:
        raise DataError(f"{source}: RIG failed ({'; '.join(problems)}); is the scan in sensor order?")
    return report
