"""rosbag2 bags of LiDAR clouds, written and read without ROS (``rosbags`` serialises CDR in Python).

Bags hold ``sensor_msgs/PointCloud2`` clouds whose layout comes from
:mod:`fmvnet_core.scan.pointcloud`, plus ``tf2_msgs/TFMessage`` on ``/tf`` and ``/tf_static``.
They are written as rosbag2 metadata version 8 (what ROS 2 Jazzy's ``ros2 bag`` writes and
reads) in MCAP by default, so ``ros2 bag play`` and Foxglove open them.

- :mod:`.format`: what every bag holds and how it is named, and :class:`BagError`;
- :mod:`.messages`: the messages, built and read (PointCloud2 of a ``CloudBuffer``, TFMessage);
- :mod:`.writing`: the atomic writer (a bag appears only once complete), the sweeps of
  ``fmvnet kitti2bag``, serialised messages as they are;
- :mod:`.reading`: topics, clouds, transforms and serialised messages of a bag.

Import from ``fmvnet_core.data.bags``: the names below are its interface.
"""

from __future__ import annotations

from .format import (
                     CLOUD_TYPE,
                     METADATA_VERSION,
                     STORAGES,
                     TF_STATIC_TOPIC,
                     TF_TOPIC,
                     TF_TYPE,
                     TOPIC_MAX_LENGTH,
                     TOPIC_NAME_RULE,
                     BagError,
                     RawMessage,
                     topic_name_problem,
                     typestore,
)
from .messages import (
                     bag_cloud_message,
                     cloud_from_message,
                     deserialize,
                     message_buffer,
                     message_fields,
                     point_cloud2,
                     rotation_to_quaternion,
                     stamp_to_ns,
                     tf_message,
                     transform_to_matrix,
)
from .reading import BagCloud, bag_topics, cloud_topics, read_clouds, read_raw_messages, read_transforms, resolve_cloud_topic
from .writing import DEFAULT_EPOCH_S, BagScan, BagWriter, open_bag_writer, scan_cloud, write_raw_bag, write_scan_bag

__all__ = [
    "CLOUD_TYPE", "DEFAULT_EPOCH_S", "METADATA_VERSION", "STORAGES", "TF_STATIC_TOPIC", "TF_TOPIC", "TF_TYPE",
    "TOPIC_MAX_LENGTH", "TOPIC_NAME_RULE", "BagCloud", "BagError", "BagScan", "BagWriter", "RawMessage",
    "bag_cloud_message", "bag_topics", "cloud_from_message", "cloud_topics", "deserialize", "message_buffer",
    "message_fields", "open_bag_writer", "point_cloud2", "read_clouds", "read_raw_messages", "read_transforms",
    "resolve_cloud_topic", "rotation_to_quaternion", "scan_cloud", "stamp_to_ns", "tf_message", "topic_name_problem",
    "transform_to_matrix", "typestore", "write_raw_bag", "write_scan_bag",
]
