"""Range images built through a :class:`~fmvnet_core.projection.projection.Projection`, KNNI hole filling
(the paper's Alg. 2) and the normalised 6-channel network input (Sec. normalization).

KNNI works on the LUT (:func:`knni_fill`: which pixel each empty pixel copies), so that the
pipeline gathers the network input straight from the points in one pass
(:func:`network_input`); :class:`RangeImage` (:func:`build_range_image`, :func:`knni`) is the
raw 5-channel image for viewing, statistics and tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from ..config import Normalization
from ..errors import DataError, check_odd_window
from ..support.compiled import kernel
from .projection import EMPTY, Projection

#: Channels of :func:`network_input`, in order: those of :attr:`RangeImage.values`, then the mask.
INPUT_CHANNELS = ("range", "x", "y", "z", "intensity", "mask")
#: The KNNI variants of Sec. VII-C (A: Alg. 2 as given; :func:`knni_fill` says what B and C change).
KnniVariant = Literal["A", "B", "C"]
KNNI_VARIANTS: tuple[str, ...] = get_args(KnniVariant)
# Variant C as the KNNI kernel sees it (numba compiles module-level ints in as constants).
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
def _gather(
    points: np.ndarray,
    point_range: np.ndarray,
    pixel_point: np.ndarray,
    source: np.ndarray,
    shift: np.ndarray,
    scale: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    range_image: np.ndarray,
    channels: np.ndarray,
) -> None:
    """Per pixel p, write the point it shows: its owner ``pixel_point[p]`` or, where it has
    none, the owner of the pixel KNNI chose (``source[p]``, if ``source`` is not empty).

    ``range_image[p]`` = that point's range; ``channels`` (6, H*W), the INPUT_CHANNELS:
    ``(min(max(value, low[c]), high[c]) - shift[c]) * scale[c]`` of its (range, x, y, z,
    intensity), then 1 (the mask); all 0 where p shows no point.
    """
    has_source = source.shape[0] > 0
    # One 1-D view per channel and the factors as scalars: 2-D indexing, and array reads that
    # the compiler must repeat after every store in case the arrays alias, cost 20 % more.
    range_out, x_out, y_out, z_out, intensity_out, mask_out = (
        channels[0], channels[1], channels[2], channels[3], channels[4], channels[5]
    )
    shift_r, shift_x, shift_y, shift_z, shift_i = shift[0], shift[1], shift[2], shift[3], shift[4]
    scale_r, scale_x, scale_y, scale_z, scale_i = scale[0], scale[1], scale[2], scale[3], scale[4]
    low_r, low_x, low_y, low_z, low_i = low[0], low[1], low[2], low[3], low[4]
    high_r, high_x, high_y, high_z, high_i = high[0], high[1], high[2], high[3], high[4]
    for pixel in range(pixel_point.shape[0]):
        point = pixel_point[pixel]
        if point == EMPTY and has_source:
            point = source[pixel]
            if point != EMPTY:
                point = pixel_point[point]
        if point == EMPTY:
            range_image[pixel] = 0.0
            range_out[pixel] = x_out[pixel] = y_out[pixel] = z_out[pixel] = 0.0
            intensity_out[pixel] = mask_out[pixel] = 0.0
            continue
        distance = point_range[point]
        range_image[pixel] = distance
        range_out[pixel] = (min(max(distance, low_r), high_r) - shift_r) * scale_r
        x_out[pixel] = (min(max(points[point, 0], low_x), high_x) - shift_x) * scale_x
        y_out[pixel] = (min(max(points[point, 1], low_y), high_y) - shift_y) * scale_y
        z_out[pixel] = (min(max(points[point, 2], low_z), high_z) - shift_z) * scale_z
        intensity_out[pixel] = (min(max(points[point, 3], low_i), high_i) - shift_i) * scale_i
        mask_out[pixel] = 1.0


_NO_SOURCE = np.zeros(0, dtype=np.int32)


def _channel_limits(limits: tuple[tuple[float, float], ...] | None) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 (5,) of the five value channels; unbounded without limits."""
    if limits is None:
        unbounded = np.full(5, np.inf, dtype=np.float32)
        return -unbounded, unbounded
    low, high = np.asarray(limits, dtype=np.float32).T
    return np.ascontiguousarray(low), np.ascontiguousarray(high)


def _checked_points(points: np.ndarray, projection: Projection, who: str) -> np.ndarray:
    if points.ndim != 2 or points.shape[0] != projection.num_points or points.shape[1] < 4:
        raise DataError(
            f"{who}: points have shape {points.shape}, the projection is of "
            f"{projection.num_points} points with x, y, z, intensity each"
        )
    return np.asarray(points, dtype=np.float32)


def pixel_labels(projection: Projection, labels: np.ndarray) -> np.ndarray:
    """(H, W) uint16: each pixel's owning point's label (per-point train ids; convert raw dataset
    labels with ``ClassMap.to_train`` first), 0 where the pixel is empty."""
    num_points = projection.num_points
    labels = np.asarray(labels)
    if labels.shape != (num_points,):
        raise DataError(f"pixel_labels: {labels.shape} labels for {num_points} points")
    if labels.size and (int(labels.max()) > np.iinfo(np.uint16).max or int(labels.min()) < 0):
        raise DataError(
            "pixel_labels: labels outside 0..65535; pass train ids, not raw labels "
            "with instance bits (ClassMap.to_train)"
        )
    # A zero label "point" at the end, which EMPTY (-1) wraps to: empty pixels get 0.
    point_labels = np.zeros(num_points + 1, dtype=np.uint16)
    point_labels[:num_points] = labels
    owner = projection.pixel_point.reshape(-1).astype(np.intp)
    return np.take(point_labels, owner, mode="wrap").reshape(projection.height, projection.width)


def build_range_image(
    points: np.ndarray,
    projection: Projection,
    labels: np.ndarray | None = None,
) -> RangeImage:
    """Write each pixel's owning point (the LUT's pixel -> point) into a 5-channel image;
    ``labels`` (per-point train ids) become :func:`pixel_labels`."""
    points = _checked_points(points, projection, "build_range_image")
    height, width = projection.height, projection.width
    # The raw values are the network's channels unshifted and unscaled; the 6th is the mask.
    channels = np.empty((len(INPUT_CHANNELS), height * width), dtype=np.float32)
    _gather(points, projection.point_range, projection.pixel_point.reshape(-1), _NO_SOURCE,
            np.zeros(5, np.float32), np.ones(5, np.float32), *_channel_limits(None), channels[0], channels)
    return RangeImage(
        values=channels[:5].reshape(5, height, width),
        mask=channels[5].reshape(height, width) != 0,
        filled=np.zeros((height, width), dtype=bool),
        labels=None if labels is None else pixel_labels(projection, labels),
    )


@kernel
def _row_neighbour(row_start: int, column: int, offset: int, width: int) -> int:
    # The row wraps around (azimuth is circular); no modulo: it is a division.
    neighbour_column = column + offset
    if neighbour_column < 0:
        neighbour_column += width
    elif neighbour_column >= width:
        neighbour_column -= width
    return row_start + neighbour_column


@kernel
def _knni(
    point_range: np.ndarray,
    pixel_point: np.ndarray,
    labels: np.ndarray,
    width: int,
    half: int,
    variant: int,
    source: np.ndarray,
    filled: np.ndarray,
) -> None:
    """Alg. 2 over a flat (H*W,) pixel -> point map: for every empty pixel, the neighbour pixel
    with the nearest-range point (``source``, EMPTY if none; owned pixels are not written) and
    ``filled``; ``labels`` (may be empty) of filled pixels in place.

    Candidates are owned pixels only, so filled pixels are never read back as neighbours.
    ``variant`` is the index in KNNI_VARIANTS (B's means are :func:`_neighbour_means`).
    """
    has_labels = labels.shape[0] > 0
    for row_start in range(0, pixel_point.shape[0], width):
        for column in range(width):
            pixel = row_start + column
            if pixel_point[pixel] != EMPTY:
                filled[pixel] = False
                continue
            nearest = EMPTY
            nearest_range = np.inf
            count = 0
            first_label = 0
            labels_differ = False
            for offset in range(-half, half + 1):
                if offset == 0:
                    continue
                neighbour = _row_neighbour(row_start, column, offset, width)
                point = pixel_point[neighbour]
                if point == EMPTY:
                    continue
                # Strictly closer: on equal ranges the leftmost neighbour stays (Alg. 2 line 13).
                if point_range[point] < nearest_range:
                    nearest = neighbour
                    nearest_range = point_range[point]
                if variant == _VARIANT_C and has_labels:
                    if count > 0 and labels[neighbour] != first_label:
                        labels_differ = True
                    if count == 0:
                        first_label = labels[neighbour]
                count += 1
            source[pixel] = nearest
            filled[pixel] = nearest != EMPTY
            if nearest != EMPTY and has_labels:
                labels[pixel] = 0 if labels_differ else labels[nearest]


@kernel
def _neighbour_means(values: np.ndarray, filled: np.ndarray, owned: np.ndarray, width: int, half: int) -> None:
    """KNNI-B: each filled pixel's values become the mean over its owned row neighbours."""
    for pixel in range(filled.shape[0]):
        if not filled[pixel]:
            continue
        row_start = pixel - pixel % width
        column = pixel - row_start
        count = 0
        for channel in range(values.shape[0]):
            values[channel, pixel] = 0.0
        for offset in range(-half, half + 1):
            neighbour = _row_neighbour(row_start, column, offset, width)
            if offset != 0 and owned[neighbour]:
                count += 1
                for channel in range(values.shape[0]):
                    values[channel, pixel] += values[channel, neighbour]
        for channel in range(values.shape[0]):
            values[channel, pixel] /= count


def _check_knni(window: int, variant: str, width: int) -> None:
    check_odd_window("knni", window, minimum=3)
    if variant not in KNNI_VARIANTS:
        raise ValueError(f"knni: unknown variant {variant!r}; expected one of {', '.join(KNNI_VARIANTS)}")
    if window // 2 > width:
        raise ValueError(f"knni: window {window} is wider than the image ({width} columns)")


@dataclass(frozen=True)
class KnniFill:
    """Alg. 2's outcome on one LUT (:func:`knni_fill`): which pixel each empty pixel copies."""

    source: np.ndarray  # (H, W) int32 flat pixel an empty pixel copies, EMPTY: none; undefined where owned
    filled: np.ndarray  # (H, W) bool: the pixel was empty and has a source
    pixel_point: np.ndarray  # (H, W) the LUT's pixel -> point it was found on (owners: the candidates)
    window: int
    variant: str

    def average(self, values: np.ndarray) -> None:
        """Variant B only, in place: each filled pixel of the (C, H, W) ``values`` becomes the
        mean of its owned row neighbours in the window; A and C keep the source's values."""
        if self.variant != "B":
            return
        channels, _, width = values.shape
        owned = self.pixel_point.reshape(-1) != EMPTY
        _neighbour_means(values.reshape(channels, -1), self.filled.reshape(-1), owned, width, self.window // 2)


def knni_fill(
    projection: Projection, window: int = 3, variant: str = "A", labels: np.ndarray | None = None
) -> KnniFill:
    """Range-dependent K-nearest neighbour interpolation, Alg. 2, on the LUT: which pixel each
    empty pixel takes its values from.

    Every empty pixel looks at the ``window - 1`` pixels of its own row at offsets
    ``-(K//2) .. K//2`` (not 0), the row wrapping around because azimuth is circular. Only
    pixels that own a point are candidates. Offsets are visited left to right and a candidate
    replaces the current choice only if its range is strictly smaller (Alg. 2 line 13), so on
    equal ranges the leftmost neighbour wins (Fig. 6: ``r_p3 <= r_p5`` -> p3).

    At every empty pixel ``source`` is the chosen pixel (flat index ``v * W + u``), or EMPTY
    where no candidate was found; at owned pixels it is undefined (never written: that pass
    would cost as much as the search). ``labels``, an (H, W) :func:`pixel_labels` image, are
    updated in place: a filled pixel takes its source's label, or for variant ``"C"`` label 0
    (ignored) where its candidates' labels differ. The values of the variants
    (Sec. VII-C): ``"A"`` and ``"C"`` copy the source's values, ``"B"`` averages the
    candidates' (:meth:`KnniFill.average`).
    """
    height, width = projection.height, projection.width
    _check_knni(window, variant, width)
    source = np.empty(height * width, dtype=np.int32)
    filled = np.empty(height * width, dtype=bool)
    flat_labels = np.zeros(0, dtype=np.uint16) if labels is None else labels.reshape(-1)
    _knni(projection.point_range, projection.pixel_point.reshape(-1), flat_labels, width, window // 2,
          KNNI_VARIANTS.index(variant), source, filled)
    return KnniFill(source.reshape(height, width), filled.reshape(height, width), projection.pixel_point, window, variant)


def _pixel_projection(image: RangeImage) -> Projection:
    """A LUT in which every pixel with a value is its own point, so that KNNI runs on a bare image."""
    height, width = image.height, image.width
    own = np.flatnonzero(image.mask.reshape(-1))
    pixel_point = np.full(height * width, EMPTY, dtype=np.int32)
    pixel_point[own] = np.arange(own.size, dtype=np.int32)
    v, u = np.divmod(own.astype(np.int32), np.int32(width))
    return Projection(height, width, v, u, pixel_point.reshape(height, width),
                      np.ascontiguousarray(image.values[0].reshape(-1)[own]))


def knni(image: RangeImage, window: int = 3, variant: str = "A") -> RangeImage:
    """:func:`knni_fill` applied to a range image (KNNI-A/B/C, Alg. 2), into a new image:
    filled pixels get their source's values (A, C) or their candidates' mean (B), and labels
    as said there."""
    values, mask = image.values.copy(), image.mask.copy()
    labels = image.labels.copy() if image.labels is not None else None
    fill = knni_fill(_pixel_projection(image), window, variant, labels)
    flat_values = values.reshape(values.shape[0], -1)
    flat_values[:, fill.filled.reshape(-1)] = flat_values[:, fill.source[fill.filled]]
    fill.average(values)
    mask |= fill.filled
    return RangeImage(values=values, mask=mask, filled=fill.filled, labels=labels)


def network_input(
    points: np.ndarray,
    projection: Projection,
    normalization: Normalization,
    fill: KnniFill | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(tensor, range_image)``: the (6, H, W) float32 model input and the (H, W) range image,
    gathered straight from the points (Sec. normalization; RangeNet++ input convention).

    Each pixel shows its owning point or, where :func:`knni_fill` filled it (``fill`` given),
    its source pixel's point (variant B: the mean of its candidates, :meth:`KnniFill.average`). The 5 channels are ``(value - mean) / std`` of
    that point's (range, x, y, z, intensity), each first clamped to ``normalization.limits``
    (the training range, so that no input drives the network beyond what it learnt), 0 where
    the pixel shows none; then the mask as 0 / 1. No 5-channel image of raw values is made on the way (it would cost as much again).
    """
    points = _checked_points(points, projection, "network_input")
    height, width = projection.height, projection.width
    if fill is not None and fill.source.shape != (height, width):
        raise ValueError(f"network_input: the KNNI fill is {fill.source.shape}, the image {(height, width)}")
    flat_source = _NO_SOURCE if fill is None else fill.source.reshape(-1)
    tensor = np.empty((len(INPUT_CHANNELS), height * width), dtype=np.float32)
    range_image = np.empty(height * width, dtype=np.float32)
    _gather(
        points,
        projection.point_range,
        projection.pixel_point.reshape(-1),
        flat_source,
        np.asarray(normalization.means, dtype=np.float32),
        (1.0 / np.asarray(normalization.stds, dtype=np.float64)).astype(np.float32),
        *_channel_limits(normalization.limits),
        range_image,
        tensor,
    )
    tensor, range_image = tensor.reshape(len(INPUT_CHANNELS), height, width), range_image.reshape(height, width)  # type: ignore[assignment]  # flat buffers, filled above
    if fill is not None:  # B: the mean of normalised values is (up to rounding) the normalised mean
        fill.average(tensor)
        fill.average(range_image[None])
    return tensor, range_image
