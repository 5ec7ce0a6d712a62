"""Back-projection of per-pixel predictions onto the points.

:func:`lut_pixels` and :func:`nla_pixels` answer *which pixel* a point takes its label from;
callers gather the per-pixel outputs there (:func:`read_pixels`,
one compiled pass per output), so one lookup serves every per-pixel output. :func:`knn_vote` votes among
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

from collections.abc import Callable
from typing import Any

import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

from ..errors import DataError, check_odd_window
from ..support.compiled import inline, kernel
from .projection import Projection


@kernel
def _take(flat_image: np.ndarray, pixels: np.ndarray, out: np.ndarray) -> None:
    """``out[i] = flat_image[pixels[i]]``, cast to ``out``'s dtype on the way."""
    for i in range(pixels.shape[0]):
        out[i] = flat_image[pixels[i]]


def read_pixels(image: np.ndarray, pixels: np.ndarray, dtype: np.dtype | type) -> np.ndarray:
    """(N,) ``image.ravel()[pixels]`` as ``dtype`` (integers wrap and floats round as numpy's
    ``astype`` does), in one compiled pass: numpy's fancy indexing and cast take two."""
    out = np.empty(pixels.shape[0], dtype=dtype)
    _take(np.ascontiguousarray(image).reshape(-1), pixels, out)
    return out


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


#: Candidates :func:`_nearest_in_window` compares at once: one window row of up to 8 pixels
#: (windows up to 7 wide, the paper's 7x7 included) in one vector (AVX2: one register).
_LANES = 8
#: Bits of float32 +inf: packed distances at or above it mean "no candidate".
_INF_BITS = 0x7F800000


class _Windows:
    """``window x window`` neighbourhoods of pixels, as flat indices into a padded image.

    Padding the image with ``window // 2`` rows above and below (filled with ``fill``: never
    chosen) and the same number of columns wrapped around from the other side turns every
    neighbourhood into ``base + offsets`` with no bounds checks or modulo per candidate. The
    flat image ends with ``_LANES`` more ``fill`` values, so that a vector of ``_LANES``
    pixels may start anywhere in a window's last row.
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
        rows = self.height + 2 * half
        flat = np.full(rows * self.padded_width + _LANES, fill, dtype=image.dtype)
        padded = flat[: rows * self.padded_width].reshape(rows, self.padded_width)
        inner = padded[half : half + self.height]
        np.copyto(inner[:, half : half + width], image, where=True if keep is None else keep)
        if half:
            inner[:, :half] = inner[:, width : width + half]
            inner[:, half + width :] = inner[:, half : 2 * half]
        return flat


def _padded_range(windows: _Windows, range_image: np.ndarray) -> np.ndarray:
    """Padded range with empty pixels (range <= 0) at +inf, so that no point is close to them."""
    range_image = np.asarray(range_image, dtype=np.float32)
    return windows.pad(range_image, np.inf, keep=range_image > 0)


@inline
def _image_pixel(row: int, column: int, width: int) -> int:
    """The flat pixel of the range image at ``row`` and ``column``, a column up to one image width
    outside it wrapped around (the azimuth is periodic; the padding repeats the far edge)."""
    if column < 0:
        column += width
    elif column >= width:
        column -= width
    return row * width + column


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
            pixels[i] = _image_pixel(chosen // padded_width - half, chosen % padded_width - half, width)


def _nearest_in_window_ir(
    typingctx: Any, padded_range: Any, start: Any, padded_width: Any, own_range: Any, size: Any
) -> tuple[Any, Callable[..., Any]]:
    """``(distance bits << 32) | (row * _LANES + column)`` of the window pixel whose range is
    closest to ``own_range`` (first in row-major order on ties), row and column counted in the
    ``size x size`` window (``size <= _LANES``) whose top-left pixel is ``padded_range[start]``.
    The distance is +inf (or more: NaN) when no pixel of the window is closer than +inf.

    The NLA search of Sec. III (FIDNet's ``NN_filter``) with one vector per window row: each
    lane keeps the nearest range of its column so far and the first row that reached it
    (strictly closer replaces), then the lane with the smallest distance, and of equal ones the
    smallest ``row * _LANES + column``, wins. Non-negative float32 distances order as their
    bits do, which makes that two integer minima. numba's own loops stay scalar here (its
    LLVM pipeline fully unrolls a loop over the 8 lanes and then has no SLP vectoriser).
    """
    signature = types.int64(padded_range, types.intp, types.intp, types.float32, types.intp)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        image, first, row_step, point_range, window = args
        data = context.make_array(sig.args[0])(context, builder, image).data
        f32, i32, i64 = ir.FloatType(), ir.IntType(32), ir.IntType(64)
        floats, ints = ir.VectorType(f32, _LANES), ir.VectorType(i32, _LANES)
        module = builder.module
        fabs = cgutils.get_or_insert_function(module, ir.FunctionType(floats, [floats]), f"llvm.fabs.v{_LANES}f32")
        umin = cgutils.get_or_insert_function(module, ir.FunctionType(i32, [ints]), f"llvm.vector.reduce.umin.v{_LANES}i32")
        smin = cgutils.get_or_insert_function(module, ir.FunctionType(i32, [ints]), f"llvm.vector.reduce.smin.v{_LANES}i32")

        def splat(value: Any, vector_type: Any) -> Any:
            one = builder.insert_element(ir.Constant(vector_type, ir.Undefined), value, ir.Constant(i32, 0))
            return builder.shuffle_vector(one, one, ir.Constant(ints, [0] * _LANES))

        infinity = ir.Constant(floats, [float("inf")] * _LANES)
        lanes = ir.Constant(ints, list(range(_LANES)))
        own = splat(point_range, floats)
        nearest = cgutils.alloca_once_value(builder, infinity)
        nearest_row = cgutils.alloca_once_value(builder, ir.Constant(ints, [0] * _LANES))
        for row in range(_LANES):
            with builder.if_then(builder.icmp_signed("<", ir.Constant(window.type, row), window), likely=True):
                index = builder.add(first, builder.mul(row_step, ir.Constant(row_step.type, row)))
                pointer = builder.bitcast(builder.gep(data, [index]), floats.as_pointer())
                distance = builder.call(fabs, [builder.fsub(builder.load(pointer, align=4), own)])
                so_far = builder.load(nearest)
                closer = builder.fcmp_ordered("<", distance, so_far)  # NaN (inf - inf) is never closer
                builder.store(builder.select(closer, distance, so_far), nearest)
                row_key = ir.Constant(ints, [row * _LANES] * _LANES)
                builder.store(builder.select(closer, row_key, builder.load(nearest_row)), nearest_row)
        # Lanes right of the window read pixels outside it: left out here, once, not row by row.
        in_window = builder.icmp_signed("<", lanes, splat(builder.trunc(window, i32), ints))
        bits = builder.select(in_window, builder.bitcast(builder.load(nearest), ints),
                              ir.Constant(ints, [2**32 - 1] * _LANES))
        smallest = builder.call(umin, [bits])
        keys = builder.add(builder.load(nearest_row), lanes)
        ties = builder.icmp_unsigned("==", bits, splat(smallest, ints))
        key = builder.call(smin, [builder.select(ties, keys, ir.Constant(ints, [2**31 - 1] * _LANES))])
        return builder.or_(builder.shl(builder.zext(smallest, i64), ir.Constant(i64, 32)), builder.zext(key, i64))

    return signature, codegen


# Any: numba's stubs type an intrinsic's call with the typing context as its first argument.
_nearest_in_window: Any = intrinsic(_nearest_in_window_ir)


@kernel
def _nla_lanes(
    padded_range: np.ndarray,
    padded_width: int,
    point_range: np.ndarray,
    v: np.ndarray,
    u: np.ndarray,
    half: int,
    pixels: np.ndarray,
) -> None:
    """:func:`_nla` for windows up to ``_LANES`` wide, one window row per vector
    (:func:`_nearest_in_window`); ``pixels`` is written whole (no own pixels on entry)."""
    width = padded_width - 2 * half
    size = 2 * half + 1
    for i in range(point_range.shape[0]):
        own_range = point_range[i]
        own = v[i] * width + u[i]
        pixels[i] = own
        centre = (v[i] + half) * padded_width + u[i] + half
        if padded_range[centre] == own_range:
            continue  # the point owns its pixel
        packed = _nearest_in_window(padded_range, centre - half * padded_width - half, padded_width, own_range, size)
        if (packed >> 32) >= _INF_BITS:
            continue  # no non-empty pixel around: the own pixel
        key = packed & 0xFFFFFFFF
        pixels[i] = _image_pixel(v[i] + key // _LANES - half, u[i] + key % _LANES - half, width)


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
    if window <= _LANES:
        pixels = np.empty(projection.num_points, dtype=np.int64)
        search = _nla_lanes
    else:
        pixels = projection.pixel_index.copy()
        search = _nla
    search(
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
