"""Range images built through a :class:`~fmvnet_core.projection.Projection`, KNNI hole filling
(the paper's Alg. 2) and the normalised 6-channel network input (Sec. normalization)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import Normalization
from .projection import EMPTY, Projection
from .readers import DataError

#: Channels of :func:`network_input`, in order: those of :attr:`RangeImage.values`, then the mask.
INPUT_CHANNELS = ("range", "x", "y", "z", "intensity", "mask")
KNNI_VARIANTS = ("A", "B", "C")


@dataclass(frozen=True)
class RangeImage:
    """A (5, H, W) range image with its masks and, for training / evaluation, pixel labels."""

    values: np.ndarray  # (5, H, W) float32 range, x, y, z, intensity; 0 where empty
    mask: np.ndarray  # (H, W) bool: the pixel holds a value (a point's, or one KNNI filled in)
    filled: np.ndarray  # (H, W) bool: the value was filled in by KNNI
    labels: np.ndarray | None  # (H, W) uint16 train ids (0 = ignored / empty), or None

    @property
    def height(self) -> int:
        return int(self.values.shape[1])

    @property
    def width(self) -> int:
        return int(self.values.shape[2])


def build_range_image(
    points: np.ndarray,
    projection: Projection,
    labels: np.ndarray | None = None,
) -> RangeImage:
    """Write each pixel's owning point (the LUT's pixel -> point) into a 5-channel image.

    ``labels`` are per-point train ids (convert raw dataset labels with
    ``ClassMap.to_train`` first); empty pixels get label 0.
    """
    num_points = projection.num_points
    if points.ndim != 2 or points.shape[0] != num_points or points.shape[1] < 4:
        raise DataError(
            f"build_range_image: points have shape {points.shape}, the projection is of "
            f"{num_points} points with x, y, z, intensity each"
        )
    height, width = projection.height, projection.width
    # Each channel is gathered from a contiguous per-point column with a zero "point" at its
    # end, which EMPTY (-1) wraps to, so empty pixels come out 0. Five 1-D takes with intp
    # indices in "wrap" mode (no bounds checks) are ~2.5x faster than one (5, N) take along
    # axis 1 of a transposed copy (1.1 vs 2.9 ms at 64x2048 on the real scans).
    owner = projection.pixel_point.reshape(-1).astype(np.intp)
    values = np.empty((5, owner.size), dtype=np.float32)
    column = np.empty(num_points + 1, dtype=np.float32)
    column[num_points] = 0.0
    for channel, source in enumerate((projection.point_range, *(points[:, c] for c in range(4)))):
        column[:num_points] = source
        np.take(column, owner, out=values[channel], mode="wrap")
    mask = (owner != EMPTY).reshape(height, width)

    pixel_labels = None
    if labels is not None:
        labels = np.asarray(labels)
        if labels.shape != (num_points,):
            raise DataError(f"build_range_image: {labels.shape} labels for {num_points} points")
        if labels.size and (int(labels.max()) > np.iinfo(np.uint16).max or int(labels.min()) < 0):
            raise DataError(
                "build_range_image: labels outside 0..65535; pass train ids, not raw labels "
                "with instance bits (ClassMap.to_train)"
            )
        point_labels = np.zeros(num_points + 1, dtype=np.uint16)
        point_labels[:num_points] = labels
        pixel_labels = np.take(point_labels, owner, mode="wrap").reshape(height, width)

    return RangeImage(
        values=values.reshape(5, height, width),
        mask=mask,
        filled=np.zeros((height, width), dtype=bool),
        labels=pixel_labels,
    )


def knni(image: RangeImage, window: int = 3, variant: str = "A", *, inplace: bool = False) -> RangeImage:
    """Range-dependent K-nearest neighbour interpolation, Alg. 2 (KNNI-A/B/C, sec:model_on_knni).

    Every empty pixel looks at the ``window - 1`` pixels of its own row at offsets
    ``-(K//2) .. K//2`` (not 0), the row wrapping around because azimuth is circular. Only
    pixels that held a value *before* KNNI are candidates. Offsets are visited left to right and
    a candidate replaces the current choice only if its range is strictly smaller (Alg. 2 line
    13), so on equal ranges the leftmost neighbour wins (Fig. rdknni: ``r_p3 <= r_p5`` -> p3).

    * ``"A"``: copy all values and the label of the nearest valid neighbour (the paper's KNNI).
    * ``"B"``: the mean of the valid neighbours' values, the label of the nearest.
    * ``"C"``: as A, but label 0 (ignored) where the valid neighbours' labels differ.

    ``inplace=True`` writes into ``image``'s arrays instead of copies (the pipeline does: it
    never looks at the unfilled image again).
    """
    if window < 3 or window % 2 == 0:
        raise ValueError(f"knni: window must be an odd number >= 3, got {window}")
    if variant not in KNNI_VARIANTS:
        raise ValueError(f"knni: unknown variant {variant!r}; expected one of {', '.join(KNNI_VARIANTS)}")
    width = image.width
    mask_flat = image.mask.reshape(-1)
    values_flat = image.values.reshape(5, -1)
    range_flat = values_flat[0]
    labels_flat = image.labels.reshape(-1) if image.labels is not None else None
    empty = np.flatnonzero(~mask_flat).astype(np.int32)
    column = empty % np.int32(width)
    row_start = empty - column

    nearest = np.full(empty.shape, -1, dtype=np.int32)
    nearest_range = np.full(empty.shape, np.inf, dtype=np.float32)
    if variant == "B":
        value_sum = np.zeros((5, empty.size), dtype=np.float32)
        count = np.zeros(empty.size, dtype=np.int32)
    track_disagreement = variant == "C" and labels_flat is not None
    if track_disagreement:
        first_label = np.zeros(empty.size, dtype=np.uint16)
        seen = np.zeros(empty.size, dtype=bool)
        labels_differ = np.zeros(empty.size, dtype=bool)

    half = window // 2
    for offset in range(-half, half + 1):
        if offset == 0:
            continue
        neighbour = column + np.int32(offset)
        neighbour %= np.int32(width)
        neighbour += row_start
        valid = mask_flat[neighbour]
        neighbour_range = range_flat[neighbour]
        closer = neighbour_range < nearest_range
        closer &= valid
        np.copyto(nearest, neighbour, where=closer)
        np.copyto(nearest_range, neighbour_range, where=closer)
        if variant == "B":
            value_sum += np.take(values_flat, neighbour, axis=1) * valid
            count += valid
        if track_disagreement:
            neighbour_label = labels_flat[neighbour]
            labels_differ |= valid & seen & (neighbour_label != first_label)
            first_label = np.where(valid & ~seen, neighbour_label, first_label)
            seen |= valid

    found = nearest >= 0
    targets = empty[found]
    sources = nearest[found]
    if variant == "B":
        new_values = value_sum[:, found] / count[found]
    else:
        new_values = np.take(values_flat, sources, axis=1)
    new_labels = None
    if labels_flat is not None:
        new_labels = labels_flat[sources]
        if track_disagreement:
            new_labels[labels_differ[found]] = 0

    if inplace:
        values, mask, filled, labels = image.values, image.mask, image.filled, image.labels
    else:
        values, mask, filled = image.values.copy(), image.mask.copy(), image.filled.copy()
        labels = image.labels.copy() if image.labels is not None else None
    out_flat = values.reshape(5, -1)
    for channel in range(5):
        out_flat[channel, targets] = new_values[channel]
    mask.reshape(-1)[targets] = True
    filled.reshape(-1)[targets] = True
    if labels is not None:
        labels.reshape(-1)[targets] = new_labels
    return RangeImage(values=values, mask=mask, filled=filled, labels=labels)


def network_input(image: RangeImage, normalization: Normalization) -> np.ndarray:
    """The (6, H, W) float32 model input: 5 channels ``(value - mean) / std``, 0 where the pixel
    is empty, then the mask as 0 / 1 (Sec. normalization; RangeNet++ input convention)."""
    height, width = image.height, image.width
    means = np.asarray(normalization.means, dtype=np.float32).reshape(5, 1, 1)
    inv_stds = (1.0 / np.asarray(normalization.stds, dtype=np.float32)).reshape(5, 1, 1)
    tensor = np.empty((len(INPUT_CHANNELS), height, width), dtype=np.float32)
    channels = tensor[:5]
    np.subtract(image.values, means, out=channels)
    np.multiply(channels, inv_stds, out=channels)
    np.copyto(tensor[5], image.mask)
    np.multiply(channels, tensor[5], out=channels)
    return tensor
