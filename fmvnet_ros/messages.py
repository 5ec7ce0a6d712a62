"""``sensor_msgs/PointCloud2`` messages <-> numpy, on top of :mod:`fmvnet_core.scan.pointcloud`.

Buffers go into messages as ``array.array('B')``, the type rclpy stores, so assigning them costs
no copy and skips rclpy's per-byte validation of other sequence types.
"""

from __future__ import annotations

import array
from dataclasses import dataclass

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from fmvnet_core.scan import pointcloud as pc
from fmvnet_core.scan.cdr import CdrReader
from fmvnet_core.scan.stamps import sec_nanosec


@dataclass(frozen=True)
class RawCloud:
    """A PointCloud2 read from its serialized (CDR) bytes; ``data`` is a view into those bytes."""

    header: Header
    buffer: pc.CloudBuffer  # its data is a memoryview of the serialized bytes


def parse_cloud(raw: bytes) -> RawCloud:
    """Read a serialized ``sensor_msgs/PointCloud2`` (a ``raw=True`` subscription's bytes).

    The point buffer is not copied: ``data`` views ``raw``. rclpy's own conversion copies it
    three times (into a bytes object, an ``array.array`` and the message).
    """
    reader = CdrReader(raw, "serialized PointCloud2")
    header = Header()
    header.stamp.sec, header.stamp.nanosec = reader.stamp()
    header.frame_id = reader.string()
    height, width = reader.u32(), reader.u32()
    fields = []
    for _ in range(reader.u32()):
        name = reader.string()
        offset = reader.u32()
        datatype = reader.u8()
        fields.append(pc.Field(name, offset, datatype, reader.u32()))
    is_bigendian = bool(reader.u8())
    point_step, row_step = reader.u32(), reader.u32()
    data = reader.octets()
    is_dense = bool(reader.u8())
    return RawCloud(header, pc.CloudBuffer(data, tuple(fields), width, height, point_step, row_step, is_bigendian,
                                           is_dense))


def cloud_message(header: Header, cloud: pc.CloudBuffer) -> PointCloud2:
    """The PointCloud2 of ``cloud`` under ``header``; its buffer goes in as it is (no copy when it
    is an ``array.array('B')``, as :func:`~fmvnet_core.runtime.scan_io.write_labelled` writes it)."""
    # check_fields=True: only a checked message takes an array.array as it is; an unchecked one
    # (the default unless ROS_PYTHON_CHECK_FIELDS=1) copies it into a new array (0.4 ms / 4 MB).
    msg = PointCloud2(
        check_fields=True,
        header=header,
        height=cloud.height,
        width=cloud.width,
        fields=[PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count) for f in cloud.fields],
        is_bigendian=cloud.is_bigendian,
        point_step=cloud.point_step,
        row_step=cloud.row_step,
        is_dense=cloud.is_dense,
    )
    msg.data = cloud.data
    return msg


def array_message(points: np.ndarray, stamp_ns: int, frame_id: str, height: int = 1) -> PointCloud2:
    """PointCloud2 holding the structured array ``points`` (organised rows when ``height`` > 1)."""
    fields, point_step, data = pc.array_to_cloud(points)
    header = Header(frame_id=frame_id)
    header.stamp.sec, header.stamp.nanosec = sec_nanosec(stamp_ns)
    width = len(points) // height
    return cloud_message(header, pc.CloudBuffer(array.array("B", data), tuple(fields), width, height, point_step,
                                                width * point_step))
