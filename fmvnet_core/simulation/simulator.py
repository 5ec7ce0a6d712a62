"""A seeded LiDAR simulator: an HDL-64E S2 (or any profile in config/sensors.yaml) driving
through a procedural street.

It produces what SemanticKITTI cannot: the *raw* (skewed) scan, its exact deskewed twin, the
true per-point firing times and ring indices, LiDAR-frame poses and per-point SemanticKITTI
labels. Tests use it where real data cannot show exact ground truth (skew vs deskew, RIG),
and ``fmvnet demo`` uses it as a stand-in sensor (training does not use it).

Scene (world frame = LiDAR frame of scan 0 at its reference instant, ground at z = -height):
the vehicle drives at constant speed and yaw rate, so its path is a straight line or a
circular arc, and the street follows that path. The ground is one plane whose class comes from
the lateral offset to the path (road, parking bays, sidewalk, terrain); buildings, fences,
cars, trucks and traffic signs are yawed boxes, poles, trunks and people vertical cylinders,
tree crowns and bushes ellipsoids. Every ray is intersected analytically with the plane and
with the primitives inside its azimuth window (vectorised over rays; the only loop is over
primitives).

Sensor: by default the 64 beams of the HDL-64E S2 nominal layout (``beam_blocks_deg`` in
config/sensors.yaml: +2.0 .. -8.33 deg in 1/3 deg steps, -8.83 .. -24.8 deg in ~0.515 deg
steps), :meth:`SensorModel.from_profile` any other profile's beams; ``firings_per_ring``
firings per sweep, clockwise from the back, with a random phase per sweep; range noise,
range-dependent dropouts, a minimum and maximum range; remission per material plus noise.

Time convention: that of SemanticKITTI as established in :mod:`fmvnet_core.scan.skew`
(:data:`~fmvnet_core.scan.skew.KITTI_SWEEP`): the sweep starts behind the car, turns clockwise and
is deskewed to its middle instant, when the laser faces forward; ``rel_time`` is seconds from
that instant and ``pose`` is the sensor pose then. Points are stored like KITTI: ring by ring
(ring 0 = highest beam), each ring by increasing azimuth from 0 to 360 deg.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..config import ConfigError, SensorProfile, dataset_config, sensor_profile
from ..scan.skew import KITTI_SWEEP

#: SemanticKITTI class of each material and its mean remission.
MATERIALS: dict[str, float] = {
    "road": 0.22,
    "parking": 0.26,
    "sidewalk": 0.32,
    "terrain": 0.40,
    "building": 0.38,
    "fence": 0.30,
    "car": 0.18,
    "truck": 0.28,
    "pole": 0.35,
    "traffic-sign": 0.85,
    "trunk": 0.30,
    "vegetation": 0.45,
    "person": 0.30,
}
#: Index of each material in :data:`MATERIALS` (the code the per-point arrays hold).
_MATERIAL_CODE = {name: i for i, name in enumerate(MATERIALS)}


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
    remission_noise: float = 0.04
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


#: Kinds of solid; ``size`` holds half extents (box), (radius, radius, half height) (cylinder)
#: or the three radii (ellipsoid).
BOX, CYLINDER, ELLIPSOID = 0, 1, 2


@dataclass
class _Primitives:
    """The scene's solids, one row each."""

    kind: list[int] = field(default_factory=list)
    center: list[tuple[float, float, float]] = field(default_factory=list)
    size: list[tuple[float, float, float]] = field(default_factory=list)
    yaw: list[float] = field(default_factory=list)
    material: list[str] = field(default_factory=list)
    instance: list[int] = field(default_factory=list)

    def add(self, kind: int, center, size, material: str, yaw: float = 0.0, instance: int = 0) -> None:
        self.kind.append(kind)
        self.center.append(tuple(center))
        self.size.append(tuple(size))
        self.yaw.append(float(yaw))
        self.material.append(material)
        self.instance.append(instance)


@dataclass(frozen=True)
class Trajectory:
    """Constant speed and yaw rate from the origin, heading +x: the street is the line or
    circular arc the vehicle drives along (straight when it turns on the spot)."""

    speed_mps: float
    yaw_rate: float

    @property
    def curvature(self) -> float:
        return self.yaw_rate / self.speed_mps if self.speed_mps > 0 else 0.0

    def street_at(self, arc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, heading) of the street's centre line at arc lengths ``arc``."""
        k = self.curvature
        arc = np.asarray(arc, dtype=np.float64)
        heading = k * arc
        if abs(k) < 1e-9:
            return arc, np.zeros_like(arc), heading
        return np.sin(heading) / k, (1.0 - np.cos(heading)) / k, heading

    def pose_at(self, time: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, heading) of the sensor at ``time`` seconds."""
        x, y, _ = self.street_at(self.speed_mps * np.asarray(time, dtype=np.float64))
        return x, y, self.yaw_rate * np.asarray(time, dtype=np.float64)

    def street_coords(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(arc length, lateral offset, left positive) of world points."""
        k = self.curvature
        if abs(k) < 1e-9:
            return x, y
        cy = 1.0 / k
        arc = np.arctan2(k * x, -k * (y - cy)) / k
        lateral = np.sign(k) * (abs(cy) - np.hypot(x, y - cy))
        return arc, lateral

    def place(self, arc: float, lateral: float) -> tuple[float, float, float]:
        """World (x, y, heading) of a point ``lateral`` metres left of the centre line at ``arc``."""
        x, y, heading = self.street_at(np.array(arc))
        return float(x - lateral * np.sin(heading)), float(y + lateral * np.cos(heading)), float(heading)


#: Lateral distance from the driven line to the road edge on the left (oncoming lane) and right.
ROAD_EDGE = {1.0: 6.5, -1.0: 3.5}
PARKING_WIDTH = 2.5  # bay beyond the road edge, where the block has one
SIDEWALK_WIDTH = 3.0  # beyond the bay line
BLOCK_M = 25.0  # parking bays are decided per block of this length


def _street_scene(rng: np.random.Generator, street: Trajectory, arc_min: float, arc_max: float, ground_z: float):
    """Seeded street along ``street`` between two arc lengths: the primitives and the parking bays.

    Offsets are measured outwards from each side's road edge: bay 0-2.5 m, sidewalk 2.5-5.5 m
    (people, trees, poles and signs), fences at 6.8 m, buildings set back 7.5-11 m.
    """
    prims = _Primitives()
    next_instance = iter(range(1, 1 << 16))
    n_blocks = int(np.ceil((arc_max - arc_min) / BLOCK_M))
    parking = rng.random((2, n_blocks)) < 0.4  # (left/right, block) has a parking bay

    for side_i, side in enumerate((1.0, -1.0)):
        edge = ROAD_EDGE[side]

        def place(arc: float, beyond: float) -> tuple[float, float, float]:
            return street.place(arc, side * (edge + beyond))

        # Buildings, with open lots (fence + bushes) between some of them.
        arc = arc_min + rng.uniform(0, 10)
        while arc < arc_max:
            length = rng.uniform(8, 30)
            if rng.random() < 0.8:
                depth, height = rng.uniform(8, 15), rng.uniform(5, 18)
                x, y, heading = place(arc + length / 2, rng.uniform(7.5, 11) + depth / 2)
                half = (length / 2, depth / 2, height / 2)
                prims.add(BOX, (x, y, ground_z + height / 2), half, "building", heading)
                if rng.random() < 0.4:  # a hedge in front
                    hedge_h = rng.uniform(0.8, 1.8)
                    x, y, heading = place(arc + length / 2, 6.2)
                    half = (0.45 * length, 0.4, hedge_h / 2)
                    prims.add(BOX, (x, y, ground_z + hedge_h / 2), half, "vegetation", heading)
            else:
                x, y, heading = place(arc + length / 2, 6.8)
                fence_h = rng.uniform(1.0, 2.0)
                prims.add(BOX, (x, y, ground_z + fence_h / 2), (length / 2, 0.05, fence_h / 2), "fence", heading)
                for _ in range(rng.integers(2, 7)):
                    bx, by, _ = place(arc + rng.uniform(0, length), rng.uniform(8, 14))
                    r = rng.uniform(0.8, 2.0)
                    prims.add(ELLIPSOID, (bx, by, ground_z + 0.6 * r), (r, r, 0.8 * r), "vegetation")
            arc += length + rng.uniform(1, 8)

        # Poles (some carrying a sign facing the traffic) and trees along the sidewalk.
        arc = arc_min + rng.uniform(0, 20)
        while arc < arc_max:
            x, y, heading = place(arc, 5.3)
            pole_h = rng.uniform(4, 8)
            prims.add(CYLINDER, (x, y, ground_z + pole_h / 2), (0.1, 0.1, pole_h / 2), "pole")
            if rng.random() < 0.35:
                sx, sy, _ = place(arc, 5.0)
                sign_z = ground_z + min(pole_h, 3.2) - 0.4
                prims.add(BOX, (sx, sy, sign_z), (0.03, 0.35, 0.35), "traffic-sign", heading)
            arc += rng.uniform(15, 35)
        arc = arc_min + rng.uniform(0, 15)
        while arc < arc_max:
            if rng.random() < 0.75:
                x, y, _ = place(arc, rng.uniform(4.3, 5.2))
                trunk_r, trunk_h = rng.uniform(0.15, 0.3), rng.uniform(2.0, 3.0)
                prims.add(CYLINDER, (x, y, ground_z + trunk_h / 2), (trunk_r, trunk_r, trunk_h / 2), "trunk")
                crown, crown_z = rng.uniform(1.5, 3.0), rng.uniform(1.2, 2.2)
                crown_center = (x, y, ground_z + trunk_h + 0.8 * crown_z)
                prims.add(ELLIPSOID, crown_center, (crown, crown, crown_z), "vegetation")
            arc += rng.uniform(6, 15)

        # Parked cars / trucks in the bays; pedestrians on the sidewalk.
        arc = arc_min
        while arc < arc_max:
            block = min(int((arc - arc_min) // BLOCK_M), n_blocks - 1)
            if parking[side_i, block] and rng.random() < 0.55:
                truck = rng.random() < 0.1
                half = (4.0, 1.25, 1.6) if truck else (2.15, 0.9, 0.75)
                x, y, heading = place(arc + half[0], 1.25)
                prims.add(BOX, (x, y, ground_z + half[2] + 0.05), half, "truck" if truck else "car",
                          heading + rng.normal(0, 0.03), next(next_instance))
                arc += 2 * half[0] + rng.uniform(0.8, 3)
            else:
                arc += rng.uniform(4, 7)
        for _ in range(rng.poisson((arc_max - arc_min) / 40)):
            x, y, _ = place(rng.uniform(arc_min, arc_max), rng.uniform(PARKING_WIDTH + 0.5, 5.0))
            person_h = rng.uniform(1.55, 1.9)
            prims.add(CYLINDER, (x, y, ground_z + person_h / 2), (0.25, 0.25, person_h / 2), "person",
                      instance=next(next_instance))

    # Oncoming traffic, standing still in the other lane.
    for _ in range(rng.poisson((arc_max - arc_min) / 50)):
        x, y, heading = street.place(rng.uniform(arc_min, arc_max), 4.0)
        prims.add(BOX, (x, y, ground_z + 0.8), (2.15, 0.9, 0.75), "car", heading + np.pi, next(next_instance))
    return prims, parking


def _hit_box(
    origin: np.ndarray, direction: np.ndarray, center: np.ndarray, half: np.ndarray, yaw: float
) -> np.ndarray:
    """Ray parameter of the entry into a yawed box (inf on a miss), slab method."""
    c, s = np.cos(yaw), np.sin(yaw)
    rel = origin - center
    q = np.stack([c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1], rel[..., 2]], axis=-1)
    dl = np.stack([c * direction[..., 0] + s * direction[..., 1],
                   -s * direction[..., 0] + c * direction[..., 1], direction[..., 2]], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dl
        t1 = (-np.asarray(half) - q) * inv
        t2 = (np.asarray(half) - q) * inv
    t_near = np.nanmax(np.minimum(t1, t2), axis=-1)
    t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
    return np.where((t_far >= t_near) & (t_near > 0), t_near, np.inf)


def _hit_cylinder(origin: np.ndarray, direction: np.ndarray, center: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Ray parameter of the side of a vertical cylinder (inf on a miss)."""
    radius, half_h = size[0], size[2]
    ox, oy = origin[..., 0] - center[0], origin[..., 1] - center[1]
    dx, dy = direction[..., 0], direction[..., 1]
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    c = ox * ox + oy * oy - radius * radius
    disc = b * b - a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(disc)) / a
    z = origin[..., 2] + t * direction[..., 2]
    ok = (disc >= 0) & (t > 0) & (np.abs(z - center[2]) <= half_h)
    return np.where(ok, t, np.inf)


def _hit_ellipsoid(origin: np.ndarray, direction: np.ndarray, center: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Ray parameter of the entry into an axis-aligned ellipsoid (inf on a miss)."""
    radii = np.asarray(radii)
    o = (origin - np.asarray(center)) / radii
    d = direction / radii
    a = np.sum(d * d, axis=-1)
    b = np.sum(o * d, axis=-1)
    c = np.sum(o * o, axis=-1) - 1.0
    disc = b * b - a * c
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(disc)) / a
    return np.where((disc >= 0) & (t > 0), t, np.inf)


_HITS: dict[int, Callable[..., np.ndarray]] = {BOX: _hit_box, CYLINDER: _hit_cylinder, ELLIPSOID: _hit_ellipsoid}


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
    prims, parking = _street_scene(rng, trajectory, -margin, travelled + margin, -sensor.height_m)
    scene = _Scene.build(trajectory, prims, parking, -margin)
    return [_simulate_scan(i, rng, scene, sensor) for i in range(num_scans)]


@dataclass(frozen=True)
class _Scene:
    """The street and what every scan of it reads: the primitives also as arrays, once."""

    trajectory: Trajectory
    prims: _Primitives
    parking: np.ndarray  # (2, blocks) bool: left / right side of the block has a parking bay
    arc_min: float  # arc length where the first block starts
    centers: np.ndarray  # (P, 3) primitive centres
    sizes: np.ndarray  # (P, 3) primitive sizes (see BOX, CYLINDER, ELLIPSOID)
    material: np.ndarray  # (P,) int64 material code of each primitive
    instance: np.ndarray  # (P + 1,) uint32 instance id of each primitive, then 0 for the ground
    raw_ids: np.ndarray  # (materials,) uint32 SemanticKITTI raw id of each material
    remission: np.ndarray  # (materials,) float64 mean remission of each material

    @classmethod
    def build(cls, trajectory: Trajectory, prims: _Primitives, parking: np.ndarray, arc_min: float) -> "_Scene":
        return cls(
            trajectory=trajectory,
            prims=prims,
            parking=parking,
            arc_min=arc_min,
            centers=np.asarray(prims.center),
            sizes=np.asarray(prims.size),
            material=np.array([_MATERIAL_CODE[m] for m in prims.material], dtype=np.int64),
            instance=np.append(np.asarray(prims.instance, dtype=np.uint32), np.uint32(0)),
            raw_ids=_material_raw_ids(),
            remission=np.array(list(MATERIALS.values())),
        )


def _ground_material(scene: _Scene, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Index into MATERIALS of ground hits at world (x, y), from their street coordinates."""
    arc, lateral = scene.trajectory.street_coords(x, y)
    left = lateral > 0
    beyond = np.where(left, lateral - ROAD_EDGE[1.0], -lateral - ROAD_EDGE[-1.0])
    block = np.clip(((arc - scene.arc_min) // BLOCK_M).astype(np.int64), 0, scene.parking.shape[1] - 1)
    bay = scene.parking[np.where(left, 0, 1), block]
    code = _MATERIAL_CODE
    return np.select(
        [beyond <= 0, (beyond <= PARKING_WIDTH) & bay, beyond <= PARKING_WIDTH + SIDEWALK_WIDTH],
        [code["road"], code["parking"], code["sidewalk"]],
        code["terrain"],
    )


def _material_raw_ids() -> np.ndarray:
    """SemanticKITTI raw id of each material, looked up by class name in the dataset config."""
    classes = dataset_config("semantickitti").classes
    missing = [m for m in MATERIALS if m not in classes.names]
    if missing:
        raise ConfigError(f"simulator: classes {missing} are not in the semantickitti class map")
    return np.array([classes.raw_ids[classes.names.index(m)] for m in MATERIALS], dtype=np.uint32)


def _simulate_scan(index: int, rng: np.random.Generator, scene: _Scene, sensor: SensorModel) -> SimulatedScan:
    trajectory, prims = scene.trajectory, scene.prims
    period = sensor.scan_period_s
    n_fire = sensor.firings_per_ring
    elev = np.radians(np.asarray(sensor.elevations_deg, dtype=np.float64))[:, None]  # (R, 1)
    n_rings = elev.shape[0]

    # Firing k of the sweep: fraction f_k, time from the reference instant, sensor azimuth.
    fraction = (np.arange(n_fire) + rng.random()) / n_fire
    rel_time = (fraction - KITTI_SWEEP.reference_fraction) * period
    azimuth = np.radians(KITTI_SWEEP.start_azimuth_deg) - 2 * np.pi * fraction  # clockwise
    stamp = index * period
    sx, sy, heading = trajectory.pose_at(stamp + rel_time)  # sensor pose at each firing
    origin = np.stack([sx, sy, np.zeros(n_fire)], axis=-1)  # (F, 3)
    world_az = heading + azimuth
    cos_e = np.cos(elev)
    direction = np.stack(
        [cos_e * np.cos(world_az), cos_e * np.sin(world_az), np.broadcast_to(np.sin(elev), (n_rings, n_fire))],
        axis=-1,
    )  # (R, F, 3)

    # Ground plane first (the sensor stays level at z = 0, the ground is z = -height).
    sin_e = np.sin(elev[:, 0])
    with np.errstate(divide="ignore"):
        t_ground = np.where(sin_e < 0, -sensor.height_m / sin_e, np.inf)
    best_t = np.broadcast_to(t_ground[:, None], (n_rings, n_fire)).copy()
    best_id = np.full((n_rings, n_fire), -1, dtype=np.int64)

    # Primitives, each against the firings inside its azimuth window seen from mid-sweep.
    px, py, _ = trajectory.pose_at(stamp)
    centers, sizes = scene.centers, scene.sizes
    extent = np.hypot(sizes[:, 0], sizes[:, 1]) + trajectory.speed_mps * period  # footprint + travel
    offset = centers[:, :2] - np.array([px, py])
    dist = np.hypot(offset[:, 0], offset[:, 1])
    bearing = np.arctan2(offset[:, 1], offset[:, 0])
    for p in np.flatnonzero(dist - extent < sensor.max_range_m):
        if dist[p] <= extent[p] + 0.5:
            cols = np.arange(n_fire)
        else:
            half_angle = np.arcsin(extent[p] / dist[p])
            cols = np.flatnonzero(np.abs(np.angle(np.exp(1j * (world_az - bearing[p])))) <= half_angle)
        if cols.size == 0:
            continue
        kind = prims.kind[p]
        args = (centers[p], sizes[p], prims.yaw[p]) if kind == BOX else (centers[p], sizes[p])
        t = _HITS[kind](origin[cols][None], direction[:, cols], *args)
        current = best_t[:, cols]
        closer = t < current
        if closer.any():
            best_t[:, cols] = np.where(closer, t, current)
            best_id[:, cols] = np.where(closer, p, best_id[:, cols])

    # Returns: range limits, noise, dropouts growing with range.
    measured = best_t + rng.normal(0.0, sensor.range_noise_m, best_t.shape)
    lost = rng.random(best_t.shape) < sensor.dropout + sensor.far_dropout * (best_t / sensor.max_range_m) ** 2
    valid = np.isfinite(best_t) & (best_t >= sensor.min_range_m) & (best_t <= sensor.max_range_m) & ~lost

    # Materials -> labels and remission; the ground's material from where it is hit.
    material = np.where(best_id >= 0, scene.material[np.maximum(best_id, 0)], 0)
    ground = valid & (best_id < 0)
    ring_g, fire_g = np.nonzero(ground)
    hit_xy = origin[fire_g, :2] + best_t[ring_g, fire_g, None] * direction[ring_g, fire_g, :2]
    material[ground] = _ground_material(scene, hit_xy[:, 0], hit_xy[:, 1])
    instance = scene.instance[best_id]  # -1 -> the appended 0
    labels = scene.raw_ids[material] | (instance << np.uint32(16))
    remission = scene.remission[material]
    remission = np.clip(remission + rng.normal(0.0, sensor.remission_noise, remission.shape), 0.0, 0.99)

    # KITTI storage order: ring by ring, each by increasing sensor azimuth in [0, 2pi).
    order = np.argsort(np.mod(azimuth, 2 * np.pi), kind="stable")
    keep = valid[:, order]
    ring_index = np.broadcast_to(np.arange(n_rings, dtype=np.int32)[:, None], keep.shape)[keep]
    col = np.broadcast_to(order[None], keep.shape)[keep]
    r = measured[:, order][keep]
    e = np.broadcast_to(elev, keep.shape)[keep]
    a = azimuth[col]
    raw_xyz = np.stack([r * np.cos(e) * np.cos(a), r * np.cos(e) * np.sin(a), r * np.sin(e)], axis=-1)

    # Deskewed twin: each point through its firing pose into the frame of the reference pose.
    pose = _pose(float(px), float(py), float(trajectory.yaw_rate * stamp))
    world = origin[col] + r[:, None] * direction[:, order][keep]
    deskewed_xyz = (world - pose[:3, 3]) @ pose[:3, :3]
    remission_kept = remission[:, order][keep].astype(np.float32)[:, None]

    return SimulatedScan(
        raw_points=np.concatenate([raw_xyz.astype(np.float32), remission_kept], axis=1),
        deskewed_points=np.concatenate([deskewed_xyz.astype(np.float32), remission_kept], axis=1),
        ring_index=np.ascontiguousarray(ring_index),
        firing_index=col.astype(np.int32),
        firing_time=rel_time,
        rel_time=rel_time[col],
        labels_raw=labels[:, order][keep],
        pose=pose,
        stamp=float(stamp),
    )
