"""Point-level augmentation, applied before projection (Sec. VII: random scaling,
horizontal flip, rotation, PolarMix, LaserMix).

Every function maps a :class:`LabelledPoints` to a new one; each point keeps its label and ring
index through every transform (mixing carries them along with the points), so the range image
built afterwards stays consistent with its labels. Ring indices must therefore be known
*before* augmenting: RIG (Alg. 1) reads rings off the sensor order, which mixing and rotation
destroy. All randomness comes from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ..scan.lie import so3_exp


@dataclass(frozen=True)
class LabelledPoints:
    points: np.ndarray  # (N, 4) float32 x, y, z, intensity
    labels: np.ndarray  # (N,) uint16 train ids
    ring_index: np.ndarray | None  # (N,) int32, or None where the setting does not use rings

    def take(self, index: np.ndarray) -> LabelledPoints:
        ring = self.ring_index[index] if self.ring_index is not None else None
        return LabelledPoints(self.points[index], self.labels[index], ring)

    def concat(self, other: LabelledPoints) -> LabelledPoints:
        if (self.ring_index is None) != (other.ring_index is None):
            raise ValueError("cannot mix a scan that has ring indices with one that has none")
        ring = None if self.ring_index is None else np.concatenate([self.ring_index, other.ring_index])
        return LabelledPoints(
            np.concatenate([self.points, other.points]), np.concatenate([self.labels, other.labels]), ring
        )


def _with_xyz(scan: LabelledPoints, xyz: np.ndarray) -> LabelledPoints:
    points = scan.points.copy()
    points[:, :3] = xyz
    return LabelledPoints(points, scan.labels, scan.ring_index)


def _rotate_z(xyz: np.ndarray, angle: float) -> np.ndarray:
    return xyz @ so3_exp(np.array([0.0, 0.0, angle])).astype(np.float32).T


def random_scaling(scan: LabelledPoints, rng: np.random.Generator, low: float = 0.95, high: float = 1.05) -> LabelledPoints:
    """Scale x, y, z by one factor drawn uniformly from [low, high]."""
    return _with_xyz(scan, scan.points[:, :3] * np.float32(rng.uniform(low, high)))


def random_flip(scan: LabelledPoints, rng: np.random.Generator, probability: float = 0.5) -> LabelledPoints:
    """Mirror the scan left-right (y -> -y) with the given probability."""
    if rng.random() >= probability:
        return scan
    xyz = scan.points[:, :3].copy()
    xyz[:, 1] *= -1.0
    return _with_xyz(scan, xyz)


def random_rotation(scan: LabelledPoints, rng: np.random.Generator) -> LabelledPoints:
    """Rotate about the sensor's z axis by an angle drawn uniformly from [0, 2 pi)."""
    return _with_xyz(scan, _rotate_z(scan.points[:, :3], rng.uniform(0.0, 2.0 * np.pi)))


def polarmix(
    scan: LabelledPoints,
    other: LabelledPoints,
    rng: np.random.Generator,
    instance_classes: np.ndarray,
    copies: int = 3,
) -> LabelledPoints:
    """PolarMix (Xiao et al., NeurIPS 2022): scene-level swap plus instance-level rotate-pasting.

    Swap: the points of ``scan`` whose azimuth lies in a random half-turn sector are replaced by
    the points of ``other`` in the same sector. Paste: the points of ``other`` whose label is one
    of ``instance_classes`` are added ``copies`` times, rotated about z by random angles drawn in
    equal sub-ranges of a full turn.
    """
    start = rng.uniform(-np.pi, np.pi)

    def in_sector(xyz: np.ndarray) -> np.ndarray:
        offset = np.mod(np.arctan2(xyz[:, 1], xyz[:, 0]) - start, 2.0 * np.pi)
        return offset < np.pi

    mixed = scan.take(~in_sector(scan.points)).concat(other.take(in_sector(other.points)))
    instances = other.take(np.isin(other.labels, instance_classes))
    if len(instances.labels) == 0:
        return mixed
    for k in range(copies):
        angle = (rng.random() + k) * 2.0 * np.pi / copies
        mixed = mixed.concat(_with_xyz(instances, _rotate_z(instances.points[:, :3], angle)))
    return mixed


def lasermix(
    scan: LabelledPoints,
    other: LabelledPoints,
    rng: np.random.Generator,
    num_areas: tuple[int, ...] = (3, 4, 5, 6),
) -> LabelledPoints:
    """LaserMix (Kong et al., CVPR 2023): split both scans into bands of inclination angle and
    take the even bands from ``scan`` and the odd ones from ``other``.

    The band edges divide evenly the inclination range covered by the two scans together, so no
    point falls outside every band.
    """

    def pitch(points: np.ndarray) -> np.ndarray:
        return np.arctan2(points[:, 2], np.hypot(points[:, 0], points[:, 1]))

    pitch_a, pitch_b = pitch(scan.points), pitch(other.points)
    low = min(pitch_a.min(), pitch_b.min())
    high = max(pitch_a.max(), pitch_b.max())
    areas = int(rng.choice(num_areas))
    edges = np.linspace(low, high, areas + 1)[1:-1]
    band_a, band_b = np.searchsorted(edges, pitch_a), np.searchsorted(edges, pitch_b)
    return scan.take(band_a % 2 == 0).concat(other.take(band_b % 2 == 1))


@dataclass(frozen=True)
class AugmentConfig:
    """Which augmentations run, with what parameters (``augment:`` of a training config)."""

    scaling: tuple[float, float] | None = (0.95, 1.05)
    flip: float = 0.5  # probability
    rotation: bool = True
    polarmix: float = 0.5  # probability that a sample is PolarMix-ed with another one
    lasermix: float = 0.5  # probability that a sample is LaserMix-ed with another one
    polarmix_classes: tuple[str, ...] = field(default_factory=tuple)  # class names pasted as instances

    def __post_init__(self) -> None:
        # Named as a training config's keys; polarmix_classes are checked against the dataset there.
        if self.scaling is not None and not 0 < self.scaling[0] <= self.scaling[1]:
            raise ConfigError(f"training config: augment.scaling must be [low, high] with 0 < low <= high, "
                              f"got {list(self.scaling)!r}")
        for key in ("flip", "polarmix", "lasermix"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise ConfigError(f"training config: augment.{key} must be a probability in [0, 1], got {getattr(self, key)!r}")


def augment(
    scan: LabelledPoints,
    rng: np.random.Generator,
    config: AugmentConfig,
    draw_other: Callable[[], LabelledPoints],
    instance_classes: np.ndarray,
) -> LabelledPoints:
    """The training-time chain: mixing (with scans from ``draw_other()``), then the rigid transforms."""
    if config.polarmix > 0 and rng.random() < config.polarmix:
        scan = polarmix(scan, draw_other(), rng, instance_classes)
    if config.lasermix > 0 and rng.random() < config.lasermix:
        scan = lasermix(scan, draw_other(), rng)
    if config.rotation:
        scan = random_rotation(scan, rng)
    if config.flip > 0:
        scan = random_flip(scan, rng, config.flip)
    if config.scaling is not None:
        scan = random_scaling(scan, rng, *config.scaling)
    return scan
