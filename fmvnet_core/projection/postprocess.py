"""Back-projection of per-pixel predictions onto the points.

:func:`lut_pixels` and :func:`nla_pixels` answer *which pixel* a point takes its label from;
callers gather ``label_image.ravel()[idx]`` (and the confidence the same way), so one lookup
serves labels, confidences and any other per-pixel output. :func:`knn_vote` votes among
several pixels and so returns the labels themselves.

* :func:`lut_pixels`: the paper's LUT (Sec. IV, Fig. 4): each point
  reads its own pixel.
* :func:`nla_pixels`: FIDNet's nearest label assignment (``NN_filter``): a point that does not
  own its pixel reads the pixel of its window whose range is closest to its own.
* :func:`knn_vote`: RangeNet++'s range-weighted KNN vote.

Windows wrap around horizontally (azimuth is circular) and stop at the top and bottom rows.
A pixel whose range is 0 is empty and never chosen.
"""

from __future__ import annotations

import numpy as np

from ..support.compiled import kernel
from .projection import Projection
from ..errors import DataError, check_odd_window


def lut_pixels(projection: Projection) -> np.ndarray:
    """(N,) int64 flat pixel ``v * W + u`` of each point (the LUT, Eq. (7))."""
    return projection.pixel_index


def _check(range_image: np.ndarray, projection: Projection, window: int, who: str) -> None:
    if range_image.shape != (projection.height, projection.width):
        raise DataError(
            f"{who}: range image {range_image.shape} does not match the projection's "
            f"{projection.height}x{projection.width}"
        )
    check_odd_window(who, window)


class _Windows:
    """``window x window`` neighbourhoods of pixels, as flat indices into a padded image.

    Padding the image with ``window // 2`` rows above and below (filled with ``fill``: never
    chosen) and the same number of columns wrapped around from the other side turns every
    neighbourhood into ``base + offsets`` with no bounds checks or modulo per candidate.
    """

    def __init__(self, height: int, width: int, window: int):
        if window // 2 > width:
            raise ValueError(f"window {window} is wider than the image ({width} columns)")
        self.height, self.width, self.half = height, width, window // 2
        self.padded_width = width + 2 * self.half
        steps = np.arange(-self.half, self.half + 1)
        self.offsets = (steps[:, None] * self.padded_width + steps[None, :]).ravel().astype(np.intp)

    def pad(self, image: np.ndarray, fill: float | int, keep: np.ndarray | None = None) -> np.ndarray:
        """Flat padded copy of an (H, W) image; pixels where ``keep`` is False also get ``fill``."""
        half, width = self.half, self.width
        padded = np.full((self.height + 2 * half, self.padded_width), fill, dtype=image.dtype)
        inner = padded[half : half + self.height]
        np.copyto(inner[:, half : half + width], image, where=True if keep is None else keep)
        if half:
            inner[:, :half] = inner[:, width : width + half]
            inner[:, half + width :] = inner[:, half : 2 * half]
        return padded.reshape(-1)


def _padded_range(windows: _Windows, range_image: np.ndarray) -> np.ndarray:
    """Padded range with empty pixels (range <= 0) at +inf, so that no point is close to them."""
    range_image = np.asarray(range_image, dtype=np.float32)
    return windows.pad(range_image, np.inf, keep=range_image > 0)


@kernel
def _nla(
    padded_range: np.ndarray,
    padded_width: int,
    point_range: np.ndarray,
    v: np.ndarray,
    u: np.ndarray,
    half: int,
    pixels: np.ndarray,
) -> None:
    """In place: ``pixels[i]`` (each point's own pixel on entry) -> the pixel it reads.

    ``padded_range`` is :func:`_padded_range`'s flat image, so a window needs no bounds checks
    or wrap-around per candidate.
    """
    width = padded_width - 2 * half
    for i in range(point_range.shape[0]):
        own_range = point_range[i]
        centre = (v[i] + half) * padded_width + u[i] + half
        if padded_range[centre] == own_range:
            continue  # the point owns its pixel
        closest = np.float32(np.inf)
        chosen = -1
        for row_offset in range(-half, half + 1):
            row_centre = centre + row_offset * padded_width
            for candidate in range(row_centre - half, row_centre + half + 1):
                # Strictly closer: the first pixel in row-major order wins ties.
                distance = abs(padded_range[candidate] - own_range)
                if distance < closest:
                    closest = distance
                    chosen = candidate
        if chosen >= 0:
            row = chosen // padded_width - half
            column = chosen % padded_width - half
            if column < 0:
                column += width
            elif column >= width:
                column -= width
            pixels[i] = row * width + column


def nla_pixels(
    range_image: np.ndarray,
    projection: Projection,
    window: int = 7,
) -> np.ndarray:
    """NLA (FIDNet ``NN_filter``): the (N,) int64 flat pixel each point reads.

    A point whose range equals the range stored at its own pixel owns it and reads it. Any
    other point reads the non-empty pixel of its ``window x window`` neighbourhood whose
    range is closest to its own (first in row-major order on ties); a point with no
    non-empty pixel around it reads its own pixel. Only the points that do not own their
    pixel are searched (about 8 % at 64x2048 with SU++).
    """
    _check(range_image, projection, window, "nla_pixels")
    windows = _Windows(projection.height, projection.width, window)
    pixels = projection.pixel_index.copy()
    _nla(
        _padded_range(windows, range_image),
        windows.padded_width,
        projection.point_range,
        projection.v,
        projection.u,
        windows.half,
        pixels,
    )
    return pixels


def _inverse_gaussian(size: int, sigma: float) -> np.ndarray:
    """(size^2,) ``1 - g`` of RangeNet++'s normalised 2-D Gaussian kernel, row-major."""
    offsets = np.arange(size) - (size - 1) / 2.0
    squared = offsets[:, None] ** 2 + offsets[None, :] ** 2
    kernel = np.exp(-squared / (2.0 * sigma**2))
    return (1.0 - kernel / kernel.sum()).ravel().astype(np.float32)


def knn_vote(
    range_image: np.ndarray,
    label_image: np.ndarray,
    projection: Projection,
    num_classes: int,
    k: int = 5,
    search: int = 5,
    sigma: float = 1.0,
    cutoff: float = 1.0,
) -> np.ndarray:
    """RangeNet++ KNN post-processing: (N,) uint16 labels by a vote of nearby pixels.

    For each point, the pixels of its ``search x search`` window get the distance ``|r_pixel -
    r_point| * (1 - gaussian)``, its own pixel counting as distance 0; the ``k`` nearest vote
    with their labels, except votes farther than ``cutoff`` (when ``cutoff > 0``), from empty
    pixels, or for class 0, which never votes. The most voted class wins (lowest id on
    ties; of pixels at equal distances the earlier in the window is nearer); a point without any
    vote gets 0 (RangeNet++ would give it class 1).
    Defaults are RangeNet++'s (k 5, search 5, sigma 1, cutoff 1); CENet uses 7, 7, 1, 2.
    """
    _check(range_image, projection, search, "knn_vote")
    if label_image.shape != range_image.shape:
        raise DataError(f"knn_vote: label image {label_image.shape} and range image {range_image.shape} differ")
    if not 1 <= k <= search * search:
        raise ValueError(f"knn_vote: k must be in 1..{search * search}, got {k}")
    labels = np.asarray(label_image)
    if labels.size and (labels.min() < 0 or labels.max() >= num_classes):
        raise DataError(f"knn_vote: label image holds ids outside 0..{num_classes - 1}")
    windows = _Windows(projection.height, projection.width, search)
    votes = np.empty(projection.num_points, dtype=np.uint16)
    _knn_vote(
        _padded_range(windows, range_image),
        windows.pad(labels.astype(np.int64), 0),
        windows.offsets,
        windows.padded_width,
        projection.point_range,
        projection.v,
        projection.u,
        windows.half,
        _inverse_gaussian(search, sigma),
        k,
        float(cutoff),
        int(num_classes),
        votes,
    )
    return votes


@kernel
def _knn_vote(
    padded_range: np.ndarray,
    padded_labels: np.ndarray,
    offsets: np.ndarray,
    padded_width: int,
    point_range: np.ndarray,
    v: np.ndarray,
    u: np.ndarray,
    half: int,
    inverse_gaussian: np.ndarray,
    k: int,
    cutoff: float,
    num_classes: int,
    votes: np.ndarray,
) -> None:
    """votes[i] = the winning class of point i (see :func:`knn_vote`)."""
    size = offsets.shape[0]
    own = size // 2
    nearest_distance = np.empty(k, dtype=np.float32)  # the k nearest so far, ascending
    nearest_pixel = np.empty(k, dtype=np.int64)
    tally = np.zeros(num_classes, dtype=np.int64)
    for i in range(point_range.shape[0]):
        centre = (v[i] + half) * padded_width + u[i] + half
        found = 0
        for w in range(size):
            pixel = centre + offsets[w]
            distance = np.float32(0.0) if w == own else abs(padded_range[pixel] - point_range[i]) * inverse_gaussian[w]
            if found == k and not distance < nearest_distance[k - 1]:
                continue  # not among the k nearest (equal distances: the earlier pixel stays)
            slot = found if found < k else k - 1
            while slot > 0 and nearest_distance[slot - 1] > distance:
                if slot < k:
                    nearest_distance[slot] = nearest_distance[slot - 1]
                    nearest_pixel[slot] = nearest_pixel[slot - 1]
                slot -= 1
            nearest_distance[slot] = distance
            nearest_pixel[slot] = pixel
            found = min(found + 1, k)
        tally[:] = 0
        for j in range(found):
            distance = nearest_distance[j]
            if not np.isfinite(distance) or (cutoff > 0 and distance > cutoff):
                break  # ascending: the rest are empty pixels or beyond the cutoff too
            tally[padded_labels[nearest_pixel[j]]] += 1
        tally[0] = 0  # class 0 never votes
        winner = 0
        for label in range(1, num_classes):
            if tally[label] > tally[winner]:
                winner = label
        votes[i] = winner
