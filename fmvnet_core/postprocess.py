"""Back-projection of per-pixel predictions onto the points.

Each function answers *which pixel(s)* a point takes its label from; callers gather
``label_image.ravel()[idx]`` (and the confidence the same way), so one lookup serves labels,
confidences and any other per-pixel output.

* :func:`lut_pixels`: the paper's LUT (sec:scan_unfolding++, Fig. look_up_table): each point
  reads its own pixel.
* :func:`nla_pixels`: FIDNet's nearest label assignment (``NN_filter``): a point that does not
  own its pixel reads the pixel of its window whose range is closest to its own.
* :func:`knn_vote`: RangeNet++'s range-weighted KNN vote.

Windows wrap around horizontally (azimuth is circular) and stop at the top and bottom rows.
A pixel whose range is 0 is empty and never chosen.
"""

from __future__ import annotations

import numpy as np

from .projection import Projection
from .readers import DataError


def lut_pixels(projection: Projection) -> np.ndarray:
    """(N,) int64 flat pixel ``v * W + u`` of each point (the LUT, eq:u_v_coords)."""
    return projection.pixel_index


def _check(range_image: np.ndarray, point_range: np.ndarray, projection: Projection, window: int, who: str) -> None:
    if range_image.shape != (projection.height, projection.width):
        raise DataError(
            f"{who}: range image {range_image.shape} does not match the projection's "
            f"{projection.height}x{projection.width}"
        )
    if point_range.shape != (projection.num_points,):
        raise DataError(f"{who}: {point_range.shape} point ranges for {projection.num_points} points")
    if window < 1 or window % 2 == 0:
        raise ValueError(f"{who}: window must be a positive odd number, got {window}")


def _window_pixels(
    v: np.ndarray, u: np.ndarray, height: int, width: int, window: int
) -> tuple[np.ndarray, np.ndarray]:
    """(M, window^2) flat pixels of each ``(v, u)``'s window, row-major, and whether each row
    exists (the image wraps in u, not in v). Rows outside are clamped; callers mask them."""
    half = window // 2
    offsets = np.arange(-half, half + 1)
    rows = v[:, None, None] + offsets[None, :, None]
    cols = (u[:, None, None] + offsets[None, None, :]) % width
    inside = np.broadcast_to((rows >= 0) & (rows < height), (v.size, window, window))
    flat = np.clip(rows, 0, height - 1) * width + cols
    return flat.reshape(v.size, -1), inside.reshape(v.size, -1)


def nla_pixels(
    range_image: np.ndarray,
    point_range: np.ndarray,
    projection: Projection,
    window: int = 7,
) -> np.ndarray:
    """NLA (FIDNet ``NN_filter``), vectorised: the (N,) int64 flat pixel each point reads.

    A point whose range equals the range stored at its own pixel owns it and reads it. Any
    other point reads the non-empty pixel of its ``window x window`` neighbourhood whose
    range is closest to its own (first in row-major order on ties); a point with no
    non-empty pixel around it reads its own pixel.
    """
    _check(range_image, point_range, projection, window, "nla_pixels")
    range_flat = np.ascontiguousarray(range_image, dtype=np.float32).ravel()
    pixels = projection.pixel_index.copy()
    others = np.flatnonzero(range_flat[pixels] != point_range)
    if others.size == 0:
        return pixels
    candidates, inside = _window_pixels(
        projection.v[others].astype(np.int64),
        projection.u[others].astype(np.int64),
        projection.height,
        projection.width,
        window,
    )
    candidate_range = range_flat[candidates]
    distance = np.abs(candidate_range - point_range[others, None])
    distance[~inside | (candidate_range <= 0)] = np.inf
    best = distance.argmin(axis=1)
    rows = np.arange(others.size)
    has_candidate = np.isfinite(distance[rows, best])
    pixels[others[has_candidate]] = candidates[rows, best][has_candidate]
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
    point_range: np.ndarray,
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
    ties); a point without any vote gets 0 (RangeNet++ would give it class 1).
    Defaults are RangeNet++'s (k 5, search 5, sigma 1, cutoff 1); CENet uses 7, 7, 1, 2.
    """
    _check(range_image, point_range, projection, search, "knn_vote")
    if label_image.shape != range_image.shape:
        raise DataError(f"knn_vote: label image {label_image.shape} and range image {range_image.shape} differ")
    if not 1 <= k <= search * search:
        raise ValueError(f"knn_vote: k must be in 1..{search * search}, got {k}")
    range_flat = np.ascontiguousarray(range_image, dtype=np.float32).ravel()
    label_flat = np.ascontiguousarray(label_image).ravel().astype(np.int64)
    if label_flat.size and (label_flat.min() < 0 or label_flat.max() >= num_classes):
        raise DataError(f"knn_vote: label image holds ids outside 0..{num_classes - 1}")
    num_points = projection.num_points
    candidates, inside = _window_pixels(
        projection.v.astype(np.int64), projection.u.astype(np.int64), projection.height, projection.width, search
    )
    candidate_range = range_flat[candidates]
    distance = np.abs(candidate_range - point_range[:, None])
    distance[~inside | (candidate_range <= 0)] = np.inf
    distance[:, (search * search) // 2] = 0.0  # a point is at distance 0 from its own pixel
    distance *= _inverse_gaussian(search, sigma)
    nearest = np.argpartition(distance, k - 1, axis=1)[:, :k]
    nearest_distance = np.take_along_axis(distance, nearest, axis=1)
    votes = label_flat[np.take_along_axis(candidates, nearest, axis=1)]
    counts = np.isfinite(nearest_distance) & (votes != 0)
    if cutoff > 0:
        counts &= nearest_distance <= cutoff
    point_of_vote = np.broadcast_to(np.arange(num_points)[:, None], votes.shape)
    tally = np.bincount(
        (point_of_vote * num_classes + votes)[counts], minlength=num_points * num_classes
    ).reshape(num_points, num_classes)
    # Column 0 never gets a vote, so a point without votes lands on 0 by argmax.
    return tally.argmax(axis=1).astype(np.uint16)
