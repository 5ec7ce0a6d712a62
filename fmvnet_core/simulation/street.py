"""The simulated street: the path the vehicle drives, the solids laid out along it and the
material of the ground at any point.

World frame = LiDAR frame of scan 0 at its reference instant, ground at z = -height. The vehicle
drives at constant speed and yaw rate, so its path is a straight line or a circular arc, and the
street follows that path. The ground is one plane whose class comes from the lateral offset to
the path (road, parking bays, sidewalk, terrain); buildings, fences, cars, trucks and traffic
signs are yawed boxes, poles, trunks and people vertical cylinders, tree crowns and bushes
ellipsoids (:mod:`fmvnet_core.simulation.solids`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from ..config import dataset_config
from ..errors import ConfigError
from .solids import BOX, CYLINDER, ELLIPSOID, Solids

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
MATERIAL_CODE = {name: i for i, name in enumerate(MATERIALS)}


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

#: World (x, y, heading) of a spot at an arc length and a distance beyond one side's road edge.
Placer = Callable[[float, float], tuple[float, float, float]]


@dataclass(frozen=True)
class StreetScene:
    """The street and what every scan of it reads: the solids also as arrays, once."""

    trajectory: Trajectory
    solids: Solids
    parking: np.ndarray  # (2, blocks) bool: left / right side of the block has a parking bay
    arc_min: float  # arc length where the first block starts
    centers: np.ndarray  # (P, 3) solid centres
    sizes: np.ndarray  # (P, 3) solid sizes (see solids.BOX, CYLINDER, ELLIPSOID)
    material: np.ndarray  # (P,) int64 material code of each solid
    instance: np.ndarray  # (P + 1,) uint32 instance id of each solid, then 0 for the ground
    raw_ids: np.ndarray  # (materials,) uint32 SemanticKITTI raw id of each material
    remission: np.ndarray  # (materials,) float64 mean remission of each material

    @classmethod
    def build(cls, trajectory: Trajectory, solids: Solids, parking: np.ndarray, arc_min: float) -> StreetScene:
        return cls(
            trajectory=trajectory,
            solids=solids,
            parking=parking,
            arc_min=arc_min,
            centers=np.asarray(solids.center),
            sizes=np.asarray(solids.size),
            material=np.array([MATERIAL_CODE[m] for m in solids.material], dtype=np.int64),
            instance=np.append(np.asarray(solids.instance, dtype=np.uint32), np.uint32(0)),
            raw_ids=_material_raw_ids(),
            remission=np.array(list(MATERIALS.values())),
        )

    def ground_material(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Index into MATERIALS of ground hits at world (x, y), from their street coordinates."""
        arc, lateral = self.trajectory.street_coords(x, y)
        left = lateral > 0
        beyond = np.where(left, lateral - ROAD_EDGE[1.0], -lateral - ROAD_EDGE[-1.0])
        block = np.clip(((arc - self.arc_min) // BLOCK_M).astype(np.int64), 0, self.parking.shape[1] - 1)
        bay = self.parking[np.where(left, 0, 1), block]
        code = MATERIAL_CODE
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


@dataclass(frozen=True)
class _Layout:
    """What every phase of laying out the street shares: the draws, the solids so far, the span
    of arc lengths, the ground height and the next free instance id."""

    rng: np.random.Generator
    solids: Solids
    arc_min: float
    arc_max: float
    ground_z: float
    next_instance: Iterator[int]


def lay_out_street(
    rng: np.random.Generator, street: Trajectory, arc_min: float, arc_max: float, ground_z: float
) -> StreetScene:
    """Seeded street along ``street`` between two arc lengths: its solids and parking bays.

    Offsets are measured outwards from each side's road edge: bay 0-2.5 m, sidewalk 2.5-5.5 m
    (people, trees, poles and signs), fences at 6.8 m, buildings set back 7.5-11 m.
    """
    layout = _Layout(rng, Solids(), arc_min, arc_max, ground_z, iter(range(1, 1 << 16)))
    n_blocks = int(np.ceil((arc_max - arc_min) / BLOCK_M))
    parking = rng.random((2, n_blocks)) < 0.4  # (left/right, block) has a parking bay
    for side_i, side in enumerate((1.0, -1.0)):
        place = _side_placer(street, side)
        _buildings_and_lots(layout, place)
        _poles_and_signs(layout, place)
        _trees(layout, place)
        _parked_vehicles(layout, place, parking[side_i])
        _pedestrians(layout, place)
    _oncoming_traffic(layout, street)
    return StreetScene.build(street, layout.solids, parking, arc_min)


def _side_placer(street: Trajectory, side: float) -> Placer:
    """Placement beyond the road edge of one side (+1 left, -1 right)."""
    edge = ROAD_EDGE[side]

    def place(arc: float, beyond: float) -> tuple[float, float, float]:
        return street.place(arc, side * (edge + beyond))

    return place


def _buildings_and_lots(layout: _Layout, place: Placer) -> None:
    """Buildings (some behind a hedge), with open lots (a fence and bushes) between some of them."""
    rng, solids, ground_z = layout.rng, layout.solids, layout.ground_z
    arc = layout.arc_min + rng.uniform(0, 10)
    while arc < layout.arc_max:
        length = rng.uniform(8, 30)
        if rng.random() < 0.8:
            depth, height = rng.uniform(8, 15), rng.uniform(5, 18)
            x, y, heading = place(arc + length / 2, rng.uniform(7.5, 11) + depth / 2)
            half = (length / 2, depth / 2, height / 2)
            solids.add(BOX, (x, y, ground_z + height / 2), half, "building", heading)
            if rng.random() < 0.4:  # a hedge in front
                hedge_h = rng.uniform(0.8, 1.8)
                x, y, heading = place(arc + length / 2, 6.2)
                half = (0.45 * length, 0.4, hedge_h / 2)
                solids.add(BOX, (x, y, ground_z + hedge_h / 2), half, "vegetation", heading)
        else:
            x, y, heading = place(arc + length / 2, 6.8)
            fence_h = rng.uniform(1.0, 2.0)
            solids.add(BOX, (x, y, ground_z + fence_h / 2), (length / 2, 0.05, fence_h / 2), "fence", heading)
            for _ in range(rng.integers(2, 7)):
                bx, by, _ = place(arc + rng.uniform(0, length), rng.uniform(8, 14))
                r = rng.uniform(0.8, 2.0)
                solids.add(ELLIPSOID, (bx, by, ground_z + 0.6 * r), (r, r, 0.8 * r), "vegetation")
        arc += length + rng.uniform(1, 8)


def _poles_and_signs(layout: _Layout, place: Placer) -> None:
    """Poles along the sidewalk, some carrying a sign facing the traffic."""
    rng, solids, ground_z = layout.rng, layout.solids, layout.ground_z
    arc = layout.arc_min + rng.uniform(0, 20)
    while arc < layout.arc_max:
        x, y, heading = place(arc, 5.3)
        pole_h = rng.uniform(4, 8)
        solids.add(CYLINDER, (x, y, ground_z + pole_h / 2), (0.1, 0.1, pole_h / 2), "pole")
        if rng.random() < 0.35:
            sx, sy, _ = place(arc, 5.0)
            sign_z = ground_z + min(pole_h, 3.2) - 0.4
            solids.add(BOX, (sx, sy, sign_z), (0.03, 0.35, 0.35), "traffic-sign", heading)
        arc += rng.uniform(15, 35)


def _trees(layout: _Layout, place: Placer) -> None:
    """Trees (a trunk and a crown) along the sidewalk, with gaps."""
    rng, solids, ground_z = layout.rng, layout.solids, layout.ground_z
    arc = layout.arc_min + rng.uniform(0, 15)
    while arc < layout.arc_max:
        if rng.random() < 0.75:
            x, y, _ = place(arc, rng.uniform(4.3, 5.2))
            trunk_r, trunk_h = rng.uniform(0.15, 0.3), rng.uniform(2.0, 3.0)
            solids.add(CYLINDER, (x, y, ground_z + trunk_h / 2), (trunk_r, trunk_r, trunk_h / 2), "trunk")
            crown, crown_z = rng.uniform(1.5, 3.0), rng.uniform(1.2, 2.2)
            crown_center = (x, y, ground_z + trunk_h + 0.8 * crown_z)
            solids.add(ELLIPSOID, crown_center, (crown, crown, crown_z), "vegetation")
        arc += rng.uniform(6, 15)


def _parked_vehicles(layout: _Layout, place: Placer, bays: np.ndarray) -> None:
    """Parked cars and trucks in the blocks of this side that have a parking bay (``bays``)."""
    rng, ground_z = layout.rng, layout.ground_z
    arc = layout.arc_min
    while arc < layout.arc_max:
        block = min(int((arc - layout.arc_min) // BLOCK_M), len(bays) - 1)
        if bays[block] and rng.random() < 0.55:
            truck = rng.random() < 0.1
            half = (4.0, 1.25, 1.6) if truck else (2.15, 0.9, 0.75)
            x, y, heading = place(arc + half[0], 1.25)
            layout.solids.add(BOX, (x, y, ground_z + half[2] + 0.05), half, "truck" if truck else "car",
                              heading + rng.normal(0, 0.03), next(layout.next_instance))
            arc += 2 * half[0] + rng.uniform(0.8, 3)
        else:
            arc += rng.uniform(4, 7)


def _pedestrians(layout: _Layout, place: Placer) -> None:
    """People standing on the sidewalk, one per 40 m on average."""
    rng, ground_z = layout.rng, layout.ground_z
    for _ in range(rng.poisson((layout.arc_max - layout.arc_min) / 40)):
        x, y, _ = place(rng.uniform(layout.arc_min, layout.arc_max), rng.uniform(PARKING_WIDTH + 0.5, 5.0))
        person_h = rng.uniform(1.55, 1.9)
        layout.solids.add(CYLINDER, (x, y, ground_z + person_h / 2), (0.25, 0.25, person_h / 2), "person",
                          instance=next(layout.next_instance))


def _oncoming_traffic(layout: _Layout, street: Trajectory) -> None:
    """Oncoming cars, standing still in the other lane, one per 50 m on average."""
    rng = layout.rng
    for _ in range(rng.poisson((layout.arc_max - layout.arc_min) / 50)):
        x, y, heading = street.place(rng.uniform(layout.arc_min, layout.arc_max), 4.0)
        layout.solids.add(BOX, (x, y, layout.ground_z + 0.8), (2.15, 0.9, 0.75), "car", heading + np.pi,
                          next(layout.next_instance))
