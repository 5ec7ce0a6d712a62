"""Range images built through a :class:`~fmvnet_core.projection.Projection`, KNNI hole filling
(the paper's Alg. 2) and the normalised 6-channel network input (Sec. normalization)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .compiled import kernel
from .config import Normalization
from .projection import EMPTY, Projection
from .readers import DataError

#: Channels of :func:`network_input`, in order: those of :attr:`RangeImage.values`, then the mask.
INPUT_CHANNELS = ("range", "x", "y", "z", "intensity", "mask")
KNNI_VARIANTS = ("A", "B", "C")
# The variants as the KNNI kernel sees them (numba compiles module-level ints in as constants).
_VARIANT_B = KNNI_VARIANTS.index("B")
_VARIANT_C = KNNI_VARIANTS.index("C")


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


@kernel
def _gather(points: np.ndarray, point_range: np.ndarray, pixel_point: np.ndarray, values: np.ndarray) -> None:
    """values[:, p] = (range, x, y, z, intensity) of the point owning pixel p, 0 where empty."""
    for pixel in range(pixel_point.shape[0]):
        point = pixel_point[pixel]
        if point == EMPTY:
            for channel in range(5):
                values[channel, pixel] = 0.0
        else:
            values[0, pixel] = point_range[point]
            for channel in range(4):
                values[channel + 1, pixel] = points[point, channel]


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
    owner = projection.pixel_point.reshape(-1)
    values = np.empty((5, owner.size), dtype=np.float32)
    _gather(np.asarray(points, dtype=np.float32), projection.point_range, owner, values)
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
        # A zero label "point" at the end, which EMPTY (-1) wraps to: empty pixels get 0.
        point_labels = np.zeros(num_points + 1, dtype=np.uint16)
        point_labels[:num_points] = labels
        pixel_labels = np.take(point_labels, owner.astype(np.intp), mode="wrap").reshape(height, width)

    return RangeImage(
        values=values.reshape(5, height, width),
        mask=mask,
        filled=np.zeros((height, width), dtype=bool),
        labels=pixel_labels,
    )


@kernel
def _knni(
    values: np.ndarray, mask: np.ndarray, labels: np.ndarray, filled: np.ndarray, width: int, half: int, variant: int
) -> None:
    """Alg. 2 over flat (5, H*W) values / (H*W,) mask, labels, filled, in place.

    Candidates are the pixels that held a value before KNNI (``mask``, left unchanged here),
    so values written into empty pixels are never read back as neighbours. ``variant`` is the
    index in KNNI_VARIANTS; ``labels`` may be empty (no labels).
    """
    has_labels = labels.shape[0] > 0
    sums = np.zeros(5, dtype=np.float32)
    for row_start in range(0, mask.shape[0], width):
        for column in range(width):
            pixel = row_start + column
            if mask[pixel]:
                continue
            nearest = -1
            nearest_range = np.inf
            count = 0
            sums[:] = 0.0
            first_label = 0
            labels_differ = False
            for offset in range(-half, half + 1):
                if offset == 0:
                    continue
                # The row wraps around (azimuth is circular); no modulo: it is a division.
                neighbour_column = column + offset
                if neighbour_column < 0:
                    neighbour_column += width
                elif neighbour_column >= width:
                    neighbour_column -= width
                neighbour = row_start + neighbour_column
                if not mask[neighbour]:
                    continue
                # Strictly closer: on equal ranges the leftmost neighbour stays (Alg. 2 line 13).
                if values[0, neighbour] < nearest_range:
                    nearest = neighbour
                    nearest_range = values[0, neighbour]
                if variant == _VARIANT_B:
                    for channel in range(5):
                        sums[channel] += values[channel, neighbour]
                elif variant == _VARIANT_C and has_labels:
                    if count > 0 and labels[neighbour] != first_label:
                        labels_differ = True
                    if count == 0:
                        first_label = labels[neighbour]
                count += 1
            if nearest < 0:
                continue
            for channel in range(5):
                values[channel, pixel] = sums[channel] / count if variant == _VARIANT_B else values[channel, nearest]
            if has_labels:
                labels[pixel] = 0 if labels_differ else labels[nearest]
            filled[pixel] = True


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
    if window // 2 > image.width:
        raise ValueError(f"knni: window {window} is wider than the image ({image.width} columns)")
    if inplace:
        values, mask, filled, labels = image.values, image.mask, image.filled, image.labels
    else:
        values, mask, filled = image.values.copy(), image.mask.copy(), image.filled.copy()
        labels = image.labels.copy() if image.labels is not None else None
    flat_labels = labels.reshape(-1) if labels is not None else np.zeros(0, dtype=np.uint16)
    flat_mask = mask.reshape(-1)
    flat_filled = filled.reshape(-1)
    _knni(values.reshape(5, -1), flat_mask, flat_labels, flat_filled, image.width, window // 2,
          KNNI_VARIANTS.index(variant))
    flat_mask |= flat_filled
    return RangeImage(values=values, mask=mask, filled=filled, labels=labels)


@kernel
def _normalised(
    values: np.ndarray, mask: np.ndarray, means: np.ndarray, inv_stds: np.ndarray, tensor: np.ndarray
) -> None:
    # Channel by channel: each inner loop runs over contiguous rows and compiles to SIMD.
    for pixel in range(mask.shape[0]):
        tensor[5, pixel] = mask[pixel]
    for channel in range(5):
        mean, inv_std = means[channel], inv_stds[channel]
        for pixel in range(mask.shape[0]):
            tensor[channel, pixel] = (values[channel, pixel] - mean) * inv_std * tensor[5, pixel]


def network_input(image: RangeImage, normalization: Normalization) -> np.ndarray:
    """The (6, H, W) float32 model input: 5 channels ``(value - mean) / std``, 0 where the pixel
    is empty, then the mask as 0 / 1 (Sec. normalization; RangeNet++ input convention)."""
    tensor = np.empty((len(INPUT_CHANNELS), image.height, image.width), dtype=np.float32)
    _normalised(
        image.values.reshape(5, -1),
        image.mask.reshape(-1),
        np.asarray(normalization.means, dtype=np.float32),
        (1.0 / np.asarray(normalization.stds, dtype=np.float64)).astype(np.float32),
        tensor.reshape(len(INPUT_CHANNELS), -1),
    )
    return tensor
