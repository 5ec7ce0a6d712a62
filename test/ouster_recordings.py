"""Decoder for the real Ouster recordings in ``../shared/data`` (test support, not shipped).

OS-2-128 pcap + json and OS-0-128 ROS 1 bag: decoded here from the public packet format (Ouster
firmware user manual, "Lidar data format") and the recording's sensor-info json into one
destaggered frame; :func:`read_ouster_frame` keeps what ouster-ros publishes of it.
:func:`ouster_ros_original` (plain arrays in; :func:`ouster_ros_cloud` for the decodes here) lays
points out as ouster-ros publishes them (fields, dtypes, offsets, point_step as in ``os_point.h``).
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fmvnet_core.errors import DataError

# The recordings, relative to the shared data folder (../shared/data/SOURCES.md says where from).
OUSTER_PCAP = "ouster/pcaps/OS-2-128-U1_v2.3.0_1024x10"  # .pcap + .json
OUSTER_BAG = "ouster/bags/512x10_raw.bag"

# Ouster's "Lidar data format" (firmware user manual, FW 2.x), for the lidar profiles of the two
# recordings. A packet: a 32-byte header (packet type u16, frame id u16, ...), columns_per_packet
# columns, a 32-byte footer; a column: a 12-byte header (timestamp u64 ns, measurement id u16,
# status u16, bit 0 = valid) and one channel data block per beam.
OUSTER_PACKET_HEADER_BYTES = OUSTER_PACKET_FOOTER_BYTES = 32
OUSTER_FRAME_ID_BYTE = 2
OUSTER_COLUMN_HEADER = np.dtype([("timestamp_ns", "<u8"), ("measurement_id", "<u2"), ("status", "<u2")])
OUSTER_COLUMN_VALID = 0x1
OUSTER_LIDAR_PORT = 7502  # udp_port_lidar when the json names none


@dataclass(frozen=True)
class OusterChannel:
    """Where a channel sits in a pixel's data block: ``width`` little-endian bytes from byte
    ``offset``, ``bits`` low bits of them, shifted up by ``upshift`` (the low-data profile sends
    range in 8 mm and near-IR in 16-count steps)."""

    offset: int
    width: int
    bits: int
    upshift: int = 0


# Bytes per pixel and the channels each profile carries; a channel not listed is not sent.
OUSTER_PROFILES: dict[str, tuple[int, dict[str, OusterChannel]]] = {
    "RNG19_RFL8_SIG16_NIR16": (12, {"range": OusterChannel(0, 4, 19), "reflectivity": OusterChannel(4, 1, 8),
                                    "signal": OusterChannel(6, 2, 16), "near_ir": OusterChannel(8, 2, 16)}),
    "RNG15_RFL8_NIR8": (4, {"range": OusterChannel(0, 2, 15, upshift=3), "reflectivity": OusterChannel(2, 1, 8),
                            "near_ir": OusterChannel(3, 1, 8, upshift=4)}),
}
OUSTER_CHANNEL_DTYPES = {"range": np.uint32, "reflectivity": np.uint16, "signal": np.uint16, "near_ir": np.uint16}

# The libpcap file format: a 24-byte global header (its magic says byte order and whether record
# times are in us or ns), then per packet a 16-byte record header (seconds, sub-seconds, captured
# length, original length) and the captured bytes: here Ethernet II, IPv4, UDP.
PCAP_MAGICS = {b"\xd4\xc3\xb2\xa1": "<", b"\xa1\xb2\xc3\xd4": ">", b"\x4d\x3c\xb2\xa1": "<", b"\xa1\xb2\x3c\x4d": ">"}
PCAP_GLOBAL_HEADER_BYTES, PCAP_RECORD_HEADER_BYTES = 24, 16
PCAP_LINKTYPE_ETHERNET = 1
ETHERNET_HEADER_BYTES, ETHERTYPE_IPV4 = 14, 0x0800
IP_PROTOCOL_UDP, UDP_HEADER_BYTES = 17, 8

# ouster-ros's packet message (ouster_ros/msg/PacketMsg.msg), registered with rosbags.
OUSTER_PACKET_MSGTYPE, OUSTER_PACKET_MSG_DEFINITION = "ouster_ros/msg/PacketMsg", "uint8[] buf\n"


@dataclass(frozen=True)
class OusterFrame:
    """One complete Ouster frame as ouster-ros organises it: row = beam (row 0 the top beam,
    ouster-ros's ``ring``), columns destaggered (one azimuth per column); every image ``(H, W)``.

    ``xyz`` is in the sensor frame in metres (Ouster's XYZ look-up table, :func:`ouster_xyz_lut`),
    as ouster-ros publishes with ``point_cloud_frame: os_sensor``; its default ``os_lidar``
    differs by the metadata's lidar_to_sensor_transform (a half turn about z and a z offset).
    Pixels with no return (``range_mm == 0``) are (0, 0, 0), as Ouster's own ``cartesian`` gives
    them. Channels the lidar profile does not send are zeros, as ouster-ros fills them."""

    sensor: str
    xyz: np.ndarray  # (H, W, 3) float32
    range_mm: np.ndarray  # uint32
    signal: np.ndarray  # uint16
    reflectivity: np.ndarray  # uint16
    near_ir: np.ndarray  # uint16
    timestamp_ns: np.ndarray  # uint64: the measurement time of each pixel's column
    column_timestamp_ns: np.ndarray  # (W,) uint64, in measurement (staggered) order
    beam_altitude_deg: np.ndarray  # (H,) float64, the metadata's beam angles

    @property
    def shape(self) -> tuple[int, int]:
        return self.range_mm.shape

    @property
    def missing(self) -> np.ndarray:
        return self.range_mm == 0

    @property
    def ring(self) -> np.ndarray:
        """ouster-ros's ``ring`` of every pixel: its row (beam index, top beam first)."""
        return np.broadcast_to(np.arange(self.shape[0], dtype=np.uint16)[:, None], self.shape)


@dataclass(frozen=True)
class OusterColumns:
    """Every column of a run of lidar packets, in packet order (staggered, as measured)."""

    frame_id: np.ndarray  # (N,) uint16: the frame id of the column's packet
    header: np.ndarray  # (N,) OUSTER_COLUMN_HEADER
    channels: dict[str, np.ndarray]  # name -> (N, H), only the channels the profile sends


def ouster_section(metadata: dict, name: str) -> dict:
    """A section of Ouster's sensor-info json (``beam_intrinsics``, ``lidar_data_format``, ...).
    The older json (FW 2.0-2.3 pcaps) is flat, its lidar_data_format named ``data_format``."""
    if name in metadata:
        return metadata[name]
    return metadata["data_format"] if name == "lidar_data_format" else metadata


def ouster_profile(data_format: dict) -> tuple[int, dict[str, OusterChannel]]:
    """(bytes per pixel, channels) of the json's ``udp_profile_lidar``."""
    profile = data_format.get("udp_profile_lidar", "LEGACY")
    if profile not in OUSTER_PROFILES:
        raise DataError(f"Ouster udp_profile_lidar {profile!r} is not decoded here (decoded: "
                        f"{', '.join(OUSTER_PROFILES)}); add its channel layout to OUSTER_PROFILES")
    return OUSTER_PROFILES[profile]


def decode_ouster_packets(packets: np.ndarray, data_format: dict) -> OusterColumns:
    """The columns of lidar packets ``(P, packet bytes)`` uint8 in the json's ``data_format``."""
    pixel_bytes, channels = ouster_profile(data_format)
    columns, beams = data_format["columns_per_packet"], data_format["pixels_per_column"]
    column_bytes = OUSTER_COLUMN_HEADER.itemsize + beams * pixel_bytes
    packet_bytes = OUSTER_PACKET_HEADER_BYTES + columns * column_bytes + OUSTER_PACKET_FOOTER_BYTES
    if packets.ndim != 2 or packets.shape[1] != packet_bytes:
        raise DataError(f"Ouster lidar packets of shape {packets.shape}: {data_format['udp_profile_lidar']} with "
                        f"{columns} columns of {beams} pixels makes packets of {packet_bytes} bytes")
    frame_id = packets[:, OUSTER_FRAME_ID_BYTE:OUSTER_FRAME_ID_BYTE + 2].copy().view("<u2")[:, 0]
    body = packets[:, OUSTER_PACKET_HEADER_BYTES:packet_bytes - OUSTER_PACKET_FOOTER_BYTES]
    body = body.reshape(-1, column_bytes)
    header = body[:, :OUSTER_COLUMN_HEADER.itemsize].copy().view(OUSTER_COLUMN_HEADER)[:, 0]
    pixels = body[:, OUSTER_COLUMN_HEADER.itemsize:].reshape(len(body), beams, pixel_bytes)
    decoded = {}
    for name, channel in channels.items():
        raw = pixels[..., channel.offset:channel.offset + channel.width].copy().view(f"<u{channel.width}")[..., 0]
        value = raw.astype(OUSTER_CHANNEL_DTYPES[name]) & ((1 << channel.bits) - 1)
        decoded[name] = value << channel.upshift
    return OusterColumns(np.repeat(frame_id, columns), header, decoded)


def ouster_window(data_format: dict) -> np.ndarray:
    """The measurement ids the sensor sends, in order: the json's ``column_window`` (inclusive,
    wrapping past the last column)."""
    first, last = data_format["column_window"]
    width = data_format["columns_per_frame"]
    return np.arange(first, first + (last - first) % width + 1) % width


def complete_ouster_frames(columns: OusterColumns, data_format: dict) -> list[int]:
    """The frame ids with a valid column for every measurement id of the column window."""
    window = ouster_window(data_format)
    valid = (columns.header["status"] & OUSTER_COLUMN_VALID) != 0
    return [int(frame) for frame in np.unique(columns.frame_id)
            if np.isin(window, columns.header["measurement_id"][valid & (columns.frame_id == frame)]).all()]


def destagger(image: np.ndarray, pixel_shift_by_row: list[int]) -> np.ndarray:
    """Measurement-order image ``(H, W, ...)`` to one azimuth per column: row u's column c is
    measured at column c - pixel_shift_by_row[u] (mod W)."""
    height, width = image.shape[:2]
    source = (np.arange(width)[None, :] - np.asarray(pixel_shift_by_row)[:, None]) % width
    return image[np.arange(height)[:, None], source]


def ouster_xyz_lut(metadata: dict) -> tuple[np.ndarray, np.ndarray]:
    """Ouster's XYZ look-up table ("Lidar Range to XYZ", firmware user manual): per pixel of a
    measurement-order image ``(H, W, 3)``, the beam's unit direction and the beam origin's offset,
    metres in the sensor frame, so that xyz = range_mm * direction + offset.

    The beam leaves its origin, beam_to_lidar's translation off the lidar axis, at the encoder
    angle of its column plus its beam azimuth; lidar_to_sensor then moves both into the sensor frame."""
    beams, data_format = ouster_section(metadata, "beam_intrinsics"), ouster_section(metadata, "lidar_data_format")
    width = data_format["columns_per_frame"]
    if "beam_to_lidar_transform" in beams:
        along_x, along_z = np.array(beams["beam_to_lidar_transform"], np.float64).reshape(4, 4)[[0, 2], 3]
    else:  # the older json states only the beam origin's offset along x
        along_x, along_z = float(beams["lidar_origin_to_beam_origin_mm"]), 0.0
    origin_distance = np.hypot(along_x, along_z)
    encoder = 2 * np.pi * (1 - np.arange(width) / width)[None, :]
    azimuth = np.radians(beams["beam_azimuth_angles"])[:, None]
    altitude = np.radians(beams["beam_altitude_angles"])[:, None]
    direction = np.stack(np.broadcast_arrays(np.cos(encoder - azimuth) * np.cos(altitude),
                                             np.sin(encoder - azimuth) * np.cos(altitude), np.sin(altitude)), axis=-1)
    offset = np.stack(np.broadcast_arrays(np.cos(encoder) * along_x, np.sin(encoder) * along_x,
                                          np.full(altitude.shape, along_z)), axis=-1)
    offset = offset - direction * origin_distance
    to_sensor = np.array(ouster_section(metadata, "lidar_intrinsics")["lidar_to_sensor_transform"],
                         np.float64).reshape(4, 4)
    rotation, translation = to_sensor[:3, :3], to_sensor[:3, 3]
    return direction @ rotation.T / 1000.0, (offset @ rotation.T + translation) / 1000.0


def ouster_frame(columns: OusterColumns, metadata: dict, source: Path) -> OusterFrame:
    """The one complete frame among ``columns`` (of ``source``), destaggered."""
    data_format = ouster_section(metadata, "lidar_data_format")
    frames = complete_ouster_frames(columns, data_format)
    if len(frames) != 1:
        raise DataError(f"{source}: {len(frames)} complete Ouster frames, expected exactly one")
    height, width = data_format["pixels_per_column"], data_format["columns_per_frame"]
    chosen = np.flatnonzero(columns.frame_id == frames[0])
    measurement_id = columns.header["measurement_id"][chosen]
    column_timestamp = np.zeros(width, np.uint64)
    column_timestamp[measurement_id] = columns.header["timestamp_ns"][chosen]
    images = {name: np.zeros((height, width), dtype) for name, dtype in OUSTER_CHANNEL_DTYPES.items()}
    for name, values in columns.channels.items():
        images[name][:, measurement_id] = values[chosen].T
    direction, offset = ouster_xyz_lut(metadata)
    xyz = np.where(images["range"][..., None] == 0, 0.0, images["range"][..., None] * direction + offset)
    shift = data_format["pixel_shift_by_row"]
    return OusterFrame(
        sensor=str(ouster_section(metadata, "sensor_info")["prod_line"]),
        xyz=destagger(xyz, shift).astype(np.float32),
        range_mm=destagger(images["range"], shift),
        signal=destagger(images["signal"], shift),
        reflectivity=destagger(images["reflectivity"], shift),
        near_ir=destagger(images["near_ir"], shift),
        timestamp_ns=destagger(np.broadcast_to(column_timestamp, (height, width)), shift),
        column_timestamp_ns=column_timestamp,
        beam_altitude_deg=np.asarray(ouster_section(metadata, "beam_intrinsics")["beam_altitude_angles"], np.float64),
    )


def read_pcap_udp(path: Path, port: int) -> list[bytes]:
    """The payloads of the UDP datagrams to ``port`` in a libpcap file of Ethernet frames.

    Ouster sensors send their lidar packets as single jumbo datagrams; a fragmented one (a
    capture behind a 1500-byte MTU) is refused, not reassembled."""
    blob = path.read_bytes()
    order = PCAP_MAGICS.get(blob[:4])
    if order is None:
        raise DataError(f"{path}: magic {blob[:4].hex()} is not a libpcap file (pcapng is not read)")
    (linktype,) = struct.unpack_from(order + "I", blob, 20)
    if linktype != PCAP_LINKTYPE_ETHERNET:
        raise DataError(f"{path}: pcap link type {linktype}, only Ethernet ({PCAP_LINKTYPE_ETHERNET}) is read")
    payloads, position = [], PCAP_GLOBAL_HEADER_BYTES
    while position < len(blob):
        (captured,) = struct.unpack_from(order + "I", blob, position + 8)
        frame = blob[position + PCAP_RECORD_HEADER_BYTES:position + PCAP_RECORD_HEADER_BYTES + captured]
        if len(frame) < captured:
            raise DataError(f"{path}: truncated: the record at byte {position} needs {captured} bytes")
        position += PCAP_RECORD_HEADER_BYTES + captured
        (ethertype,) = struct.unpack_from(">H", frame, 12)
        ip = frame[ETHERNET_HEADER_BYTES:]
        if ethertype != ETHERTYPE_IPV4 or ip[9] != IP_PROTOCOL_UDP:
            continue
        flags_fragment = struct.unpack_from(">H", ip, 6)[0]
        udp = ip[(ip[0] & 0x0F) * 4:]
        (destination,) = struct.unpack_from(">H", udp, 2)
        if destination != port:
            continue
        if flags_fragment & 0x3FFF:  # more fragments, or a fragment offset
            raise DataError(f"{path}: a fragmented UDP datagram to port {port} (fragments are not reassembled)")
        payloads.append(udp[UDP_HEADER_BYTES:])
    return payloads


def read_ouster_bag(bag: Path) -> tuple[list[bytes], dict]:
    """(the ``ouster_ros/msg/PacketMsg`` lidar packets, the sensor-info json on the metadata
    topic) of a ROS 1 bag recorded from ouster-ros."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_types_from_msg

    from fmvnet_core.data.bags import typestore

    store = typestore()
    store.register(get_types_from_msg(OUSTER_PACKET_MSG_DEFINITION, OUSTER_PACKET_MSGTYPE))
    with AnyReader([bag], default_typestore=store) as reader:
        lidar = [c for c in reader.connections if c.msgtype == OUSTER_PACKET_MSGTYPE and c.topic.endswith("lidar_packets")]
        strings = [c for c in reader.connections if c.msgtype == "std_msgs/msg/String"]
        if not lidar or not strings:
            raise DataError(f"{bag}: needs a */lidar_packets topic of {OUSTER_PACKET_MSGTYPE} and a metadata topic of "
                            f"std_msgs/msg/String (topics: {sorted(c.topic for c in reader.connections)})")
        message: Any = next(reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(strings))
        packets = [bytes(reader.deserialize(raw, c.msgtype).buf) for c, _, raw in reader.messages(lidar)]
    return packets, json.loads(message.data)


def read_ouster_packets(recording: Path, metadata: Path | None = None) -> tuple[np.ndarray, dict]:
    """(lidar packets ``(P, bytes)`` uint8, sensor-info json) of an Ouster recording: a pcap with
    its ``metadata`` json, or a ROS 1 bag of ``ouster_ros`` packets whose metadata topic carries it."""
    if metadata is None:
        payloads, info = read_ouster_bag(recording)
    else:
        info = json.loads(metadata.read_text())
        port = ouster_section(info, "config_params").get("udp_port_lidar") or OUSTER_LIDAR_PORT
        payloads = read_pcap_udp(recording, port)
    if len({len(payload) for payload in payloads}) != 1:
        raise DataError(f"{recording}: lidar packets of sizes {sorted({len(p) for p in payloads})}, expected one size")
    return np.frombuffer(b"".join(payloads), np.uint8).reshape(len(payloads), -1), info


def read_ouster_frame(recording: Path, metadata: Path | None = None) -> OusterFrame:
    """The one complete frame of an Ouster recording (:func:`read_ouster_packets`)."""
    packets, info = read_ouster_packets(recording, metadata)
    return ouster_frame(decode_ouster_packets(packets, ouster_section(info, "lidar_data_format")), info, recording)


# ouster-ros ``ouster_ros::Point`` (os_point.h): PCL_ADD_POINT4D pads x, y, z to 16 bytes and
# EIGEN_ALIGN16 rounds the struct up to 48.
OUSTER_ROS_ORIGINAL = np.dtype({
    "names": ["x", "y", "z", "intensity", "t", "reflectivity", "ring", "ambient", "range"],
    "formats": ["<f4", "<f4", "<f4", "<f4", "<u4", "<u2", "<u2", "<u2", "<u4"],
    "offsets": [0, 4, 8, 16, 20, 24, 26, 28, 32],
    "itemsize": 48,
})


def ouster_ros_original(xyz: np.ndarray, range_mm: np.ndarray, signal: np.ndarray, reflectivity: np.ndarray,
                        near_ir: np.ndarray, timestamp_ns: np.ndarray) -> np.ndarray:
    """An organised ``(H, W)`` cloud in ouster-ros's default ``original`` point type.

    As ouster-ros's ``scan_to_cloud_f``: x, y, z NaN where the range is 0 (its ``cartesianT``
    with the default ``min_range`` 0), ``ring`` = row, ``intensity`` = signal, ``ambient`` =
    near-IR, ``t`` = ns since the frame's first column."""
    cloud = np.zeros(range_mm.shape, OUSTER_ROS_ORIGINAL)
    missing = range_mm == 0
    for axis, name in enumerate("xyz"):
        cloud[name] = np.where(missing, np.float32(np.nan), xyz[..., axis])
    cloud["intensity"] = signal
    cloud["t"] = timestamp_ns - timestamp_ns.min()
    cloud["reflectivity"] = reflectivity
    cloud["ring"] = np.arange(range_mm.shape[0])[:, None]
    cloud["ambient"] = near_ir
    cloud["range"] = range_mm
    return cloud


def ouster_ros_cloud(frame: OusterFrame) -> np.ndarray:
    """``frame`` as ouster-ros publishes it by default (:func:`ouster_ros_original`)."""
    return ouster_ros_original(frame.xyz, frame.range_mm, frame.signal, frame.reflectivity, frame.near_ir,
                               frame.timestamp_ns)
