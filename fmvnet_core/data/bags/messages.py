"""The ``rosbags`` messages of a bag, built and read without ROS: PointCloud2 around a
:class:`~fmvnet_core.scan.pointcloud.CloudBuffer`, headers and stamps, TFMessage <-> 4x4 poses.

Message classes come from the typestore at run time, so their objects are typed ``Any`` here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...scan import stamps
from ...scan.pointcloud import CloudBuffer, Field, cloud_to_array
from .format import CLOUD_TYPE, TF_TYPE, typestore


def stamp_to_ns(seconds: float) -> int:
    """Seconds (float) -> integer nanoseconds, rounded to the microsecond that float64 keeps."""
    return int(round(seconds * 1e6)) * 1000


def _time_msg(ns: int) -> Any:
    time_type = typestore().types["builtin_interfaces/msg/Time"]
    sec, nanosec = stamps.sec_nanosec(ns)
    return time_type(sec=sec, nanosec=nanosec)


def _header(stamp_ns: int, frame_id: str) -> Any:
    header_type = typestore().types["std_msgs/msg/Header"]
    return header_type(stamp=_time_msg(stamp_ns), frame_id=frame_id)


def message_fields(msg: Any) -> tuple[Field, ...]:
    """The :class:`~fmvnet_core.scan.pointcloud.Field` s of a PointCloud2 message (any message type
    with ``name, offset, datatype, count`` fields: ``rosbags`` or rclpy)."""
    return tuple(Field(f.name, f.offset, f.datatype, f.count) for f in msg.fields)


def point_cloud2(header: Any, cloud: CloudBuffer) -> Any:
    """The ``rosbags`` PointCloud2 of ``cloud`` under ``header``; its data is viewed, not copied."""
    types = typestore().types
    point_field = types["sensor_msgs/msg/PointField"]
    return types[CLOUD_TYPE](
        header=header,
        height=cloud.height,
        width=cloud.width,
        fields=[point_field(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count) for f in cloud.fields],
        is_bigendian=cloud.is_bigendian,
        point_step=cloud.point_step,
        row_step=cloud.row_step,
        data=np.frombuffer(cloud.data, dtype=np.uint8),
        is_dense=cloud.is_dense,
    )


def bag_cloud_message(cloud: np.ndarray, stamp_ns: int, frame_id: str) -> Any:
    """An unorganised (height 1), dense rosbags PointCloud2 message holding the structured array
    ``cloud`` (``fmvnet_ros.messages.array_message`` is the rclpy one)."""
    return point_cloud2(_header(stamp_ns, frame_id), dataclasses.replace(CloudBuffer.of_array(cloud), is_dense=True))


def cloud_from_message(msg: Any) -> np.ndarray:
    """The structured ``(height * width,)`` array of a (deserialised) PointCloud2 message: a
    view of its buffer where rows are packed (:func:`~fmvnet_core.scan.pointcloud.cloud_to_array`)."""
    return cloud_to_array(message_buffer(msg))


def message_buffer(msg: Any) -> CloudBuffer:
    """The :class:`~fmvnet_core.scan.pointcloud.CloudBuffer` of a (deserialised) PointCloud2 message,
    rclpy's or rosbags'; its data is the message's own buffer."""
    return CloudBuffer(msg.data, message_fields(msg), msg.width, msg.height, msg.point_step, msg.row_step,
                       bool(msg.is_bigendian), bool(msg.is_dense))


def deserialize(data: bytes, msgtype: str) -> Any:
    """A serialised ROS 2 message -> its ``rosbags`` message object."""
    return typestore().deserialize_cdr(data, msgtype)


def rotation_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (x, y, z, w), w >= 0.

    Shepperd's method: each quaternion is computed from the largest of its four squared
    components, so no division by a small number happens at any angle.
    """
    r = np.asarray(rotation, dtype=np.float64)
    trace = np.trace(r, axis1=-2, axis2=-1)
    diag = np.diagonal(r, axis1=-2, axis2=-1)
    # 4 * q_i^2 for (x, y, z, w)
    squares = np.stack(
        [1 + 2 * diag[..., 0] - trace, 1 + 2 * diag[..., 1] - trace, 1 + 2 * diag[..., 2] - trace, 1 + trace],
        axis=-1,
    )
    pick = np.argmax(squares, axis=-1)
    big = np.sqrt(np.maximum(np.take_along_axis(squares, pick[..., None], -1)[..., 0], 1e-300))
    # Off-diagonal sums/differences: 4 q_i q_j terms.
    yz, xz, xy = r[..., 1, 2] + r[..., 2, 1], r[..., 0, 2] + r[..., 2, 0], r[..., 0, 1] + r[..., 1, 0]
    wx, wy, wz = r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]
    candidates = np.stack(
        [
            np.stack([big * big, xy, xz, wx], -1),
            np.stack([xy, big * big, yz, wy], -1),
            np.stack([xz, yz, big * big, wz], -1),
            np.stack([wx, wy, wz, big * big], -1),
        ],
        axis=-2,
    )
    q = np.take_along_axis(candidates, pick[..., None, None], -2)[..., 0, :] / (2 * big[..., None])
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    quaternions: np.ndarray = np.where(q[..., 3:4] < 0, -q, q)
    return quaternions


def tf_message(poses: Sequence[np.ndarray], stamp_ns: int, parents: Sequence[str], children: Sequence[str]) -> Any:
    """A TFMessage with one TransformStamped per (4x4 pose of child in parent, parent, child)."""
    types = typestore().types
    vector, quaternion = types["geometry_msgs/msg/Vector3"], types["geometry_msgs/msg/Quaternion"]
    transforms = []
    for pose, parent, child in zip(poses, parents, children, strict=True):
        pose = np.asarray(pose, dtype=np.float64)
        q = rotation_to_quaternion(pose[:3, :3])
        t = pose[:3, 3]
        transforms.append(
            types["geometry_msgs/msg/TransformStamped"](
                header=_header(stamp_ns, parent),
                child_frame_id=child,
                transform=types["geometry_msgs/msg/Transform"](
                    translation=vector(x=float(t[0]), y=float(t[1]), z=float(t[2])),
                    rotation=quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
                ),
            )
        )
    return types[TF_TYPE](transforms=transforms)


def transform_to_matrix(transform: Any) -> np.ndarray:
    """geometry_msgs/Transform -> 4x4 homogeneous matrix."""
    q = transform.rotation
    x, y, z, w = q.x, q.y, q.z, q.w
    matrix = np.eye(4)
    matrix[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    t = transform.translation
    matrix[:3, 3] = [t.x, t.y, t.z]
    return matrix
