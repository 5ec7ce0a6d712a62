"""The input side of the node's per-scan work, in numpy only: one PointCloud2 buffer -> the
pipeline's inputs (valid points, ring indices, per-point time).

``read_scan`` checks the cloud phase by phase (size, layout, returns, rings, time); every reason
to skip a scan is a :class:`ScanRejected` with a ``kind`` of :data:`Rejection`, so that the node
logs each kind once and counts the rest. Nothing here imports ROS: the functions take the
message's layout fields as plain values.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from fmvnet_core.errors import FmvnetError
from fmvnet_core.runtime.parameters import InputSettings
from fmvnet_core.scan import pointcloud as pc
from fmvnet_core.scan.ring_order import RingOrder, RingOrderMode
from fmvnet_core.scan.ring_source import RingRejected, RingRules, Rings, RingSource, resolve_rings
from fmvnet_core.support.compiled import kernel

#: Every reason the node skips a scan: the ``kind`` it is logged with once and then counted under
#: in ``/diagnostics`` (``malformed: <kind>``); the README lists them (a test keeps the two equal).
#: The values show in logs and diagnostics: they stay as they are.
Rejection = Literal[
    # the cloud's layout (read_scan; size, datatype and fields are pointcloud.CloudError's kinds)
    "big_endian", "size", "datatype", "fields", "missing_xyz", "missing_intensity",
    # its points (read_scan)
    "empty", "too_many_points", "too_few_points", "non_finite", "no_valid_points", "non_finite_time",
    # its rings (read_scan: fmvnet_core.scan.ring_source.RingRejected's kinds)
    "ring_range", "organised_rows", "missing_ring", "rig_failed", "ring_order", "ring_count",
    # the labelled output (labelled_layout, labeller)
    "field_clash", "non_finite_output",
    # in the node, before and around the labeller (bringup): undecodable bytes, an unexpected exception
    "cdr", "processing_error",
]
REJECTIONS: tuple[Rejection, ...] = get_args(Rejection)


class ScanRejected(FmvnetError):
    """An input scan cannot be segmented; ``kind`` names the problem class, the message why."""

    def __init__(self, kind: Rejection, reason: str) -> None:
        super().__init__(reason)
        self.kind = kind


@dataclass(frozen=True)
class InputScan:
    """One accepted scan: the structured view of the message plus the pipeline inputs."""

    cloud: np.ndarray  # (N,) structured view of the message buffer, buffer order
    fields: tuple[pc.Field, ...]
    valid: np.ndarray | None  # (N,) bool, the points given to the pipeline; None = all
    points: np.ndarray  # (M,) valid points as (M, 4) float32 x, y, z, scaled intensity
    rows: np.ndarray | None  # (M,) int32 range-image row of each point, top beam in row 0; None = project spherically
    ring_source: RingSource
    ring_order: RingOrder | None  # the order that mapped a ring field's or organised rows' numbering to ``rows``
    azimuth: np.ndarray | None  # (M,) azimuth_deg of the points when RIG computed it, else None
    rings_ms: float  # what resolving the rows took: the pipeline's ``rings`` stage (RIG, or the ring order)
    rel_time: np.ndarray | None  # (M,) float64 seconds since the first point, from the time field
    peak_intensity: float  # largest (scaled) intensity of the valid points

    @property
    def point_step(self) -> int:
        return self.cloud.dtype.itemsize


def _xyzi(cloud: np.ndarray, intensity_field: str) -> np.ndarray:
    """(N, 4) float32 x, y, z, intensity of a structured cloud view.

    Drivers nearly always store x, y, z (and often intensity) as consecutive little-endian
    float32; those bytes are then copied as one opaque block per point, ~10x faster than four
    strided column conversions (point steps like 22 bytes leave the floats unaligned).
    """
    num_points = cloud.shape[0]
    points = np.empty((num_points, 4), dtype=np.float32)
    names = ("x", "y", "z", intensity_field)
    fields = cloud.dtype.fields
    assert fields is not None  # a structured cloud
    dtypes = [fields[n][0] for n in names]
    offsets = [fields[n][1] for n in names]
    f32 = np.dtype("<f4")
    block = 0
    if all(d == f32 for d in dtypes[:3]) and offsets[1:3] == [offsets[0] + 4, offsets[0] + 8]:
        block = 4 if dtypes[3] == f32 and offsets[3] == offsets[0] + 12 else 3
        record = np.dtype((np.void, 4 * block))
        source = np.ndarray((num_points,), dtype=record, buffer=cloud.view(np.uint8), offset=offsets[0],
                            strides=(cloud.dtype.itemsize,))
        np.ndarray((num_points,), dtype=record, buffer=points, strides=(16,))[...] = source
    for column in range(block, 4):
        points[:, column] = _coordinate(cloud, names[column])
    return points


def _coordinate(cloud: np.ndarray, name: str) -> np.ndarray:
    values = cloud[name]
    if values.ndim != 1:
        raise ScanRejected("fields", f"field '{name}' has count {values.shape[1]}; expected 1")
    return values


@kernel
def _returns(points: np.ndarray) -> tuple[np.ndarray, int, int, float]:
    """One pass over (N, 4) x, y, z, intensity: (valid (N,) bool, corrupt count, first corrupt,
    largest intensity of a valid point).

    Valid: all four finite and not all of x, y, z exactly 0. A missing return (x, y, z all
    NaN, or all 0) is neither valid nor corrupt; any other non-finite value is corrupt.
    """
    valid = np.empty(points.shape[0], dtype=np.bool_)
    corrupt, first_corrupt = 0, -1
    peak = -np.inf
    for i in range(points.shape[0]):
        x, y, z, intensity = points[i, 0], points[i, 1], points[i, 2], points[i, 3]
        finite = np.isfinite(x) and np.isfinite(y) and np.isfinite(z) and np.isfinite(intensity)
        valid[i] = finite and (x != 0 or y != 0 or z != 0)
        if valid[i] and intensity > peak:
            peak = intensity
        if not finite and not (np.isnan(x) and np.isnan(y) and np.isnan(z)):
            corrupt += 1
            if first_corrupt < 0:
                first_corrupt = i
    return valid, corrupt, first_corrupt, float(peak)


def valid_returns(points: np.ndarray) -> np.ndarray:
    """(N,) bool: the points of (N, 4) x, y, z, intensity that are returns, by the rule of
    :func:`read_scan` (all four finite, not all of x, y, z exactly 0)."""
    return _returns(np.ascontiguousarray(points, dtype=np.float32))[0]


def read_scan(
    buffer: pc.CloudBuffer,
    settings: InputSettings,
    ring_order: RingOrderMode = "auto",
    known_order: RingOrder | None = None,
    model_name: str = "the model",
) -> InputScan:
    """Check one PointCloud2 and extract what the pipeline needs, or raise :class:`ScanRejected`.

    Missing returns — all of x, y, z NaN, or all exactly 0 (Ouster) — are normal: they are left
    out of the pipeline and later labelled 0. Any other non-finite coordinate or intensity of a
    point means a corrupt scan. The rows come from :func:`~fmvnet_core.scan.ring_source.resolve_rings`:
    the ring field, else the row of an organised cloud, else per ``missing_ring`` (RIG, Alg. 1,
    for clouds in sensor order; spherical projection; rejection), checked against the sensor's
    rings and put in ``ring_order`` (``known_order``: the previous scan's, :attr:`InputScan.ring_order`);
    ``model_name`` is the model named when the ring count does not fit it.
    """
    _check_size(buffer, settings)
    cloud = _structured(buffer, settings.intensity_field)
    points, valid, peak_intensity = _returns_of(cloud, settings.intensity_field, settings.intensity_scale)
    all_valid = bool(valid.all())
    valid_points = points if all_valid else points[valid]

    def select(values: np.ndarray) -> np.ndarray:
        return values if all_valid else values[valid]

    rings_start = time.perf_counter()
    rings = Rings(None, RingSource.NONE, None, None)
    if settings.read_rings:
        names = cloud.dtype.names or ()
        rules = RingRules(settings.ring_field, settings.num_rings, settings.max_ring_points, settings.missing_ring,
                          ring_order, model_name)
        field = select(_coordinate(cloud, settings.ring_field)) if settings.ring_field in names else None
        try:
            rings = resolve_rings(field, buffer.height, buffer.width, None if all_valid else valid, valid_points,
                                  names, rules, known_order)
        except RingRejected as err:
            raise ScanRejected(err.kind, str(err)) from err
    rings_ms = (time.perf_counter() - rings_start) * 1e3
    return InputScan(
        cloud=cloud,
        fields=buffer.fields,
        valid=None if all_valid else valid,
        points=valid_points,
        rows=rings.rows,
        ring_source=rings.source,
        ring_order=rings.order,
        azimuth=rings.azimuth,
        rings_ms=rings_ms,
        rel_time=_relative_time(cloud, select, settings.time_field, settings.time_scale),
        peak_intensity=peak_intensity,
    )


def _check_size(buffer: pc.CloudBuffer, settings: InputSettings) -> None:
    """The cloud is little-endian and has min_points..max_points points (missing returns included)."""
    if buffer.is_bigendian:
        raise ScanRejected("big_endian", "big-endian clouds are not supported (is_bigendian is true)")
    width, height = buffer.width, buffer.height
    num_points = width * height
    if num_points == 0:
        raise ScanRejected("empty", f"the cloud has no points (width {width}, height {height})")
    if num_points > settings.max_points:
        raise ScanRejected(
            "too_many_points",
            f"{num_points} points is more than max_points {settings.max_points}",
        )
    if num_points < settings.min_points:
        raise ScanRejected(
            "too_few_points", f"{num_points} points is fewer than min_points {settings.min_points}"
        )


def _structured(buffer: pc.CloudBuffer, intensity_field: str) -> np.ndarray:
    """(N,) structured view of the buffer, which has x, y, z and ``intensity_field``."""
    try:
        cloud = pc.cloud_to_array(buffer)
    except pc.CloudError as err:
        assert err.kind in REJECTIONS, f"CloudError kind {err.kind!r} is not a Rejection"
        raise ScanRejected(err.kind, str(err)) from err
    names = cloud.dtype.names or ()
    missing = [axis for axis in "xyz" if axis not in names]
    if missing:
        raise ScanRejected("missing_xyz", f"no field {', '.join(missing)} (fields: {', '.join(names)})")
    if intensity_field not in names:
        raise ScanRejected(
            "missing_intensity",
            f"no intensity field '{intensity_field}' (parameter intensity_field; "
            f"fields: {', '.join(names)})",
        )
    return cloud


def _returns_of(cloud: np.ndarray, intensity_field: str, intensity_scale: float) -> tuple[np.ndarray, np.ndarray, float]:
    """((N, 4) x, y, z, scaled intensity, (N,) bool valid, peak intensity of the valid points);
    rejected when a point is corrupt or none is valid."""
    points = _xyzi(cloud, intensity_field)
    if intensity_scale != 1.0:
        points[:, 3] *= np.float32(intensity_scale)
    valid, corrupt, first, peak_intensity = _returns(points)
    if corrupt:
        raise ScanRejected(
            "non_finite",
            f"{corrupt} points have inf, or NaN in only some of x, y, z, or a "
            f"non-finite intensity (first at index {first}: {points[first].tolist()})",
        )
    if not valid.any():
        raise ScanRejected("no_valid_points", f"all {len(points)} points are missing returns")
    return points, valid, peak_intensity


def _relative_time(
    cloud: np.ndarray, select: Callable[[np.ndarray], np.ndarray], time_field: str, time_scale: float
) -> np.ndarray | None:
    """(M,) float64 seconds of each valid point since the first, from ``time_field`` when the
    cloud has it (else None)."""
    if not time_field or time_field not in (cloud.dtype.names or ()):
        return None
    stamps = select(_coordinate(cloud, time_field)).astype(np.float64)
    if not np.isfinite(stamps).all():
        first = int(np.flatnonzero(~np.isfinite(stamps))[0])
        raise ScanRejected(
            "non_finite_time",
            f"time field '{time_field}' is not finite at {int((~np.isfinite(stamps)).sum())} "
            f"valid points (first at valid point {first}: {stamps[first]})",
        )
    rel_time: np.ndarray = (stamps - stamps.min()) * time_scale
    return rel_time
