"""Decoder for the real Velodyne VLP-16 recording in ``../shared/data`` (test support, not shipped).

A rosbag2 of ``velodyne_msgs/msg/VelodyneScan``, dual return: decoded here from the public packet
format (VLP-16 user manual, "Data Packet Format" and "Dual Return Mode"), cut into scans as nebula
cuts them, so the last scan can be checked against nebula's reference PCD of it
(:func:`read_nebula_pcd`). :func:`velodyne_xyzirt` and :func:`nebula_xyzircaedt` (plain arrays in;
:func:`velodyne_cloud`, :func:`nebula_cloud` for the decodes here) lay points out as the official
ROS 2 drivers publish them (ros-drivers ``velodyne_pointcloud`` ``pointcloudXYZIRT.cpp``, nebula
``point_types.hpp``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fmvnet_core.errors import DataError

# The recordings, relative to the shared data folder (../shared/data/SOURCES.md says where from).
VLP16_BAG = "velodyne_nebula/vlp16/1673400471837873222"
VLP16_REFERENCE = "velodyne_nebula/vlp16/1673400472138016708.pcd"  # nebula's decode of its last scan

VELODYNE_SCAN_TOPIC = "/velodyne_packets"
# velodyne_msgs (ros-drivers/velodyne), registered with rosbags from their .msg definitions.
VELODYNE_MSG_DEFINITIONS = {
    "velodyne_msgs/msg/VelodynePacket": "builtin_interfaces/Time stamp\nuint8[1206] data\n",
    "velodyne_msgs/msg/VelodyneScan": "std_msgs/Header header\nvelodyne_msgs/VelodynePacket[] packets\n",
}

PACKET_BYTES = 1206
BLOCKS = 12
BLOCK_BYTES = 100  # flag, azimuth, 32 x (distance, reflectivity)
BLOCK_FLAG = 0xEEFF  # bytes FF EE, little-endian
CHANNELS = 16
FIRINGS = 2  # firing sequences per block
RETURN_MODE_BYTE, PRODUCT_BYTE = 1204, 1205  # the two factory bytes
RETURN_MODES = {0x37: "strongest", 0x38: "last", 0x39: "dual"}
VLP16_PRODUCT_ID = 0x22
DISTANCE_UNIT_M = 0.002
# VLP-16 manual, "Laser ID and vertical angle": firing order interleaves the elevations.
VLP16_ELEVATION_DEG = np.array([-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15], np.float64)
# The ring both ROS drivers publish: the laser's rank by elevation, 0 = the bottom beam.
VLP16_RING = np.argsort(np.argsort(VLP16_ELEVATION_DEG)).astype(np.uint16)
FIRING_US, CHANNEL_US = 55.296, 2.304  # one firing sequence, one laser within it
BLOCK_US = FIRINGS * FIRING_US

# nebula's configuration for its VLP-16 decoder test (velodyne_ros_decoder_test_vlp16.cpp):
# ranges (min, max) m, and the cloud's azimuth window in centidegrees (cloud_min/max_angle 0/359).
NEBULA_RANGE_M = (0.3, 300.0)
NEBULA_AZIMUTH_WINDOW = (0, 35900)
# nebula's ReturnType (nebula_common.hpp).
NEBULA_RETURN = {"last": 1, "strongest": 3, "first_weak": 4, "last_weak": 5, "identical": 6,
                 "first_strongest": 9, "last_strongest": 10}

# One decoded return, in nebula's order (packet, block, firing, laser).
VLP16_RETURN = np.dtype([
    ("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("distance", "<f4"), ("intensity", "u1"),
    ("laser_id", "u1"), ("ring", "<u2"), ("azimuth_cdeg", "<u2"), ("return_type", "u1"),
    ("packet", "<i4"), ("time_s", "<f8"),
])


@dataclass(frozen=True)
class VelodynePackets:
    """The raw packets of a VelodyneScan recording, in recording order."""

    data: np.ndarray  # (P, 1206) uint8
    stamp_ns: np.ndarray  # (P,) int64: each packet's own stamp
    message: np.ndarray  # (P,) int: index of the VelodyneScan message that carried it
    message_stamp_ns: np.ndarray  # (M,) int64: each message's bag time (nebula names its PCDs so)


def read_velodyne_packets(bag: Path, topic: str = VELODYNE_SCAN_TOPIC) -> VelodynePackets:
    """Every packet of the ``velodyne_msgs/msg/VelodyneScan`` messages on ``topic`` of a rosbag2."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_types_from_msg

    from fmvnet_core.data.bags import typestore

    store = typestore()
    for name, definition in VELODYNE_MSG_DEFINITIONS.items():
        store.register(get_types_from_msg(definition, name))
    data, stamps, message, message_stamps = [], [], [], []
    with AnyReader([bag], default_typestore=store) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        if not connections:
            raise DataError(f"{bag}: no topic {topic!r} (topics: {sorted(c.topic for c in reader.connections)})")
        for index, (connection, bag_time, raw) in enumerate(reader.messages(connections)):
            scan: Any = reader.deserialize(raw, connection.msgtype)
            data += [packet.data for packet in scan.packets]
            stamps += [packet.stamp.sec * 1_000_000_000 + packet.stamp.nanosec for packet in scan.packets]
            message += [index] * len(scan.packets)
            message_stamps.append(bag_time)
    return VelodynePackets(np.stack(data), np.array(stamps, np.int64), np.array(message),
                           np.array(message_stamps, np.int64))


def read_vlp16_scans(bag: Path) -> tuple[VelodynePackets, np.ndarray, list[np.ndarray]]:
    """(packets, their returns (:func:`decode_vlp16`), nebula's scans of them (:func:`nebula_scans`))."""
    packets = read_velodyne_packets(bag)
    points = decode_vlp16(packets.data, packets.stamp_ns)
    return packets, points, nebula_scans(points, packets.data, packets.stamp_ns)


def xyz_of(points: np.ndarray) -> np.ndarray:
    """(N, 3) float32 x, y, z of decoded returns."""
    return np.stack([points["x"], points["y"], points["z"]], axis=-1)


def packet_return_mode(data: np.ndarray) -> str:
    """The return mode the factory bytes of VLP-16 packets ``(P, 1206)`` state (one for all)."""
    if data.ndim != 2 or data.shape[1] != PACKET_BYTES:
        raise DataError(f"VLP-16 packets of shape {data.shape}: each packet must be {PACKET_BYTES} bytes")
    products, modes = np.unique(data[:, PRODUCT_BYTE]), np.unique(data[:, RETURN_MODE_BYTE])
    if products.tolist() != [VLP16_PRODUCT_ID]:
        raise DataError(f"product id bytes {products.tolist()}: not VLP-16 packets ({VLP16_PRODUCT_ID})")
    if len(modes) != 1 or int(modes[0]) not in RETURN_MODES:
        raise DataError(f"return mode bytes {modes.tolist()}: expected one of {sorted(RETURN_MODES)}")
    return RETURN_MODES[int(modes[0])]


def block_azimuths(rotation: np.ndarray, dual: bool) -> tuple[np.ndarray, np.ndarray]:
    """Each block's base azimuth and the rotation over one block that interpolates within it,
    centidegrees, for ``rotation`` ``(P, 12)``, as nebula's VLP-16 decoder takes them.

    The manual interpolates each block from its own azimuth towards the next firing's. nebula
    steps to the block ``1 + dual`` ahead and carries that azimuth on as the next block's base,
    so in dual mode a pair's second block takes the next pair's azimuth with no interpolation,
    and the last pair's is not interpolated either. Kept here because it is what nebula publishes."""
    step = 2 if dual else 1
    blocks = np.arange(BLOCKS)
    base_index = np.where(blocks == 0, 0, np.minimum(blocks - 1 + step, BLOCKS - 1))
    base = rotation[:, base_index].astype(np.int64)
    ahead = rotation[:, np.minimum(blocks + step, BLOCKS - 1)].astype(np.int64)
    diff = np.where(blocks < BLOCKS - step, (36000 + ahead - base) % 36000, 0)
    if dual:  # the last block repeats the rotation of the block before the last pair
        diff[:, BLOCKS - 1] = diff[:, BLOCKS - step - 1]
    return base, diff


def decode_vlp16(data: np.ndarray, stamp_ns: np.ndarray) -> np.ndarray:
    """Every return of VLP-16 packets ``(P, 1206)`` that nebula keeps, in its order (packet,
    block, firing, laser): no empty returns, a dual pair's second return dropped where it repeats
    the first, ranges inside :data:`NEBULA_RANGE_M`, azimuths inside :data:`NEBULA_AZIMUTH_WINDOW`.

    x, y, z are in the ROS frame (x forward, y left): the sensor's azimuth turns clockwise."""
    mode = packet_return_mode(data)
    dual = mode == "dual"
    blocks = data[:, : BLOCKS * BLOCK_BYTES].reshape(len(data), BLOCKS, BLOCK_BYTES)
    flags = blocks[:, :, 0].astype(np.uint16) | blocks[:, :, 1].astype(np.uint16) << 8
    if (flags != BLOCK_FLAG).any():
        bad = np.argwhere(flags != BLOCK_FLAG)[0]
        raise DataError(f"packet {bad[0]} block {bad[1]}: flag 0x{flags[tuple(bad)]:04X}, not 0x{BLOCK_FLAG:04X}")
    rotation = blocks[:, :, 2].astype(np.uint16) | blocks[:, :, 3].astype(np.uint16) << 8
    channel_bytes = blocks[:, :, 4:].reshape(len(data), BLOCKS, FIRINGS * CHANNELS, 3)
    raw = channel_bytes[..., 0].astype(np.uint16) | channel_bytes[..., 1].astype(np.uint16) << 8
    intensity = channel_bytes[..., 2]
    partner = np.arange(BLOCKS) ^ 1  # dual mode: blocks 2k, 2k+1 hold one firing's two returns
    other_raw, other_intensity = raw[:, partner], intensity[:, partner]

    base, diff = block_azimuths(rotation, dual)
    slot = np.arange(FIRINGS * CHANNELS)
    laser, firing = slot % CHANNELS, slot // CHANNELS
    # float32 throughout, in nebula's order of operations, so that rounding lands on the same
    # centidegree (its sin/cos tables are indexed by it).
    fired_after_us = (laser * np.float32(CHANNEL_US) + firing * np.float32(FIRING_US)).astype(np.float32)
    azimuth_f = base[..., None].astype(np.float32) + (
        diff[..., None].astype(np.float32) * fired_after_us / np.float32(BLOCK_US))
    azimuth = (np.floor(azimuth_f.astype(np.float64) + 0.5).astype(np.int64) % 36000)
    distance = raw.astype(np.float32) * np.float32(DISTANCE_UNIT_M)

    low, high = NEBULA_AZIMUTH_WINDOW
    odd = (np.arange(BLOCKS) % 2 == 1)[None, :, None]
    keep = ((raw != 0) & ~(dual & odd & (raw == other_raw))
            & (distance > NEBULA_RANGE_M[0]) & (distance < NEBULA_RANGE_M[1])
            & ((base >= low) & (base <= high))[..., None] & (azimuth >= low) & (azimuth <= high))
    packet, block, slot_index = np.nonzero(keep)
    laser_id = laser[slot_index]

    elevation = np.radians(VLP16_ELEVATION_DEG).astype(np.float32)
    azimuth_kept = azimuth[keep]
    rotation_rad = np.radians(azimuth_kept * 0.01).astype(np.float32)
    distance_kept = distance[keep]
    xy = distance_kept * np.cos(elevation[laser_id])
    points = np.zeros(len(packet), VLP16_RETURN)
    points["x"] = xy * np.cos(rotation_rad)
    points["y"] = -(xy * np.sin(rotation_rad))
    points["z"] = distance_kept * np.sin(elevation[laser_id])
    points["distance"] = distance_kept
    points["intensity"] = intensity[keep]
    points["laser_id"] = laser_id
    points["ring"] = VLP16_RING[laser_id]
    points["azimuth_cdeg"] = azimuth_kept
    points["return_type"] = return_types(mode, raw[keep], other_raw[keep], intensity[keep], other_intensity[keep])
    points["packet"] = packet
    # The manual's firing time: in dual mode both blocks of a pair are one firing.
    firing_index = (block - block % 2 if dual else block * 2) + firing[slot_index]
    points["time_s"] = stamp_ns[packet] * 1e-9 + (firing_index * FIRING_US + laser_id * CHANNEL_US) * 1e-6
    return points


def return_types(mode: str, raw: np.ndarray, other_raw: np.ndarray, intensity: np.ndarray,
                 other_intensity: np.ndarray) -> np.ndarray:
    """nebula's ``return_type`` of each return, from it and its dual-mode partner."""
    if mode != "dual":
        return np.full(raw.shape, NEBULA_RETURN[mode], np.uint8)
    farther = raw > other_raw  # nebula calls the farther return "first"
    stronger = np.where(intensity == other_intensity, ~farther, intensity > other_intensity)
    kind = np.select(
        [farther & stronger, ~farther & stronger, farther & ~stronger],
        [NEBULA_RETURN["first_strongest"], NEBULA_RETURN["last_strongest"], NEBULA_RETURN["first_weak"]],
        NEBULA_RETURN["last_weak"])
    identical = (other_raw == 0) | (other_raw == raw)
    return np.where(identical, NEBULA_RETURN["identical"], kind).astype(np.uint8)


def nebula_scans(points: np.ndarray, data: np.ndarray, stamp_ns: np.ndarray) -> list[np.ndarray]:
    """The scans nebula's VLP-16 decoder publishes from a packet stream, each as indices into
    ``points`` (:func:`decode_vlp16` of the same packets), in the order they are published.

    nebula's rules: a packet completes a scan when its azimuth wraps past 0 (scan_phase 0) or
    starts below the previous packet's; that packet's points in [0, 90) degrees after the last
    one outside it move on to the next scan ("overflow"), unless the next packet comes more than
    50 ms after them, timed on the packets' whole seconds (nebula's decoder test passes only
    ``stamp.sec``), so a second ticking over between the two drops the overflow."""
    last_block = (BLOCKS - 1) * BLOCK_BYTES
    first = (data[:, 2].astype(np.int64) | data[:, 3].astype(np.int64) << 8) % 36000
    last = (data[:, last_block + 2].astype(np.int64) | data[:, last_block + 3].astype(np.int64) << 8) % 36000
    whole_second = stamp_ns // 1_000_000_000
    offset_s = points["time_s"] - stamp_ns[points["packet"]] * 1e-9
    bounds = np.searchsorted(points["packet"], np.arange(len(data) + 1))

    scans: list[np.ndarray] = []
    current: list[np.ndarray] = []
    overflow = np.empty(0, np.int64)
    since_scan = 0  # packets since the last scan was published: a scan needs two
    for packet in range(len(data)):
        if since_scan == 0 and scans:
            current = []
            if len(overflow):
                overflow_time = whole_second[points["packet"][overflow[0]]] + offset_s[overflow[0]]
                if whole_second[packet] - overflow_time <= 0.05:
                    current = [overflow]
        since_scan += 1
        complete = since_scan > 1 and bool(last[packet] < first[packet] or first[packet] < first[packet - 1])
        current.append(np.arange(bounds[packet], bounds[packet + 1]))
        if complete:
            scan = np.concatenate(current)
            outside = np.flatnonzero(points["azimuth_cdeg"][scan] // 100 >= 90)
            cut = outside[-1] + 1 if len(outside) else 0
            overflow = scan[cut:]
            scans.append(scan[:cut])
            since_scan = 0
    return scans


def read_nebula_pcd(path: Path) -> np.ndarray:
    """nebula's binary PCD (PointXYZIRCAEDT) as a structured array of :data:`NEBULA_XYZIRCAEDT`."""
    blob = path.read_bytes()
    marker = b"DATA binary\n"
    start = blob.find(marker)
    if start < 0:
        raise DataError(f"{path}: no 'DATA binary' line (only binary PCDs are read)")
    header = dict(line.split(" ", 1) for line in blob[:start].decode("ascii").splitlines()
                  if line and not line.startswith("#"))
    if header.get("FIELDS", "").split() != NEBULA_FIELDS:
        raise DataError(f"{path}: FIELDS {header.get('FIELDS')!r}, expected {' '.join(NEBULA_FIELDS)}")
    packed = np.dtype(list(zip(NEBULA_FIELDS, NEBULA_FORMATS)))
    return np.frombuffer(blob[start + len(marker):], packed, count=int(header["POINTS"]))


# ros-drivers velodyne_pointcloud PointXYZIRT (pointcloudXYZIRT.cpp): fields packed one after
# another by addPointField, so point_step 22.
VELODYNE_XYZIRT = np.dtype({
    "names": ["x", "y", "z", "intensity", "ring", "time"],
    "formats": ["<f4", "<f4", "<f4", "<f4", "<u2", "<f4"],
    "offsets": [0, 4, 8, 12, 16, 18],
    "itemsize": 22,
})

# nebula PointXYZIRCAEDT (point_types.hpp): a C struct, alignas(16), so 32 bytes.
NEBULA_FIELDS = ["x", "y", "z", "intensity", "return_type", "channel", "azimuth", "elevation", "distance",
                 "time_stamp"]
NEBULA_FORMATS = ["<f4", "<f4", "<f4", "u1", "u1", "<u2", "<f4", "<f4", "<f4", "<u4"]
NEBULA_XYZIRCAEDT = np.dtype({"names": NEBULA_FIELDS, "formats": NEBULA_FORMATS,
                              "offsets": [0, 4, 8, 12, 13, 14, 16, 20, 24, 28], "itemsize": 32})


def velodyne_xyzirt(xyz: np.ndarray, intensity: np.ndarray, ring: np.ndarray, time_s: np.ndarray) -> np.ndarray:
    """An unorganised cloud as ros-drivers ``velodyne_pointcloud`` publishes it: float intensity,
    ``ring`` 0 = the bottom beam, ``time`` s since the scan's first point."""
    cloud = np.zeros(len(xyz), VELODYNE_XYZIRT)
    for axis, name in enumerate("xyz"):
        cloud[name] = xyz[:, axis]
    cloud["intensity"] = intensity
    cloud["ring"] = ring
    cloud["time"] = time_s - time_s.min()
    return cloud


def nebula_xyzircaedt(xyz: np.ndarray, intensity: np.ndarray, return_type: np.ndarray, channel: np.ndarray,
                      azimuth_rad: np.ndarray, elevation_rad: np.ndarray, distance: np.ndarray,
                      time_s: np.ndarray) -> np.ndarray:
    """An unorganised cloud as nebula publishes it: uint8 intensity, ``channel`` (on the VLP-16
    nebula's ring, 0 = the bottom beam), ``time_stamp`` ns since the scan's first point; nebula's
    Velodyne decoder writes sin(elevation) into ``elevation``, and so does this."""
    cloud = np.zeros(len(xyz), NEBULA_XYZIRCAEDT)
    for axis, name in enumerate("xyz"):
        cloud[name] = xyz[:, axis]
    cloud["intensity"] = intensity
    cloud["return_type"] = return_type
    cloud["channel"] = channel
    cloud["azimuth"] = azimuth_rad
    cloud["elevation"] = np.sin(elevation_rad)
    cloud["distance"] = distance
    cloud["time_stamp"] = np.round((time_s - time_s.min()) * 1e9)
    return cloud


def velodyne_cloud(scan: np.ndarray) -> np.ndarray:
    """Decoded VLP-16 returns as velodyne_pointcloud publishes them (:func:`velodyne_xyzirt`)."""
    return velodyne_xyzirt(xyz_of(scan), scan["intensity"], scan["ring"], scan["time_s"])


def nebula_cloud(scan: np.ndarray) -> np.ndarray:
    """Decoded VLP-16 returns as nebula publishes them (:func:`nebula_xyzircaedt`)."""
    return nebula_xyzircaedt(xyz_of(scan), scan["intensity"], scan["return_type"], scan["ring"],
                             np.radians(scan["azimuth_cdeg"] * 0.01),
                             np.radians(VLP16_ELEVATION_DEG[scan["laser_id"]]), scan["distance"], scan["time_s"])
