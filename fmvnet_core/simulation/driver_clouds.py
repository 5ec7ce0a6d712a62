"""Simulated scans laid out exactly as the common ROS 2 LiDAR drivers publish them, without ROS.

A driver's cloud is a numpy structured array in the driver's byte layout (field names, types,
offsets and ``point_step`` as its source writes them) plus the organised shape, so that
:meth:`DriverCloud.buffer` gives the :class:`~fmvnet_core.scan.pointcloud.CloudBuffer` a
``sensor_msgs/PointCloud2`` of that driver would carry. What each driver does (ring field and
numbering, intensity type, organised or not, what a ray without a return becomes) is a fact
of config/drivers.yaml; the layouts here are read from the drivers' sources:

* ``ouster_original``: ouster-lidar/ouster-ros ``ouster-ros/include/ouster_ros/os_point.h``
  (``ouster_ros::Point``: PCL_ADD_POINT4D then intensity, t, reflectivity, ring, ambient, range;
  16-byte aligned, 48 bytes) filled as ``ouster-ros/src/point_cloud_compose.h`` does: rows =
  rings from the top, columns in firing order, NaN x, y, z where the ray returned nothing.
* ``velodyne_xyzirt``: ros-drivers/velodyne (ros2) ``velodyne_pointcloud/src/lib/
  pointcloudXYZIRT.cpp`` (x, y, z, intensity, ring, time packed by ``addPointField``: 22 bytes);
  ``organized_cloudXYZIRT.cpp`` makes one row per firing with the ring as the column.
* ``nebula_xyzircaedt``: tier4/nebula ``src/nebula_core/nebula_core_common/include/
  nebula_core_common/point_types.hpp`` (``PointXYZIRCAEDT``, 32 bytes, uint8 intensity);
  ``nebula_velodyne_xyzircaedt`` the same with the angles as nebula's Velodyne decoders fill
  them (azimuth from +x, the sine of the elevation; its VLP-16 reference cloud in
  ../shared/data shows both).
* ``hesai_xyzirt``: HesaiTechnology/HesaiLidar_ROS_2.0 ``src/manager/source_driver_ros2.hpp``
  (x, y, z, intensity, ring, timestamp packed by ``addPointField``: 26 bytes).

Unorganised clouds list points firing by firing, each firing's lasers in laser-id order (the
packet order of the Velodyne and Hesai decoders), except Ouster's, which is row by row.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import INTENSITY_DTYPES, RING_NUMBERINGS, DriverFacts, SensorProfile, driver
from ..errors import ConfigError
from ..scan.pointcloud import CloudBuffer
from .simulator import SimulatedScan

#: Default absolute time of a simulated sequence's start (a sensor clock in 2023), so that every
#: stamp, the first firing of scan 0 included, is a valid positive ROS time.
SEQUENCE_START_S = 1_700_000_000.0
#: nebula's ReturnType of a single (strongest) return: nebula_core_common/nebula_common.hpp.
NEBULA_STRONGEST = 3


@dataclass(frozen=True)
class DriverCloud:
    """One cloud as a driver publishes it: points in buffer order (row by row) and its shape."""

    points: np.ndarray  # (height * width,) structured, the driver's dtype
    height: int
    width: int
    is_dense: bool
    stamp_ns: int  # header stamp: the sweep's first firing, as every driver here stamps it
    ring_field: str

    def buffer(self) -> CloudBuffer:
        """The PointCloud2 buffer of this cloud (organised when ``height > 1``)."""
        flat = CloudBuffer.of_array(self.points)
        return dataclasses.replace(flat, width=self.width, height=self.height,
                                   row_step=self.width * flat.point_step, is_dense=self.is_dense)


@dataclass(frozen=True)
class _Cells:
    """Every published point of one cloud (a cell of the organised grid, or a kept return)."""

    xyz: np.ndarray  # (M, 3) float32, NaN or 0 where the ray returned nothing
    hit: np.ndarray  # (M,) bool
    time_s: np.ndarray  # (M,) float64 seconds from the sweep's first firing
    stamp_s: float  # absolute time of the first firing
    intensity: np.ndarray  # (M,) in the requested dtype and scale, 0 where nothing returned
    remission: np.ndarray  # (M,) float32 the simulated remission 0..1, 0 where nothing returned


def _range_m(cells: _Cells) -> np.ndarray:
    return np.where(cells.hit, np.linalg.norm(np.nan_to_num(cells.xyz), axis=1), 0.0)


def _fill_ouster(out: np.ndarray, cells: _Cells) -> None:
    """point_cloud_compose.h: t = ns since the scan's first column; ring = row; range in mm."""
    out["t"] = np.round(cells.time_s * 1e9).astype(np.uint32)
    out["reflectivity"] = np.round(cells.remission * 255.0).astype(np.uint16)  # the 8-bit RFL8 profile
    out["ambient"] = 0
    out["range"] = np.round(_range_m(cells) * 1000.0).astype(np.uint32)


def _fill_velodyne(out: np.ndarray, cells: _Cells) -> None:
    """rawdata.cpp: time in s from the scan's first packet; the organised NaN cells keep their
    ring and time and have a NaN intensity (organized_cloudXYZIRT.cpp)."""
    out["time"] = cells.time_s.astype(np.float32)
    if out.dtype["intensity"].kind == "f":
        out["intensity"] = np.where(cells.hit, out["intensity"], np.nan)


def _nebula_fill(velodyne: bool) -> Callable[[np.ndarray, _Cells], None]:
    """Azimuth and elevation as nebula's decoders fill them, time_stamp in ns from the cloud's
    stamp. Hesai (hesai_decoder.hpp: x = d cos(e) sin(a), y = d cos(e) cos(a)): azimuth in
    radians clockwise from +y, elevation in radians. Velodyne (vlp16_decoder.cpp: x = d cos(e)
    cos(a), y = -d cos(e) sin(a), elevation = sin_vert_angle): azimuth clockwise from +x, and
    the elevation field holds the sine."""

    def fill(out: np.ndarray, cells: _Cells) -> None:
        distance = _range_m(cells)
        x, y, z = cells.xyz[:, 0], cells.xyz[:, 1], cells.xyz[:, 2]
        sine = np.where(cells.hit, z / np.where(cells.hit, distance, 1.0), 0.0)
        azimuth = np.arctan2(-y, x) if velodyne else np.arctan2(x, y)
        out["return_type"] = NEBULA_STRONGEST
        out["azimuth"] = np.where(cells.hit, np.mod(azimuth, 2 * np.pi), 0.0)
        out["elevation"] = sine if velodyne else np.arcsin(sine)
        out["distance"] = distance
        out["time_stamp"] = np.round(cells.time_s * 1e9).astype(np.uint32)

    return fill


def _fill_hesai(out: np.ndarray, cells: _Cells) -> None:
    """udp6_1_parser.cc: the absolute time of the block, in seconds."""
    out["timestamp"] = cells.stamp_s + cells.time_s


@dataclass(frozen=True)
class Layout:
    """A driver's point layout and how it orders its points."""

    dtype: np.dtype
    rings_as_rows: bool  # organised rows are rings (Ouster); else rows are firings (Velodyne)
    fill: Callable[[np.ndarray, _Cells], None]  # the fields beyond x, y, z, intensity, ring


def _dtype(fields: list[tuple[str, str | np.dtype, int]], point_step: int) -> np.dtype:
    names, formats, offsets = zip(*fields)
    return np.dtype({"names": list(names), "formats": list(formats), "offsets": list(offsets),
                     "itemsize": point_step})


#: PointXYZIRCAEDT (nebula_core_common/point_types.hpp), Velodyne and Hesai alike.
NEBULA_DTYPE = _dtype([("x", "<f4", 0), ("y", "<f4", 4), ("z", "<f4", 8), ("intensity", "u1", 12),
                       ("return_type", "u1", 13), ("channel", "<u2", 14), ("azimuth", "<f4", 16),
                       ("elevation", "<f4", 20), ("distance", "<f4", 24), ("time_stamp", "<u4", 28)], 32)
#: Byte layouts by name (config/drivers.yaml ``layout``); the ring field is named per driver.
LAYOUTS: dict[str, Layout] = {
    "ouster_original": Layout(_dtype([("x", "<f4", 0), ("y", "<f4", 4), ("z", "<f4", 8), ("intensity", "<f4", 16),
                                      ("t", "<u4", 20), ("reflectivity", "<u2", 24), ("ring", "<u2", 26),
                                      ("ambient", "<u2", 28), ("range", "<u4", 32)], 48), True, _fill_ouster),
    "velodyne_xyzirt": Layout(_dtype([("x", "<f4", 0), ("y", "<f4", 4), ("z", "<f4", 8), ("intensity", "<f4", 12),
                                      ("ring", "<u2", 16), ("time", "<f4", 18)], 22), False, _fill_velodyne),
    "nebula_xyzircaedt": Layout(NEBULA_DTYPE, False, _nebula_fill(velodyne=False)),
    "nebula_velodyne_xyzircaedt": Layout(NEBULA_DTYPE, False, _nebula_fill(velodyne=True)),
    "hesai_xyzirt": Layout(_dtype([("x", "<f4", 0), ("y", "<f4", 4), ("z", "<f4", 8), ("intensity", "<f4", 12),
                                   ("ring", "<u2", 16), ("timestamp", "<f8", 18)], 26), False, _fill_hesai),
}


def ring_values(profile: SensorProfile, numbering: str) -> np.ndarray:
    """(num_rings,) int64 ring value published for each beam row (row 0 = highest beam)."""
    rows = np.arange(profile.num_rings)
    if numbering == "top_first":
        return rows
    if numbering == "bottom_first":
        return profile.num_rings - 1 - rows
    if numbering == "laser_id":
        laser_of_row = np.empty(profile.num_rings, dtype=np.int64)
        laser_of_row[profile.laser_rows()] = rows
        return laser_of_row
    raise ValueError(f"ring_numbering must be one of {', '.join(RING_NUMBERINGS)}, got {numbering!r}")


def ring_order(profile: SensorProfile, numbering: str) -> str:
    """How rings numbered ``numbering`` run by elevation: ``top_first``, ``bottom_first`` or
    ``interleaved`` (laser ids not sorted by elevation, as on the VLP-16/32C and HDL-32E)."""
    values = ring_values(profile, numbering)
    if (values == np.arange(profile.num_rings)).all():
        return "top_first"
    if (values == np.arange(profile.num_rings)[::-1]).all():
        return "bottom_first"
    return "interleaved"


def _layout(facts: DriverFacts, intensity_dtype: str) -> Layout:
    """The driver's layout with its intensity field of ``intensity_dtype`` at the same offset."""
    layout = LAYOUTS.get(facts.layout)
    if layout is None or facts.ring_field not in (layout.dtype.names or ()):
        raise ConfigError(f"config/drivers.yaml: driver {facts.name!r}: layout {facts.layout!r} with ring_field "
                          f"{facts.ring_field!r} is not one of {', '.join(LAYOUTS)} with its ring field")
    if intensity_dtype not in INTENSITY_DTYPES:
        raise ValueError(f"intensity_dtype must be one of {', '.join(INTENSITY_DTYPES)}, got {intensity_dtype!r}")
    fields: list[tuple[str, np.dtype[Any], int]] = [
        (name, *layout.dtype.fields[name][:2]) for name in layout.dtype.names  # type: ignore[index, union-attr, misc]
    ]
    offset = next(o for name, _, o in fields if name == "intensity")
    room = min([o for _, _, o in fields if o > offset], default=layout.dtype.itemsize) - offset
    wanted = np.dtype(intensity_dtype).newbyteorder("<")
    if wanted.itemsize > room:
        raise ValueError(f"intensity_dtype {intensity_dtype}: layout {facts.layout} has {room} byte(s) for "
                         f"intensity; use {facts.intensity_dtype}")
    formats = [(name, wanted if name == "intensity" else dtype, o) for name, dtype, o in fields]
    return dataclasses.replace(layout, dtype=_dtype(formats, layout.dtype.itemsize))


def _scaled_intensity(remission: np.ndarray, dtype: np.dtype, scale: float) -> np.ndarray:
    value = remission.astype(np.float64) * scale
    if dtype.kind == "u":
        return np.clip(np.round(value), 0, np.iinfo(dtype).max).astype(dtype)
    return value.astype(dtype)


def _cell_order(layout: Layout, organised: bool, ring_of_row: np.ndarray, laser_rows: np.ndarray,
                num_firings: int) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """(beam row, firing) of every cell of the rings x firings grid in the driver's buffer order,
    and the organised shape: rows by ring value (Ouster), or firing by firing with the ring as
    the column (Velodyne organised) or the lasers in laser-id order (packet order)."""
    num_rings = len(ring_of_row)
    row_of_ring = np.argsort(ring_of_row)
    firings = np.arange(num_firings)
    if layout.rings_as_rows:
        return np.repeat(row_of_ring, num_firings), np.tile(firings, num_rings), (num_rings, num_firings)
    per_firing = row_of_ring if organised else laser_rows
    return np.tile(per_firing, num_firings), np.repeat(firings, num_rings), (num_firings, num_rings)


def driver_cloud(
    scan: SimulatedScan,
    profile: SensorProfile,
    driver_name: str,
    *,
    ring_numbering: str | None = None,
    intensity_dtype: str | None = None,
    intensity_scale: float | None = None,
    organized: bool | None = None,
    sequence_start_s: float = SEQUENCE_START_S,
) -> DriverCloud:
    """``scan`` (simulated with ``SensorModel.from_profile(profile)``) as ``driver_name``
    publishes it: raw (skewed) points, firing times, remission as intensity.

    Each keyword left None takes the driver's fact in config/drivers.yaml: ``ring_numbering``
    (top_first, bottom_first, laser_id: the profile's laser table order), ``intensity_dtype``
    (uint8, uint16, float32), ``intensity_scale`` (remission 0..1 times this; default the
    driver's ``intensity_max``) and ``organized`` (rings x firings with the driver's missing
    returns; else missing returns are dropped unless the driver publishes them as zeros).
    Stamps are ``sequence_start_s`` plus the scan's time in its sequence.
    """
    facts = driver(driver_name)
    numbering = ring_numbering or facts.ring_numbering
    layout = _layout(facts, intensity_dtype or facts.intensity_dtype)
    scale = facts.intensity_max if intensity_scale is None else float(intensity_scale)
    organised = facts.organized if organized is None else organized
    num_rings, num_firings = profile.num_rings, len(scan.firing_time)
    if scan.ring_index.size and int(scan.ring_index.max()) >= num_rings:
        raise ValueError(f"driver_cloud: the scan has ring {int(scan.ring_index.max())} but {profile.name} has "
                         f"{num_rings} rings; simulate it with SensorModel.from_profile({profile.name!r})")

    ring_of_row = ring_values(profile, numbering)
    beam_row, firing, shape = _cell_order(layout, organised, ring_of_row, profile.laser_rows(), num_firings)
    grid = np.full((num_rings, num_firings), -1, dtype=np.int64)
    grid[scan.ring_index, scan.firing_index] = np.arange(len(scan.ring_index))
    point = grid[beam_row, firing]
    hit = point >= 0
    zeros = facts.missing_returns == "zeros"
    if not organised:
        if not zeros:
            beam_row, firing, point, hit = beam_row[hit], firing[hit], point[hit], hit[hit]
        shape = (1, len(point))

    xyz = np.full((len(point), 3), 0.0 if zeros else np.nan, dtype=np.float32)
    xyz[hit] = scan.raw_points[point[hit], :3]
    remission = np.zeros(len(point), dtype=np.float32)
    remission[hit] = scan.raw_points[point[hit], 3]
    intensity = _scaled_intensity(remission, layout.dtype["intensity"], scale)
    first = float(scan.firing_time[0])
    cells = _Cells(xyz=xyz, hit=hit, time_s=scan.firing_time[firing] - first,
                   stamp_s=sequence_start_s + scan.stamp + first, intensity=intensity, remission=remission)

    out = np.zeros(len(point), dtype=layout.dtype)
    out["x"], out["y"], out["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    out["intensity"] = intensity
    out[facts.ring_field] = ring_of_row[beam_row]
    layout.fill(out, cells)
    return DriverCloud(points=out, height=shape[0], width=shape[1], is_dense=bool(hit.all()),
                       stamp_ns=int(round(cells.stamp_s * 1e9)), ring_field=facts.ring_field)
