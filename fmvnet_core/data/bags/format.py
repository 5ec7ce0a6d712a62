"""What every bag of fmvnet holds and how it is named: the rosbag2 version and storages, the
message types and transform topics, the rule a recorded topic name follows, the message
definitions (one ``rosbags`` typestore), serialised messages as stored, and :class:`BagError`."""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Final

from ...errors import FmvnetError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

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
def typestore() -> Typestore:
    """The ROS 2 Jazzy message definitions (sensor_msgs, tf2_msgs, ...)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


@dataclass(frozen=True)
class RawMessage:
    """One serialised (CDR) message of a bag, as stored."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes
