"""Writing bags: one atomic writer (:func:`open_bag_writer`), the sweeps of ``fmvnet kitti2bag``
(:func:`write_scan_bag`) and serialised messages as they are (:func:`write_raw_bag`).

A bag is written into ``<OUT>.partial/`` and moved to ``OUT`` only once complete, so an
interrupted or failed write never leaves a bag that looks finished.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ...support.interrupts import uninterrupted
from ...support.outputs import output_error
from .format import CLOUD_TYPE, METADATA_VERSION, STORAGES, TF_STATIC_TOPIC, TF_TOPIC, TF_TYPE, BagError, RawMessage, topic_name_problem, typestore
from .messages import bag_cloud_message, tf_message

if TYPE_CHECKING:
    from rosbags.interfaces import Connection, Qos
    from rosbags.rosbag2 import Writer

#: Added to dataset-relative times (KITTI ``times.txt`` starts at 0) so stamps are not in 1970:
#: 2011-10-03T00:00:00Z, the day KITTI odometry sequence 00 (raw drive 2011_10_03_drive_0027)
#: was recorded. ``fmvnet kitti2bag --time-offset`` overrides it.
DEFAULT_EPOCH_S = 1317600000.0


def _qos(depth: int, transient_local: bool) -> Qos:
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


class BagWriter:
    """Writes clouds and transforms into an open ``rosbags`` rosbag2 writer (see :func:`open_bag_writer`)."""

    def __init__(self, writer: Writer) -> None:
        self._writer = writer
        self._connections: dict[str, Connection] = {}

    def _connection(self, topic: str, msgtype: str, latched: bool = False) -> Connection:
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(
                topic,
                msgtype,
                typestore=typestore(),
                offered_qos_profiles=[_qos(1 if latched else 10, transient_local=latched)],
            )
        return self._connections[topic]

    def write_message(self, topic: str, msgtype: str, msg: Any, log_time_ns: int, latched: bool = False) -> None:
        data = typestore().serialize_cdr(msg, msgtype)
        self._writer.write(self._connection(topic, msgtype, latched), log_time_ns, data)

    def write_raw(self, message: RawMessage, latched: bool = False) -> None:
        """Write an already serialised message."""
        self._writer.write(self._connection(message.topic, message.msgtype, latched), message.log_time_ns, message.data)

    def write_cloud(self, topic: str, cloud: np.ndarray, stamp_ns: int, frame_id: str) -> None:
        """Write ``cloud`` as a PointCloud2 stamped and logged at ``stamp_ns``."""
        self.write_message(topic, CLOUD_TYPE, bag_cloud_message(cloud, stamp_ns, frame_id), stamp_ns)

    def write_tf(self, poses: Sequence[np.ndarray], stamp_ns: int, parents: Sequence[str], children: Sequence[str],
                 static: bool = False) -> None:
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
    scans: Iterable[BagScan],
    *,
    topic: str = "/velodyne_points",
    frame_id: str = "velodyne",
    world_frame: str = "world",
    static_transforms: Sequence[tuple[np.ndarray, str, str]] = (),
    storage: str = "mcap",
    on_scan: Callable[[int], object] | None = None,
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


def write_raw_bag(out: str | Path, messages: Iterable[RawMessage], storage: str = "mcap") -> int:
    """Write serialised :class:`RawMessage` s as a new bag (atomically, see :func:`open_bag_writer`);
    ``/tf_static`` gets latched QoS."""
    count = 0
    with open_bag_writer(out, storage) as writer:
        for message in messages:
            writer.write_raw(message, latched=message.topic == TF_STATIC_TOPIC)
            count += 1
    return count
