"""rosbag2 bags of LiDAR clouds, written and read without ROS (``rosbags`` serialises CDR in Python).

Bags hold ``sensor_msgs/PointCloud2`` clouds whose layout comes from
:mod:`fmvnet_core.scan.pointcloud`, plus ``tf2_msgs/TFMessage`` on ``/tf`` and ``/tf_static``.
They are written as rosbag2 metadata version 8 (what ROS 2 Jazzy's ``ros2 bag`` writes and
reads) in MCAP by default, so ``ros2 bag play`` and Foxglove open them.

A bag is written into ``<OUT>.partial/`` and moved to ``OUT`` only once complete, so an
interrupted or failed write never leaves a bag that looks finished (:func:`open_bag_writer`).
A bag that cannot be read (cut short, garbage ``metadata.yaml``, storage file missing) is a
:class:`BagError` naming the bag and what is wrong with it.
"""

from __future__ import annotations

import re
import shutil
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable, Final, Iterator, Sequence

import numpy as np

from ..errors import FmvnetError
from ..scan import stamps
from ..support.interrupts import uninterrupted
from ..support.outputs import output_error
from ..scan.pointcloud import CloudBuffer, Field, array_to_cloud, cloud_to_array

#: Added to dataset-relative times (KITTI ``times.txt`` starts at 0) so stamps are not in 1970:
#: 2011-10-03T00:00:00Z, the day KITTI odometry sequence 00 (raw drive 2011_10_03_drive_0027)
#: was recorded. ``fmvnet kitti2bag --time-offset`` overrides it.
DEFAULT_EPOCH_S = 1317600000.0
#: rosbag2 metadata version of ROS 2 Jazzy.
METADATA_VERSION: Final = 8
STORAGES = ("mcap", "sqlite3")
CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"
TF_TYPE = "tf2_msgs/msg/TFMessage"
TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"


class BagError(FmvnetError, ValueError):
    """A bag is missing, unreadable or lacks what was asked of it; the message says which."""


#: Longest fully qualified ROS 2 topic name: 255 characters of a DDS topic name less the 8 that
#: rmw keeps for its prefixes (``rt/``, ``rq/``, ...) and suffixes (rmw ``RMW_TOPIC_MAX_NAME_LENGTH``).
TOPIC_MAX_LENGTH: Final = 255 - 8
TOPIC_NAME_RULE: Final = ("a ROS 2 topic name is '/' then '/'-separated tokens of letters, digits and '_', "
                          "none starting with a digit, e.g. /velodyne_points")
_TOPIC_CHARACTER = re.compile(r"[A-Za-z0-9_/]")


def topic_name_problem(name: str) -> str | None:
    """What is wrong with ``name`` as the fully qualified topic name a bag records (the rule of
    rmw's ``rmw_validate_full_topic_name``, from the ROS 2 design article "Topic and Service name
    mapping to DDS"), ending with :data:`TOPIC_NAME_RULE`; None when it is valid."""
    if not name:
        return f"it is empty; {TOPIC_NAME_RULE}"
    problems = []
    if bad := sorted({c for c in name if not _TOPIC_CHARACTER.fullmatch(c)}):
        problems.append("it contains " + ", ".join(repr(c) for c in bad))
    if not name.startswith("/"):
        problems.append("it does not start with '/' (a bag records fully qualified names)")
    if name.endswith("/"):
        problems.append("it ends with '/'")
    if "//" in name:
        problems.append("it contains '//'")
    if any(token[:1].isdigit() for token in name.split("/")):
        problems.append("a token starts with a digit")
    if len(name) > TOPIC_MAX_LENGTH:
        problems.append(f"it has {len(name)} characters, more than {TOPIC_MAX_LENGTH}")
    if not problems:
        return None
    return f"{', '.join(problems)}; {TOPIC_NAME_RULE}"


@lru_cache(maxsize=1)
def typestore():
    """The ROS 2 Jazzy message definitions (sensor_msgs, tf2_msgs, ...)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _qos(depth: int, transient_local: bool):
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    default = QosTime(0, 0)  # RMW_DURATION_UNSPECIFIED: the rmw default (infinite)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline=default,
        lifespan=default,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=default,
        avoid_ros_namespace_conventions=False,
    )


def stamp_to_ns(seconds: float) -> int:
    """Seconds (float) -> integer nanoseconds, rounded to the microsecond that float64 keeps."""
    return int(round(seconds * 1e6)) * 1000


def _time_msg(ns: int):
    time_type = typestore().types["builtin_interfaces/msg/Time"]
    sec, nanosec = stamps.sec_nanosec(ns)
    return time_type(sec=sec, nanosec=nanosec)


def _header(stamp_ns: int, frame_id: str):
    header_type = typestore().types["std_msgs/msg/Header"]
    return header_type(stamp=_time_msg(stamp_ns), frame_id=frame_id)


def message_fields(msg) -> tuple[Field, ...]:
    """The :class:`~fmvnet_core.scan.pointcloud.Field` s of a PointCloud2 message (any message type
    with ``name, offset, datatype, count`` fields: ``rosbags`` or rclpy)."""
    return tuple(Field(f.name, f.offset, f.datatype, f.count) for f in msg.fields)


def point_cloud2(header, fields: Sequence[Field], point_step: int, data, width: int, height: int = 1,
                 is_dense: bool = True):
    """A little-endian ``rosbags`` PointCloud2 around ``data`` (any buffer of
    ``width * height * point_step`` bytes, viewed, not copied) with packed rows."""
    types = typestore().types
    point_field = types["sensor_msgs/msg/PointField"]
    return types[CLOUD_TYPE](
        header=header,
        height=height,
        width=width,
        fields=[point_field(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count) for f in fields],
        is_bigendian=False,
        point_step=point_step,
        row_step=point_step * width,
        data=np.frombuffer(data, dtype=np.uint8),
        is_dense=is_dense,
    )


def bag_cloud_message(cloud: np.ndarray, stamp_ns: int, frame_id: str):
    """An unorganised (height 1) rosbags PointCloud2 message holding the structured array ``cloud``
    (``fmvnet_ros.messages.array_message`` is the rclpy one)."""
    fields, point_step, data = array_to_cloud(cloud)
    return point_cloud2(_header(stamp_ns, frame_id), fields, point_step, data, len(cloud))


def cloud_from_message(msg) -> np.ndarray:
    """The structured ``(height * width,)`` array of a (deserialised) PointCloud2 message: a
    view of its buffer where rows are packed (:func:`~fmvnet_core.scan.pointcloud.cloud_to_array`)."""
    return cloud_to_array(message_buffer(msg))


def message_buffer(msg) -> CloudBuffer:
    """The :class:`~fmvnet_core.scan.pointcloud.CloudBuffer` of a (deserialised) PointCloud2 message,
    rclpy's or rosbags'; its data is the message's own buffer."""
    return CloudBuffer(msg.data, tuple(message_fields(msg)), msg.width, msg.height, msg.point_step, msg.row_step,
                       bool(msg.is_bigendian), bool(msg.is_dense))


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
    return np.where(q[..., 3:4] < 0, -q, q)


def tf_message(poses: Sequence[np.ndarray], stamp_ns: int, parents: Sequence[str], children: Sequence[str]):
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


def transform_to_matrix(transform) -> np.ndarray:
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


class BagWriter:
    """Writes clouds and transforms into an open ``rosbags`` rosbag2 writer (see :func:`open_bag_writer`)."""

    def __init__(self, writer):
        self._writer = writer
        self._connections: dict[str, object] = {}

    def _connection(self, topic: str, msgtype: str, latched: bool = False):
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(
                topic,
                msgtype,
                typestore=typestore(),
                offered_qos_profiles=[_qos(1 if latched else 10, transient_local=latched)],
            )
        return self._connections[topic]

    def write_message(self, topic: str, msgtype: str, msg, log_time_ns: int, latched: bool = False) -> None:
        data = typestore().serialize_cdr(msg, msgtype)
        self._writer.write(self._connection(topic, msgtype, latched), log_time_ns, data)

    def write_raw(self, message: "RawMessage", latched: bool = False) -> None:
        """Write an already serialised message."""
        self._writer.write(self._connection(message.topic, message.msgtype, latched), message.log_time_ns, message.data)

    def write_cloud(self, topic: str, cloud: np.ndarray, stamp_ns: int, frame_id: str) -> None:
        """Write ``cloud`` as a PointCloud2 stamped and logged at ``stamp_ns``."""
        self.write_message(topic, CLOUD_TYPE, bag_cloud_message(cloud, stamp_ns, frame_id), stamp_ns)

    def write_tf(self, poses: Sequence[np.ndarray], stamp_ns: int, parents: Sequence[str], children: Sequence[str], static: bool = False) -> None:
        msg = tf_message(poses, stamp_ns, parents, children)
        topic = TF_STATIC_TOPIC if static else TF_TOPIC
        self.write_message(topic, TF_TYPE, msg, stamp_ns, latched=static)


@contextmanager
def open_bag_writer(out: str | Path, storage: str = "mcap") -> Iterator[BagWriter]:
    """A :class:`BagWriter` for a new bag at ``out``, which appears only if the block succeeds.

    The bag is written as ``<out>.partial/<name>/`` and renamed to ``out`` after its
    ``metadata.yaml`` is complete; on any exception (KeyboardInterrupt and
    :class:`~fmvnet_core.support.interrupts.Interrupted` included) the partial folder is deleted, with
    signals held until it is gone, and the exception propagates. ``out`` must not exist; an
    :class:`~fmvnet_core.errors.OutputError` when its folder cannot be made there.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    if storage not in STORAGES:
        raise BagError(f"unknown bag storage {storage!r}; choose one of {', '.join(STORAGES)}")
    out = Path(out)
    if out.exists():
        raise BagError(f"{out} exists already; remove it or choose another output path")
    partial = out.with_name(out.name + ".partial")
    try:
        if partial.exists():
            shutil.rmtree(partial)  # left by a process that was killed outright (SIGKILL)
        partial.mkdir(parents=True)
    except OSError as err:
        raise output_error(out, err, "the bag") from err
    writer = None
    try:
        writer = Writer(
            partial / out.name,
            version=METADATA_VERSION,
            storage_plugin=StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3,
        )
        # A non-empty custom_data map: an empty one is written as ``custom_data: null``, which
        # yaml-cpp may refuse to read as the map rosbag2 expects. The tag names this module as it
        # was named when bags were first written (fmvnet_core.bags), so bags stay as they were.
        writer.set_custom_data("fmvnet.writer", "fmvnet_core.bags")
        writer.open()
        yield BagWriter(writer)
        writer.close()
        (partial / out.name).rename(out)
        partial.rmdir()
    except BaseException:
        with uninterrupted():
            if writer is not None and writer.storage is not None:
                writer.abort()
            shutil.rmtree(partial, ignore_errors=True)
        raise


@dataclass(frozen=True)
class BagCloud:
    """One PointCloud2 read from a bag."""

    topic: str
    stamp_ns: int  # header stamp
    log_time_ns: int  # time the message was recorded
    frame_id: str
    cloud: np.ndarray  # structured (N,) array, fields as in the message


@contextmanager
def _reader(bag: str | Path):
    """An open ``rosbags`` AnyReader of ``bag``; what it raises about the bag, on opening or
    while reading messages, becomes a one-line :class:`BagError`."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError

    bag = Path(bag)
    if not (bag / "metadata.yaml").is_file():
        raise BagError(f"{bag}: not a rosbag2 bag folder (no metadata.yaml)")
    try:
        with AnyReader([bag], default_typestore=typestore()) as reader:
            yield reader
    except (AnyReaderError, ReaderError) as err:
        # rosbags quotes YAML parser errors over several lines; the first says what and where.
        reason = str(err).strip().splitlines()[0].rstrip(":.") if str(err).strip() else type(err).__name__
        raise BagError(f"{bag}: cannot read the bag: {reason}; it is damaged or incomplete: "
                       "copy or record it again") from err


def bag_topics(bag: str | Path) -> dict[str, tuple[str, int]]:
    """topic -> (message type, message count) of a bag."""
    with _reader(bag) as reader:
        return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}


def _cloud_topics(reader) -> list[str]:
    return sorted({c.topic for c in reader.connections if c.msgtype == CLOUD_TYPE})


def cloud_topics(bag: str | Path) -> list[str]:
    """The PointCloud2 topics of a bag, sorted."""
    with _reader(bag) as reader:
        return _cloud_topics(reader)


def _choose_cloud_topic(
    bag, clouds: list[str], topic: str | None, exclude: Sequence[str], accept: Callable[[str], bool] | None,
    what: str, option: str | None,
) -> str:
    if topic is not None:
        if topic not in clouds:
            raise BagError(f"{bag}: no PointCloud2 topic {topic!r} (has: {', '.join(clouds) or 'none'})")
        return topic
    found = [t for t in clouds if t not in exclude and (accept is None or accept(t))]
    if len(found) != 1:
        raise BagError(
            f"{bag}: {len(found) or 'no'} {what}"
            + (f" ({', '.join(found)}); choose one" + (f" with {option}" if option else "") if found else "")
        )
    return found[0]


def resolve_cloud_topic(
    bag: str | Path,
    topic: str | None = None,
    *,
    exclude: Sequence[str] = (),
    accept: Callable[[str], bool] | None = None,
    what: str = "PointCloud2 topics",
    option: str | None = "--topic",
) -> str:
    """The cloud topic to read from ``bag``: ``topic`` when given (it must be a PointCloud2
    topic of the bag), else the bag's only PointCloud2 topic outside ``exclude`` for which
    ``accept(topic)`` holds; a :class:`BagError` otherwise, describing the candidates as ``what``
    and naming ``option`` as the way to choose."""
    return _choose_cloud_topic(bag, cloud_topics(bag), topic, exclude, accept, what, option)


def read_clouds(bag: str | Path, topic: str | None = None) -> Iterator[BagCloud]:
    """The PointCloud2 messages of ``topic`` (default: the bag's only cloud topic) in log order."""
    with _reader(bag) as reader:
        topic = _choose_cloud_topic(bag, _cloud_topics(reader), topic, (), None, "PointCloud2 topics", None)
        connections = [c for c in reader.connections if c.topic == topic]
        for connection, log_time, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            yield BagCloud(
                topic=topic,
                stamp_ns=stamps.stamp_ns(msg.header),
                log_time_ns=log_time,
                frame_id=msg.header.frame_id,
                cloud=cloud_from_message(msg),
            )


def read_transforms(bag: str | Path, static: bool = False) -> list[tuple[int, str, str, np.ndarray]]:
    """(stamp ns, parent, child, 4x4 pose) of every transform on ``/tf`` (or ``/tf_static``)."""
    topic = TF_STATIC_TOPIC if static else TF_TOPIC
    out = []
    with _reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        for connection, _, raw in reader.messages(connections=connections):
            for tf in reader.deserialize(raw, connection.msgtype).transforms:
                stamp = stamps.stamp_ns(tf.header)
                out.append((stamp, tf.header.frame_id, tf.child_frame_id, transform_to_matrix(tf.transform)))
    return out


@dataclass(frozen=True)
class BagScan:
    """One sweep to write: points with their rings and per-point times, and the sensor pose."""

    stamp_ns: int
    points: np.ndarray  # (N, 4) float32 x, y, z, intensity
    ring_index: np.ndarray  # (N,) ring of each point
    time: np.ndarray  # (N,) float32 seconds from the start of the sweep
    labels: np.ndarray | None = None  # (N,) uint32 raw SemanticKITTI-style labels
    pose: np.ndarray | None = None  # (4, 4) sensor pose in the world frame


def scan_cloud(points: np.ndarray, ring_index: np.ndarray, time: np.ndarray, labels: np.ndarray | None = None) -> np.ndarray:
    """Structured cloud with fields x, y, z, intensity, time (float32), ring (uint16) and, when
    labels are given, label (uint16: the raw class id, the low 16 bits). Every field sits at a
    multiple of its size (point_step 22, or 24 with labels)."""
    n = len(points)
    for name, values in (("ring_index", ring_index), ("time", time), ("labels", labels)):
        if values is not None and len(values) != n:
            raise BagError(f"{name} has {len(values)} entries for {n} points")
    if np.asarray(ring_index).max(initial=0) > np.iinfo(np.uint16).max or np.asarray(ring_index).min(initial=0) < 0:
        raise BagError("ring indices do not fit the uint16 ring field")
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("time", "<f4"), ("ring", "<u2")]
    if labels is not None:
        fields.append(("label", "<u2"))
    cloud = np.empty(n, dtype=fields)
    for i, name in enumerate(("x", "y", "z", "intensity")):
        cloud[name] = points[:, i]
    cloud["ring"] = ring_index
    cloud["time"] = time
    if labels is not None:
        cloud["label"] = np.asarray(labels, dtype=np.uint32) & 0xFFFF
    return cloud


def write_scan_bag(
    out: str | Path,
    scans,
    *,
    topic: str = "/velodyne_points",
    frame_id: str = "velodyne",
    world_frame: str = "world",
    static_transforms: Sequence[tuple[np.ndarray, str, str]] = (),
    storage: str = "mcap",
    on_scan=None,
) -> int:
    """Write an iterable of :class:`BagScan` as a bag; returns the number of clouds written.

    Each scan gives one cloud on ``topic`` and, when it has a pose, one ``world_frame ->
    frame_id`` transform on ``/tf`` at the same stamp. ``static_transforms`` (pose of child in
    parent, parent, child) go once on ``/tf_static`` (latched QoS) at the first stamp.
    ``on_scan(count)`` is called after each scan with the number of scans written so far
    (progress reporting). The bag appears at
    ``out`` only when every scan was written (:func:`open_bag_writer`); a :class:`BagError` before
    anything is written when ``topic`` is not a valid topic name (:func:`topic_name_problem`).
    """
    problem = topic_name_problem(topic)
    if problem is not None:
        raise BagError(f"topic {topic!r}: {problem}")
    count = 0
    with open_bag_writer(out, storage) as writer:
        for scan in scans:
            if count == 0 and static_transforms:
                poses, parents, children = zip(*static_transforms)
                writer.write_tf(poses, scan.stamp_ns, parents, children, static=True)
            cloud = scan_cloud(scan.points, scan.ring_index, scan.time, scan.labels)
            writer.write_cloud(topic, cloud, scan.stamp_ns, frame_id)
            if scan.pose is not None:
                writer.write_tf([scan.pose], scan.stamp_ns, [world_frame], [frame_id])
            count += 1
            if on_scan is not None:
                on_scan(count)
        if count == 0:
            raise BagError("no scans to write")
    return count


@dataclass(frozen=True)
class RawMessage:
    """One serialised (CDR) message of a bag, as stored."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


def read_raw_messages(bag: str | Path, topics: Sequence[str] | None = None) -> list[RawMessage]:
    """Every message of a bag (or of ``topics``), serialised, in log-time order."""
    with _reader(bag) as reader:
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        return [
            RawMessage(c.topic, c.msgtype, log_time, bytes(raw))
            for c, log_time, raw in reader.messages(connections=connections)
        ]


def deserialize(data: bytes, msgtype: str):
    """A serialised ROS 2 message -> its ``rosbags`` message object."""
    return typestore().deserialize_cdr(data, msgtype)


def write_raw_bag(out: str | Path, messages, storage: str = "mcap") -> int:
    """Write serialised :class:`RawMessage` s as a new bag (atomically, see :func:`open_bag_writer`);
    ``/tf_static`` gets latched QoS."""
    count = 0
    with open_bag_writer(out, storage) as writer:
        for message in messages:
            writer.write_raw(message, latched=message.topic == TF_STATIC_TOPIC)
            count += 1
    return count
