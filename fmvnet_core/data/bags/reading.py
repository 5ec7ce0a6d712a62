"""Reading bags: their topics, their clouds and transforms, and their messages as stored.

A bag that cannot be read (cut short, garbage ``metadata.yaml``, storage file missing) is a
:class:`~fmvnet_core.data.bags.format.BagError` naming the bag and what is wrong with it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ...scan import stamps
from .format import CLOUD_TYPE, TF_STATIC_TOPIC, TF_TOPIC, BagError, RawMessage, typestore
from .messages import cloud_from_message, transform_to_matrix

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader


@dataclass(frozen=True)
class BagCloud:
    """One PointCloud2 read from a bag."""

    topic: str
    stamp_ns: int  # header stamp
    log_time_ns: int  # time the message was recorded
    frame_id: str
    cloud: np.ndarray  # structured (N,) array, fields as in the message


@contextmanager
def _reader(bag: str | Path) -> Iterator[AnyReader]:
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


def _cloud_topics(reader: AnyReader) -> list[str]:
    return sorted({c.topic for c in reader.connections if c.msgtype == CLOUD_TYPE})


def cloud_topics(bag: str | Path) -> list[str]:
    """The PointCloud2 topics of a bag, sorted."""
    with _reader(bag) as reader:
        return _cloud_topics(reader)


def _choose_cloud_topic(
    bag: str | Path, clouds: list[str], topic: str | None, exclude: Sequence[str],
    accept: Callable[[str], bool] | None, what: str, option: str | None,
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
            msg: Any = reader.deserialize(raw, connection.msgtype)  # a generated message class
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
            message: Any = reader.deserialize(raw, connection.msgtype)  # a generated message class
            for tf in message.transforms:
                stamp = stamps.stamp_ns(tf.header)
                out.append((stamp, tf.header.frame_id, tf.child_frame_id, transform_to_matrix(tf.transform)))
    return out


def read_raw_messages(bag: str | Path, topics: Sequence[str] | None = None) -> list[RawMessage]:
    """Every message of a bag (or of ``topics``), serialised, in log-time order."""
    with _reader(bag) as reader:
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        return [
            RawMessage(c.topic, c.msgtype, log_time, bytes(raw))
            for c, log_time, raw in reader.messages(connections=connections)
        ]
