"""``sensor_msgs/PointCloud2`` memory layout <-> numpy structured arrays, without ROS.

A PointCloud2 is a byte buffer plus a list of ``PointField`` (name, byte offset inside a point,
datatype code, count). Reading it point by point in Python (``read_points``) is about 100x slower
than a numpy view of the buffer, so this module turns the layout into a structured ``np.dtype``
whose ``itemsize`` is ``point_step`` and views the buffer through it, copying nothing.

The node (``fmvnet_ros.node``) and the bag tools use it; it imports no ROS package so that the
layout rules are testable and usable anywhere.
"""

from __future__ import annotations

import array
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import FmvnetError

# sensor_msgs/PointField datatype codes.
INT8 = 1
UINT8 = 2
INT16 = 3
UINT16 = 4
INT32 = 5
UINT32 = 6
FLOAT32 = 7
FLOAT64 = 8

DATATYPE_NAMES: dict[int, str] = {
    INT8: "INT8",
    UINT8: "UINT8",
    INT16: "INT16",
    UINT16: "UINT16",
    INT32: "INT32",
    UINT32: "UINT32",
    FLOAT32: "FLOAT32",
    FLOAT64: "FLOAT64",
}
_DATATYPE_TO_NUMPY: dict[int, str] = {
    INT8: "i1",
    UINT8: "u1",
    INT16: "i2",
    UINT16: "u2",
    INT32: "i4",
    UINT32: "u4",
    FLOAT32: "f4",
    FLOAT64: "f8",
}
#: The inverse, keyed by numpy's (kind, itemsize).
_NUMPY_TO_DATATYPE: dict[tuple[str, int], int] = {
    (code[0], int(code[1])): datatype for datatype, code in _DATATYPE_TO_NUMPY.items()
}
#: numpy keeps a dtype's itemsize in a C int; no real point comes near it.
MAX_POINT_STEP = 2**31 - 1
# RViz and PCL read a packed colour from a FLOAT32 field holding the bytes of 0x00RRGGBB.
PACKED_COLOUR_FIELDS = ("rgb", "rgba")


class CloudError(FmvnetError, ValueError):
    """A PointCloud2 layout or buffer is malformed or unsupported; the message says how.

    ``kind`` groups the problem for callers that count and log each kind once: ``size`` (buffer
    length, row_step, point_step, dimensions), ``datatype`` (unknown PointField type, or a dtype
    PointField cannot describe), ``fields`` (names, counts, offsets, overlaps).
    """

    def __init__(self, message: str, kind: str = "fields") -> None:
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class Field:
    """One ``sensor_msgs/PointField``: ``count`` values of ``datatype`` at byte ``offset``."""

    name: str
    offset: int
    datatype: int
    count: int = 1

    @property
    def size(self) -> int:
        """Bytes the field occupies inside a point."""
        return np.dtype(_DATATYPE_TO_NUMPY[self.datatype]).itemsize * self.count


def fields_to_dtype(fields: Sequence[Field], point_step: int, is_bigendian: bool = False) -> np.dtype:
    """Structured dtype of one point: the fields at their offsets, ``itemsize == point_step``.

    Raises :class:`CloudError` for an unknown datatype, a count below 1, a duplicated or empty
    name, a field reaching past ``point_step`` or two fields sharing bytes.
    """
    if not 0 < point_step <= MAX_POINT_STEP:
        raise CloudError(f"point_step is {point_step}; it must be in 1..{MAX_POINT_STEP}", "size")
    if not fields:
        raise CloudError("the cloud declares no fields")
    order = ">" if is_bigendian else "<"
    names: list[str] = []
    formats: list[object] = []
    offsets: list[int] = []
    for field in fields:
        if not field.name:
            raise CloudError(f"a field at offset {field.offset} has an empty name")
        if field.name in names:
            raise CloudError(f"field '{field.name}' is declared twice")
        if field.datatype not in _DATATYPE_TO_NUMPY:
            raise CloudError(
                f"field '{field.name}' has unsupported datatype {field.datatype} "
                f"(supported: {', '.join(f'{c}={n}' for c, n in DATATYPE_NAMES.items())})",
                "datatype",
            )
        if field.count < 1:
            raise CloudError(f"field '{field.name}' has count {field.count}; it must be >= 1")
        if field.offset < 0 or field.offset + field.size > point_step:
            raise CloudError(
                f"field '{field.name}' ({DATATYPE_NAMES[field.datatype]} x{field.count} at offset "
                f"{field.offset}) does not fit inside point_step {point_step}"
            )
        base = np.dtype(order + _DATATYPE_TO_NUMPY[field.datatype])
        names.append(field.name)
        formats.append(base if field.count == 1 else (base, (field.count,)))
        offsets.append(field.offset)
    spans = sorted((f.offset, f.offset + f.size, f.name) for f in fields)
    for (_, end, first), (start, _, second) in zip(spans, spans[1:]):
        if start < end:
            raise CloudError(f"fields '{first}' and '{second}' overlap")
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})


def dtype_to_fields(dtype: np.dtype) -> list[Field]:
    """The PointFields describing a structured dtype (inverse of :func:`fields_to_dtype`).

    A ``uint32`` field named ``rgb``/``rgba`` is declared FLOAT32: the bytes are the packed
    colour, and RViz only colours points from a float field.
    """
    if dtype.names is None:
        raise CloudError(f"expected a structured dtype with named fields, got {dtype}", "datatype")
    fields = []
    named = dtype.fields
    assert named is not None  # a dtype with names has fields
    for name in dtype.names:
        field_dtype, offset = named[name][:2]
        base, shape = field_dtype.base, field_dtype.shape
        if base.byteorder == ">" or (base.byteorder == "=" and np.little_endian is False):
            raise CloudError(f"field '{name}' is big-endian; clouds are written little-endian", "datatype")
        code = _NUMPY_TO_DATATYPE.get((base.kind, base.itemsize))
        if code is None:
            raise CloudError(f"field '{name}' has dtype {base}, which PointField cannot describe", "datatype")
        if name in PACKED_COLOUR_FIELDS and code == UINT32:
            code = FLOAT32
        count = int(np.prod(shape)) if shape else 1
        fields.append(Field(name, int(offset), code, count))
    return fields


@dataclass(frozen=True)
class CloudBuffer:
    """A PointCloud2's points as they travel: its buffer and the layout that reads it, without
    the header. ``data`` is any buffer (rclpy's ``array.array``, rosbags' ``ndarray``, a view
    into serialized CDR bytes); nothing is copied or checked until :func:`cloud_to_array`."""

    data: bytes | bytearray | memoryview | array.array[int] | np.ndarray
    fields: tuple[Field, ...]
    width: int
    height: int
    point_step: int
    row_step: int
    is_bigendian: bool = False
    is_dense: bool = False

    @classmethod
    def of_array(cls, points: np.ndarray) -> CloudBuffer:
        """The unorganised (height 1) cloud of a 1-D structured array (:func:`array_to_cloud`)."""
        fields, point_step, data = array_to_cloud(points)
        return cls(data, tuple(fields), len(points), 1, point_step, len(points) * point_step)


def cloud_to_array(cloud: CloudBuffer) -> np.ndarray:
    """Structured ``(height * width,)`` array of the points in a PointCloud2 buffer.

    A zero-copy view of ``data`` (read-only when ``data`` is) whenever rows are packed
    (``row_step == width * point_step``); rows padded at their end are compacted into a copy.
    Points are in buffer order: row by row, so an organised cloud's row ``r`` is the slice
    ``[r * width:(r + 1) * width]``. Big-endian buffers are viewed with big-endian fields.
    """
    data, fields, width, height = cloud.data, cloud.fields, cloud.width, cloud.height
    point_step, row_step = cloud.point_step, cloud.row_step
    if width < 0 or height < 0:
        raise CloudError(f"negative cloud size {height}x{width}", "size")
    dtype = fields_to_dtype(fields, point_step, cloud.is_bigendian)
    if row_step < width * point_step:
        raise CloudError(
            f"row_step {row_step} is smaller than width * point_step = {width} * {point_step}",
            "size",
        )
    buffer = np.frombuffer(data, dtype=np.uint8)
    if buffer.size != row_step * height:
        raise CloudError(
            f"data has {buffer.size} bytes but row_step * height = {row_step} * {height} "
            f"= {row_step * height}",
            "size",
        )
    if width * height == 0:
        return np.empty(0, dtype=dtype)
    if row_step == width * point_step:
        return buffer.view(dtype)
    # Compacted as opaque records: a structured copy would copy the fields only, and lose the
    # bytes between them that the labelled output promises to keep.
    record = np.dtype((np.void, point_step))
    rows = np.ndarray((height, width), dtype=record, buffer=buffer, strides=(row_step, point_step))
    return np.ascontiguousarray(rows).reshape(-1).view(dtype)


def writable_cloud(dtype: np.dtype, num_points: int) -> tuple[array.array[int], np.ndarray]:
    """One writable buffer for ``num_points`` points of ``dtype`` and a structured view of it.

    The buffer is an ``array.array('B')``, the type rclpy stores in ``PointCloud2.data``, so the
    filled buffer is handed to the message without another copy or per-byte check.
    """
    buffer = array.array("B", [0]) * (dtype.itemsize * num_points)  # one zeroed allocation
    return buffer, np.frombuffer(buffer, dtype=dtype)


def array_to_cloud(points: np.ndarray) -> tuple[list[Field], int, bytes]:
    """PointCloud2 layout of a structured array: ``(fields, point_step, data)``.

    ``point_step`` is the dtype's itemsize (padding included) and ``data`` the points' bytes in
    order. Put a packed colour (:func:`pack_rgb`) in a ``uint32`` field named ``rgb``; it is
    declared FLOAT32 for RViz.
    """
    if points.ndim != 1:
        raise CloudError(f"expected a 1-D structured array of points, got shape {points.shape}", "size")
    fields = dtype_to_fields(points.dtype)
    return fields, points.dtype.itemsize, np.ascontiguousarray(points).tobytes()


def pack_rgb(colors: np.ndarray) -> np.ndarray:
    """Pack ``(..., 3)`` uint8 RGB into ``uint32`` 0x00RRGGBB (the PCL/RViz ``rgb`` layout)."""
    colors = np.asarray(colors)
    if colors.shape[-1:] != (3,) or colors.dtype != np.uint8:
        raise CloudError(f"expected (..., 3) uint8 RGB colours, got {colors.dtype} {colors.shape}", "datatype")
    c = colors.astype(np.uint32)
    return (c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]


def unpack_rgb(packed: np.ndarray) -> np.ndarray:
    """``(...,)`` packed 0x00RRGGBB (uint32, or its float32 bytes) -> ``(..., 3)`` uint8 RGB."""
    packed = np.asarray(packed)
    if packed.dtype.itemsize != 4:
        raise CloudError(f"a packed colour has 4 bytes; got dtype {packed.dtype}", "datatype")
    value = packed.view(np.uint32)
    shifts = np.array([16, 8, 0], dtype=np.uint32)
    return ((value[..., None] >> shifts) & 0xFF).astype(np.uint8)
