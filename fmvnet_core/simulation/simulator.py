"""A seeded LiDAR simulator: an HDL-64E S2 (or any profile in config/sensors.yaml) driving
through a procedural street.

It produces what SemanticKITTI cannot: the *raw* (skewed) scan, its exact deskewed twin, the
true per-point firing times and ring indices, LiDAR-frame poses and per-point SemanticKITTI
labels. Tests use it where real data cannot show exact ground truth (skew vs deskew, RIG),
``fmvnet demo`` uses it as a stand-in sensor and training streams its streets
(:mod:`fmvnet_core.datasets.simulated`).

The street (:mod:`fmvnet_core.simulation.street`) is a seeded procedural one along the
vehicle's path; every ray is intersected analytically with its ground (the road's plane, the
sidewalks' raised on it) and with the solids (:mod:`fmvnet_core.simulation.solids`) inside its
azimuth window and beam rows (vectorised over rays; the only
loop is over solids).

Sensor: by default the 64 beams of the HDL-64E S2 nominal layout (``beam_blocks_deg`` in
config/sensors.yaml: +2.0 .. -8.33 deg in 1/3 deg steps, -8.83 .. -24.8 deg in ~0.515 deg
steps), :meth:`SensorModel.from_profile` any other profile's beams; ``firings_per_ring``
firings per sweep, clockwise from the back, with a random phase per sweep; range noise,
range-dependent dropouts, a minimum and maximum range; remission drawn from each class's
distribution measured on real scans (config/simulator.yaml).

Time convention: that of SemanticKITTI as established in :mod:`fmvnet_core.scan.skew`
(:data:`~fmvnet_core.scan.skew.KITTI_SWEEP`): the sweep starts behind the car, turns clockwise and
is deskewed to its middle instant, when the laser faces forward; ``rel_time`` is seconds from
that instant and ``pose`` is the sensor pose then. Points are stored like KITTI: ring by ring
(ring 0 = highest beam), each ring by increasing azimuth from 0 to 360 deg.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import SensorProfile, dataset_config, sensor_profile
from ..scan.skew import KITTI_SWEEP
from .materials import draw_remission
from .solids import hit_solid
from .street import StreetScene, Trajectory, lay_out_street


def hdl64e_s2_elevations_deg() -> np.ndarray:
    """(64,) nominal HDL-64E S2 beam elevations, highest first (ring 0 = +2 deg): the
    ``beam_blocks_deg`` of ``hdl64e`` in config/sensors.yaml."""
    return sensor_profile("hdl64e").beam_elevations_deg()


@dataclass(frozen=True)
class SensorModel:
    """Beam layout and return model of the simulated LiDAR."""

    elevations_deg: np.ndarray = field(default_factory=hdl64e_s2_elevations_deg)
    firings_per_ring: int = 2083
    height_m: float = 1.73  # KITTI's Velodyne above the road
    min_range_m: float = 2.5
    max_range_m: float = 120.0
    range_noise_m: float = 0.01
    dropout: float = 0.02  # base probability that a return is lost
    far_dropout: float = 0.25  # extra loss probability at max range (grows with range^2)
    scan_period_s: float = field(default_factory=lambda: sensor_profile("hdl64e").scan_period_s)

    @classmethod
    def from_profile(cls, profile: SensorProfile) -> SensorModel:
        """The sensor of a profile: its beams (highest first), ``width`` firings per ring and its
        scan period, mounted at the default height (KITTI's: the street is scaled for a car)."""
        return cls(
            elevations_deg=profile.beam_elevations_deg(),
            firings_per_ring=profile.width,
            scan_period_s=profile.scan_period_s,
        )


@dataclass(frozen=True)
class SimulatedScan:
    """One simulated sweep; all per-point arrays share the KITTI storage order."""

    raw_points: np.ndarray  # (N, 4) float32 x, y, z in the sensor frame at firing time, remission
    deskewed_points: np.ndarray  # (N, 4) float32 the same points in the frame of ``pose``
    ring_index: np.ndarray  # (N,) int32, 0 = highest beam
    firing_index: np.ndarray  # (N,) int32 firing (column) of the sweep, 0 = first fired
    firing_time: np.ndarray  # (F,) float64 seconds of each firing from the reference instant
    rel_time: np.ndarray  # (N,) float64 seconds from the reference instant (mid-sweep)
    labels_raw: np.ndarray  # (N,) uint32 SemanticKITTI raw id | instance << 16
    pose: np.ndarray  # (4, 4) LiDAR frame at the reference instant -> world
    stamp: float  # seconds since the start of the sequence (reference instant)

    @property
    def labels_train(self) -> np.ndarray:
        """(N,) uint16 SemanticKITTI train ids."""
        return dataset_config("semantickitti").classes.to_train(self.labels_raw)


def _pose(x: float, y: float, heading: float) -> np.ndarray:
    pose = np.eye(4)
    c, s = np.cos(heading), np.sin(heading)
    pose[:2, :2] = [[c, -s], [s, c]]
    pose[:2, 3] = (x, y)
    return pose


def simulate_sequence(
    num_scans: int,
    seed: int = 0,
    speed_mps: float = 8.0,
    yaw_rate: float = 0.0,
    sensor: SensorModel | None = None,
) -> list[SimulatedScan]:
    """``num_scans`` consecutive sweeps of a seeded street; deterministic for a given seed.

    ``yaw_rate`` is rad/s (positive = left turn). Scan ``i``'s reference instant is
    ``i * scan_period``; its pose is the sensor pose then, in the frame of scan 0.
    """
    if num_scans < 1:
        raise ValueError(f"simulate_sequence: num_scans must be >= 1, got {num_scans}")
    if speed_mps < 0:
        raise ValueError(f"simulate_sequence: speed_mps must be >= 0, got {speed_mps}")
    sensor = sensor or SensorModel()
    rng = np.random.default_rng(seed)
    trajectory = Trajectory(speed_mps, yaw_rate)
    margin = sensor.max_range_m
    travelled = speed_mps * sensor.scan_period_s * num_scans
    scene = lay_out_street(rng, trajectory, -margin, travelled + margin, -sensor.height_m)
    return [_simulate_scan(i, rng, scene, sensor) for i in range(num_scans)]


def _simulate_scan(index: int, rng: np.random.Generator, scene: StreetScene, sensor: SensorModel) -> SimulatedScan:
    """Sweep ``index``: fire the rays, find what each hits first, keep the returns, label them and
    store them in KITTI's order, raw and deskewed. Draws from ``rng`` in that order."""
    sweep = _Sweep.fire(index, rng, scene.trajectory, sensor)
    hit_range, hit_solid_index = _ground_ranges(sweep, scene, sensor)
    _cast_on_solids(sweep, scene, sensor, hit_range, hit_solid_index)
    measured, valid = _returns(rng, sensor, hit_range)
    labels, remission = _labels_and_remission(rng, sweep, scene, hit_range, hit_solid_index, valid)
    return _stored_scan(sweep, measured, valid, labels, remission)


@dataclass(frozen=True)
class _Sweep:
    """The rays of one sweep: firing k of ``firings_per_ring`` at a fraction of the sweep, its time
    from the reference instant, sensor azimuth and pose; one ray per ring and firing."""

    stamp: float  # seconds since the start of the sequence (reference instant)
    elevation: np.ndarray  # (R, 1) beam elevations, radians
    rel_time: np.ndarray  # (F,) seconds of each firing from the reference instant
    azimuth: np.ndarray  # (F,) sensor azimuth of each firing, radians, clockwise
    world_azimuth: np.ndarray  # (F,) azimuth of each firing in the world frame
    origin: np.ndarray  # (F, 3) sensor position at each firing
    direction: np.ndarray  # (R, F, 3) unit ray directions in the world frame
    mid_x: float  # sensor pose at the reference instant
    mid_y: float
    mid_heading: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.direction.shape[0], self.direction.shape[1]

    @classmethod
    def fire(cls, index: int, rng: np.random.Generator, trajectory: Trajectory, sensor: SensorModel) -> _Sweep:
        """Sweep ``index``'s rays, with a random firing phase drawn from ``rng``."""
        period = sensor.scan_period_s
        n_fire = sensor.firings_per_ring
        elev = np.radians(np.asarray(sensor.elevations_deg, dtype=np.float64))[:, None]  # (R, 1)
        n_rings = elev.shape[0]
        fraction = (np.arange(n_fire) + rng.random()) / n_fire
        rel_time = (fraction - KITTI_SWEEP.reference_fraction) * period
        azimuth = np.radians(KITTI_SWEEP.start_azimuth_deg) - 2 * np.pi * fraction  # clockwise
        stamp = index * period
        sx, sy, heading = trajectory.pose_at(stamp + rel_time)  # sensor pose at each firing
        world_az = heading + azimuth
        cos_e = np.cos(elev)
        direction = np.stack(
            [cos_e * np.cos(world_az), cos_e * np.sin(world_az), np.broadcast_to(np.sin(elev), (n_rings, n_fire))],
            axis=-1,
        )  # (R, F, 3)
        px, py, _ = trajectory.pose_at(stamp)
        return cls(stamp=stamp, elevation=elev, rel_time=rel_time, azimuth=azimuth, world_azimuth=world_az,
                   origin=np.stack([sx, sy, np.zeros(n_fire)], axis=-1), direction=direction,
                   mid_x=float(px), mid_y=float(py), mid_heading=float(trajectory.yaw_rate * stamp))


def _ground_ranges(sweep: _Sweep, scene: StreetScene, sensor: SensorModel) -> tuple[np.ndarray, np.ndarray]:
    """(R, F) range of each ray to the ground (the sensor stays level at z = 0, the road is
    z = -height; inf above the horizon) and (R, F) -1: no solid hit yet."""
    hit_range = scene.ground_ranges(sweep.origin, sweep.direction, -sensor.height_m)
    return hit_range, np.full(sweep.shape, -1, dtype=np.int64)


def _cast_on_solids(
    sweep: _Sweep, scene: StreetScene, sensor: SensorModel, hit_range: np.ndarray, hit_solid_index: np.ndarray
) -> None:
    """Bring ``hit_range`` down to the nearest solid's each ray enters, and record that solid in
    ``hit_solid_index``: each solid against the firings inside its azimuth window seen from mid-sweep."""
    trajectory, solids = scene.trajectory, scene.solids
    n_fire = sweep.shape[1]
    centers, sizes = scene.centers, scene.sizes
    extent = np.hypot(sizes[:, 0], sizes[:, 1]) + trajectory.speed_mps * sensor.scan_period_s  # footprint + travel
    offset = centers[:, :2] - np.array([sweep.mid_x, sweep.mid_y])
    dist = np.hypot(offset[:, 0], offset[:, 1])
    bearing = np.arctan2(offset[:, 1], offset[:, 0])
    rows = _beam_rows(sweep.elevation[:, 0], centers[:, 2] - sizes[:, 2], centers[:, 2] + sizes[:, 2],
                      np.maximum(dist - extent, 0.1), dist + extent)
    for p in np.flatnonzero((dist - extent < sensor.max_range_m) & (rows[:, 1] > rows[:, 0])):
        if dist[p] <= extent[p] + 0.5:
            cols = np.arange(n_fire)
        else:
            half_angle = np.arcsin(extent[p] / dist[p])
            off_bearing = np.mod(sweep.world_azimuth - bearing[p] + np.pi, 2 * np.pi) - np.pi
            cols = np.flatnonzero(np.abs(off_bearing) <= half_angle)
        if cols.size == 0:
            continue
        r0, r1 = rows[p]
        t = hit_solid(solids.kind[p], sweep.origin[cols][None], sweep.direction[r0:r1, cols], centers[p], sizes[p],
                      solids.yaw[p])
        current = hit_range[r0:r1, cols]
        closer = t < current
        if closer.any():
            hit_range[r0:r1, cols] = np.where(closer, t, current)
            hit_solid_index[r0:r1, cols] = np.where(closer, p, hit_solid_index[r0:r1, cols])


def _beam_rows(elevation: np.ndarray, bottom: np.ndarray, top: np.ndarray, near: np.ndarray,
               far: np.ndarray) -> np.ndarray:
    """(P, 2) the slice of beams (``elevation``, highest first) that can reach each solid spanning
    heights ``bottom`` .. ``top`` (sensor at z = 0) between horizontal distances ``near`` and ``far``."""
    highest = np.arctan2(top, np.where(top > 0, near, far))
    lowest = np.arctan2(bottom, np.where(bottom < 0, near, far))
    descending = -elevation  # increasing, for searchsorted
    return np.stack([np.searchsorted(descending, -highest - 1e-6, side="left"),
                     np.searchsorted(descending, -lowest + 1e-6, side="right")], axis=1)


def _returns(rng: np.random.Generator, sensor: SensorModel, hit_range: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Measured ranges (with noise) and which rays return: within the range limits and not
    dropped, dropouts growing with range."""
    measured = hit_range + rng.normal(0.0, sensor.range_noise_m, hit_range.shape)
    lost = rng.random(hit_range.shape) < sensor.dropout + sensor.far_dropout * (hit_range / sensor.max_range_m) ** 2
    valid = np.isfinite(hit_range) & (hit_range >= sensor.min_range_m) & (hit_range <= sensor.max_range_m) & ~lost
    return measured, valid


def _labels_and_remission(
    rng: np.random.Generator, sweep: _Sweep, scene: StreetScene, hit_range: np.ndarray, hit_solid_index: np.ndarray,
    valid: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(R, F) SemanticKITTI raw labels and remissions of what each ray hits: the solid's
    material, the ground's from where it is hit; remissions drawn from the material's distribution."""
    material = np.where(hit_solid_index >= 0, scene.material[np.maximum(hit_solid_index, 0)], 0)
    ground = valid & (hit_solid_index < 0)
    ring_g, fire_g = np.nonzero(ground)
    hit_xy = sweep.origin[fire_g, :2] + hit_range[ring_g, fire_g, None] * sweep.direction[ring_g, fire_g, :2]
    material[ground] = scene.ground_material(hit_xy[:, 0], hit_xy[:, 1])
    instance = scene.instance[hit_solid_index]  # -1 -> the appended 0
    labels = scene.raw_ids[material] | (instance << np.uint32(16))
    remission = draw_remission(rng, scene.remission_deciles, material)
    return labels, remission


def _stored_scan(
    sweep: _Sweep, measured: np.ndarray, valid: np.ndarray, labels: np.ndarray, remission: np.ndarray
) -> SimulatedScan:
    """The returns in KITTI's storage order (ring by ring, each by increasing sensor azimuth in
    [0, 2pi)), raw and deskewed: each point through its firing pose into the frame of the
    reference pose."""
    n_rings = sweep.shape[0]
    azimuth = sweep.azimuth
    order = np.argsort(np.mod(azimuth, 2 * np.pi), kind="stable")
    keep = valid[:, order]
    ring_index = np.broadcast_to(np.arange(n_rings, dtype=np.int32)[:, None], keep.shape)[keep]
    col = np.broadcast_to(order[None], keep.shape)[keep]
    r = measured[:, order][keep]
    e = np.broadcast_to(sweep.elevation, keep.shape)[keep]
    a = azimuth[col]
    raw_xyz = np.stack([r * np.cos(e) * np.cos(a), r * np.cos(e) * np.sin(a), r * np.sin(e)], axis=-1)

    pose = _pose(sweep.mid_x, sweep.mid_y, sweep.mid_heading)
    world = sweep.origin[col] + r[:, None] * sweep.direction[:, order][keep]
    deskewed_xyz = (world - pose[:3, 3]) @ pose[:3, :3]
    remission_kept = remission[:, order][keep].astype(np.float32)[:, None]

    return SimulatedScan(
        raw_points=np.concatenate([raw_xyz.astype(np.float32), remission_kept], axis=1),
        deskewed_points=np.concatenate([deskewed_xyz.astype(np.float32), remission_kept], axis=1),
        ring_index=np.ascontiguousarray(ring_index),
        firing_index=col.astype(np.int32),
        firing_time=sweep.rel_time,
        rel_time=sweep.rel_time[col],
        labels_raw=labels[:, order][keep],
        pose=pose,
        stamp=float(sweep.stamp),
    )


