"""Reading the start of serialised (CDR) ROS 2 messages without deserialising them.

One reader for every place that looks inside raw message bytes: the header stamp of a bag's or a
subscription's message, and the node's zero-copy PointCloud2 parser. Alignment counts from
after the 4-byte encapsulation header, whose second byte says the byte order.
"""

from __future__ import annotations

import struct

from ..errors import FmvnetError
from .stamps import NS_PER_S


class CdrError(FmvnetError, ValueError):
    """Serialised message bytes are truncated or not CDR."""


class CdrReader:
    """Sequential CDR reader over ``raw`` (not copied; :meth:`octets` returns views of it)."""

    def __init__(self, raw: bytes | memoryview, what: str = "serialized message") -> None:
        self.view = memoryview(raw)
        self.what = what
        if len(self.view) < 4 or self.view[0] != 0 or self.view[1] not in (0, 1):
            raise CdrError(f"{what} is not CDR (encapsulation "
                           f"{bytes(self.view[:4]).hex() if len(self.view) >= 4 else 'missing'})")
        self.little_endian = self.view[1] == 1
        self._order = "<" if self.little_endian else ">"
        self.pos = 4

    def _take(self, size: int, align: int) -> int:
        self.pos += -(self.pos - 4) % align
        start = self.pos
        self.pos += size
        if self.pos > len(self.view):
            raise CdrError(f"{self.what} ends after {len(self.view)} bytes, needs {self.pos}")
        return start

    def u32(self) -> int:
        return struct.unpack_from(self._order + "I", self.view, self._take(4, 4))[0]

    def i32(self) -> int:
        return struct.unpack_from(self._order + "i", self.view, self._take(4, 4))[0]

    def u8(self) -> int:
        return self.view[self._take(1, 1)]

    def string(self) -> str:
        size = self.u32()
        start = self._take(size, 1)
        return bytes(self.view[start:start + max(size - 1, 0)]).decode("utf-8", errors="replace")

    def octets(self) -> memoryview:
        size = self.u32()
        start = self._take(size, 1)
        return self.view[start:start + size]

    def stamp(self) -> tuple[int, int]:
        """``builtin_interfaces/Time`` (sec, nanosec): the first member of a ``std_msgs/Header``."""
        return self.i32(), self.u32()


def header_stamp_ns(raw: bytes | memoryview) -> int:
    """Header stamp (ns) of a serialised message that starts with a ``std_msgs/Header``
    (PointCloud2, Image, ...)."""
    sec, nanosec = CdrReader(raw, "serialized message with a header").stamp()
    return sec * NS_PER_S + nanosec
