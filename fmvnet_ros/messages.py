"""``sensor_msgs/PointCloud2`` messages <-> numpy, on top of :mod:`fmvnet_core.pointcloud`.

Buffers go into messages as ``array.array('B')``, the type rclpy stores, so assigning them costs
no copy and skips rclpy's per-byte validation of other sequence types.
"""

from __future__ import annotations

import array

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from fmvnet_core import pointcloud as pc


def message_fields(msg: PointCloud2) -> tuple[pc.Field, ...]:
    return tuple(pc.Field(f.name, f.offset, f.datatype, f.count) for f in msg.fields)


def message_array(msg: PointCloud2) -> np.ndarray:
    """Structured (height * width,) view of a message's points (see ``pc.cloud_to_array``)."""
    return pc.cloud_to_array(msg.data, message_fields(msg), msg.width, msg.height, msg.point_step,
                             msg.row_step, msg.is_bigendian)


def cloud_message(header: Header, fields: tuple[pc.Field, ...] | list[pc.Field], point_step: int,
                  buffer: array.array, width: int, height: int = 1, is_dense: bool = False) -> PointCloud2:
    """A little-endian PointCloud2 around ``buffer`` (``width * height * point_step`` bytes)."""
    msg = PointCloud2(
        header=header,
        height=height,
        width=width,
        fields=[PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count) for f in fields],
        is_bigendian=False,
        point_step=point_step,
        row_step=width * point_step,
        is_dense=is_dense,
    )
    msg.data = buffer
    return msg


def array_message(points: np.ndarray, stamp_ns: int, frame_id: str, height: int = 1) -> PointCloud2:
    """PointCloud2 holding the structured array ``points`` (organised rows when ``height`` > 1)."""
    fields, point_step, data = pc.array_to_cloud(points)
    header = Header(frame_id=frame_id)
    header.stamp.sec, header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return cloud_message(header, fields, point_step, array.array("B", data), len(points) // height, height)
