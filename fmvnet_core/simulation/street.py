"""The simulated street: the path the vehicle drives, the solids laid out along it and the
material of the ground at any point.

World frame = LiDAR frame of scan 0 at its reference instant, ground at z = -height. The vehicle
drives at constant speed and yaw rate, so its path is a straight line or a circular arc, and the
street follows that path. Each seed draws the street's cross-section (lanes, lane width, parking
bays, grass verge, sidewalk width, how far back the buildings stand) and how densely it is
filled. The ground is a plane whose class comes from the lateral offset to the path (road,
parking bays, verge, sidewalk, then per block terrain, other ground or a parking lot), the
sidewalks raised on it by a kerb (:meth:`StreetScene.ground_ranges`); buildings,
fences, hedges, vehicles (a body and a cabin), bicycles, motorcycles and signs are yawed boxes,
poles, trunks, people and riders vertical cylinders, tree crowns and bushes ellipsoids
(:mod:`fmvnet_core.simulation.solids`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from .materials import MATERIAL_CODE, material_raw_ids, remission_deciles
from .solids import BOX, CYLINDER, ELLIPSOID, Solids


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


BLOCK_M = 25.0  # parking bays and what lies beyond the sidewalk are decided per block of this length
#: What the ground beyond the sidewalk of a block is, and how often.
BEYOND = (("terrain", 0.55), ("other-ground", 0.25), ("parking", 0.2))


@dataclass(frozen=True)
class CrossSection:
    """One seed's street across: lateral distances (m) from the driven line, per side (left, right)."""

    road_edge: tuple[float, float]  # driven line to the kerb
    lane_width: float
    parking_width: float  # bay beyond the kerb where the block has one, else sidewalk
    verge: tuple[float, float]  # grass between the bay line and the sidewalk
    sidewalk: tuple[float, float]  # sidewalk width
    setback: tuple[float, float]  # sidewalk's back edge to the nearest facades (narrow streets: ~0)
    kerb: float  # height of the sidewalks above the road

    @classmethod
    def draw(cls, rng: np.random.Generator) -> CrossSection:
        lane = rng.uniform(2.8, 3.7)
        left_lanes = 1 + int(rng.random() < 0.3)  # oncoming lanes
        right_lanes = int(rng.random() < 0.25)  # lanes beside the driven one
        verge = tuple(rng.uniform(0.5, 2.5) if rng.random() < 0.3 else 0.0 for _ in range(2))
        narrow = rng.random() < 0.5  # buildings right behind the sidewalk
        setback = tuple(rng.uniform(0.0, 1.0) if narrow else rng.uniform(1.0, 4.0) for _ in range(2))
        return cls(
            road_edge=(lane * (0.5 + left_lanes), lane * (0.5 + right_lanes) + rng.uniform(0.0, 0.5)),
            lane_width=lane, parking_width=rng.uniform(2.0, 2.6), verge=(verge[0], verge[1]),
            sidewalk=(rng.uniform(2.0, 5.0), rng.uniform(2.0, 5.0)), setback=(setback[0], setback[1]),
            kerb=rng.uniform(0.08, 0.2),
        )

    def sidewalk_start(self, side_i: int) -> float:
        """Beyond the kerb of side ``side_i`` (0 left, 1 right), where its sidewalk starts."""
        return self.parking_width + self.verge[side_i]

    def sidewalk_end(self, side_i: int) -> float:
        return self.sidewalk_start(side_i) + self.sidewalk[side_i]


#: World (x, y, heading) of a spot at an arc length and a distance beyond one side's kerb.
Placer = Callable[[float, float], tuple[float, float, float]]


@dataclass(frozen=True)
class StreetScene:
    """The street and what every scan of it reads: the solids also as arrays, once."""

    trajectory: Trajectory
    section: CrossSection
    solids: Solids
    parking: np.ndarray  # (2, blocks) bool: left / right side of the block has a parking bay
    beyond: np.ndarray  # (2, blocks) material code of the ground beyond each side's sidewalk
    arc_min: float  # arc length where the first block starts
    centers: np.ndarray  # (P, 3) solid centres
    sizes: np.ndarray  # (P, 3) solid sizes (see solids.BOX, CYLINDER, ELLIPSOID)
    material: np.ndarray  # (P,) int64 material code of each solid
    instance: np.ndarray  # (P + 1,) uint32 instance id of each solid, then 0 for the ground
    raw_ids: np.ndarray  # (materials,) uint32 SemanticKITTI raw id of each material
    remission_deciles: np.ndarray  # (materials, 11) measured remission deciles of each material

    @classmethod
    def build(cls, trajectory: Trajectory, section: CrossSection, solids: Solids, parking: np.ndarray,
              beyond: np.ndarray, arc_min: float) -> StreetScene:
        return cls(
            trajectory=trajectory,
            section=section,
            solids=solids,
            parking=parking,
            beyond=beyond,
            arc_min=arc_min,
            centers=np.asarray(solids.center),
            sizes=np.asarray(solids.size),
            material=np.array([MATERIAL_CODE[m] for m in solids.material], dtype=np.int64),
            instance=np.append(np.asarray(solids.instance, dtype=np.uint32), np.uint32(0)),
            raw_ids=material_raw_ids(),
            remission_deciles=remission_deciles(),
        )

    def ground_ranges(self, origin: np.ndarray, direction: np.ndarray, ground_z: float) -> np.ndarray:
        """(R, F) ray parameter where rays from ``origin`` (F, 3) along ``direction`` (R, F, 3) meet
        the ground at ``ground_z``: the raised sidewalk's top where they meet it there, else the
        road's plane (a ray under the kerb's height that meets it in a sidewalk hits the kerb's
        face, which is so put there); inf for rays that do not descend."""
        down = direction[..., 2] < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            t_road = np.where(down, (ground_z - origin[None, :, 2]) / direction[..., 2], np.inf)
            t_walk = np.where(down, (ground_z + self.section.kerb - origin[None, :, 2]) / direction[..., 2], np.inf)
        walk_xy = origin[None, :, :2] + np.where(down, t_walk, 0.0)[..., None] * direction[..., :2]
        on_walk = down & (self.ground_material(walk_xy[..., 0], walk_xy[..., 1]) == MATERIAL_CODE["sidewalk"])
        return np.where(on_walk, t_walk, t_road)

    def ground_material(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Material code of ground hits at world (x, y), from their street coordinates."""
        arc, lateral = self.trajectory.street_coords(x, y)
        side = np.where(lateral > 0, 0, 1)
        s = self.section
        beyond = np.abs(lateral) - np.array(s.road_edge)[side]
        block = np.clip(((arc - self.arc_min) // BLOCK_M).astype(np.int64), 0, self.parking.shape[1] - 1)
        bay = self.parking[side, block]
        sidewalk_start = s.parking_width + np.array(s.verge)[side]
        code = MATERIAL_CODE
        return np.select(
            [beyond <= 0, (beyond <= s.parking_width) & bay, beyond <= s.parking_width,
             beyond <= sidewalk_start, beyond <= sidewalk_start + np.array(s.sidewalk)[side]],
            [code["road"], code["parking"], code["sidewalk"], code["terrain"], code["sidewalk"]],
            self.beyond[side, block],
        )


@dataclass(frozen=True)
class _Layout:
    """What every phase of laying out the street shares: the draws, the cross-section, the solids
    so far, the span of arc lengths, the ground height and the next free instance id."""

    rng: np.random.Generator
    section: CrossSection
    solids: Solids
    arc_min: float
    arc_max: float
    ground_z: float
    next_instance: Iterator[int]

    def count(self, per_m: float) -> int:
        """A Poisson number of things at ``per_m`` per metre of street."""
        return int(self.rng.poisson(per_m * (self.arc_max - self.arc_min)))

    def box(self, place: tuple[float, float, float], length: float, width: float, bottom: float, top: float,
            material: str, instance: int = 0, yaw: float = 0.0) -> None:
        """A box along the street at ``place`` from ``bottom`` to ``top`` above the ground."""
        x, y, heading = place
        self.solids.add(BOX, (x, y, self.ground_z + (bottom + top) / 2), (length / 2, width / 2, (top - bottom) / 2),
                        material, heading + yaw, instance)

    def cylinder(self, place: tuple[float, float, float], radius: float, bottom: float, top: float,
                 material: str, instance: int = 0) -> None:
        x, y, _ = place
        self.solids.add(CYLINDER, (x, y, self.ground_z + (bottom + top) / 2), (radius, radius, (top - bottom) / 2),
                        material, 0.0, instance)

    def ellipsoid(self, place: tuple[float, float, float], radii: tuple[float, float, float], center_z: float,
                  material: str) -> None:
        x, y, _ = place
        self.solids.add(ELLIPSOID, (x, y, self.ground_z + center_z), radii, material)


def lay_out_street(
    rng: np.random.Generator, street: Trajectory, arc_min: float, arc_max: float, ground_z: float
) -> StreetScene:
    """Seeded street along ``street`` between two arc lengths: its cross-section, its solids, its
    parking bays and the ground beyond its sidewalks."""
    section = CrossSection.draw(rng)
    layout = _Layout(rng, section, Solids(), arc_min, arc_max, ground_z, iter(range(1, 1 << 16)))
    n_blocks = int(np.ceil((arc_max - arc_min) / BLOCK_M))
    parking = rng.random((2, n_blocks)) < rng.uniform(0.1, 0.6)  # (left/right, block) has a parking bay
    beyond = np.array([MATERIAL_CODE[name] for name, _ in BEYOND])[_pick(rng, BEYOND, (2, n_blocks))]
    vehicle_density = rng.uniform(0.1, 0.45)  # share of the bays' length taken by parked vehicles
    for side_i, side in enumerate((1.0, -1.0)):
        place = _side_placer(street, section, side)
        _buildings_and_lots(layout, place, side_i)
        _vegetation(layout, place, side_i)
        _poles_and_signs(layout, place, side_i)
        _parked_vehicles(layout, place, parking[side_i], vehicle_density)
        _sidewalk_users(layout, place, side_i)
    _traffic(layout, street)
    return StreetScene.build(street, section, layout.solids, parking, beyond, arc_min)


def _pick(rng: np.random.Generator, table: tuple[tuple[str, float], ...], size: tuple[int, ...] = ()) -> np.ndarray:
    """Indices into a table of (name, share) drawn by the shares."""
    return rng.choice(len(table), size=size, p=[share for _, share in table])


def _side_placer(street: Trajectory, section: CrossSection, side: float) -> Placer:
    """Placement beyond the kerb of one side (+1 left, -1 right)."""
    edge = section.road_edge[0 if side > 0 else 1]

    def place(arc: float, beyond: float) -> tuple[float, float, float]:
        return street.place(arc, side * (edge + beyond))

    return place


def _buildings_and_lots(layout: _Layout, place: Placer, side_i: int) -> None:
    """Facades of varied length, height and setback, with open lots (behind a fence) between some."""
    rng = layout.rng
    back = layout.section.sidewalk_end(side_i)
    arc = layout.arc_min + rng.uniform(0, 10)
    while arc < layout.arc_max:
        length = rng.uniform(6, 40)
        if rng.random() < 0.92:
            depth, height = rng.uniform(8, 15), rng.uniform(3, 22)
            setback = layout.section.setback[side_i] + rng.uniform(0, 2)
            layout.box(place(arc + length / 2, back + setback + depth / 2), length, depth, 0.0, height, "building")
        else:
            fence_h, offset = rng.uniform(0.8, 2.2), rng.uniform(0.1, 1.5)
            layout.box(place(arc + length / 2, back + offset), length, 0.08, 0.0, fence_h, "fence")
        arc += length + rng.uniform(0.5, 8)


def _vegetation(layout: _Layout, place: Placer, side_i: int) -> None:
    """Trees (a trunk and a crown) on the sidewalk or verge, hedges along its back, bushes beyond."""
    rng, section = layout.rng, layout.section
    start, back = section.sidewalk_start(side_i), section.sidewalk_end(side_i)
    tree_spacing, tree_share = rng.uniform(5, 15), rng.uniform(0.3, 0.95)
    arc = layout.arc_min + rng.uniform(0, tree_spacing)
    while arc < layout.arc_max:
        if rng.random() < tree_share:
            spot = place(arc, rng.uniform(start - section.verge[side_i], start + 1.0))
            trunk_r, trunk_h = rng.uniform(0.1, 0.35), rng.uniform(2.0, 4.5)
            layout.cylinder(spot, trunk_r, 0.0, trunk_h, "trunk")
            crown, crown_z = rng.uniform(1.5, 5.0), rng.uniform(1.2, 3.0)
            layout.ellipsoid(spot, (crown, crown, crown_z), trunk_h + 0.7 * crown_z, "vegetation")
        arc += tree_spacing * rng.uniform(0.7, 1.3)
    hedge_share = rng.uniform(0.3, 0.95)
    arc = layout.arc_min + rng.uniform(0, 10)
    while arc < layout.arc_max:
        length = rng.uniform(4, 30)
        if rng.random() < hedge_share:
            hedge_h, hedge_w = rng.uniform(0.6, 2.5), rng.uniform(0.5, 1.5)
            layout.box(place(arc + length / 2, back + hedge_w / 2), length, hedge_w, 0.0, hedge_h, "vegetation")
        arc += length + rng.uniform(1, 10)
    for _ in range(layout.count(rng.uniform(0.15, 0.5))):
        r = rng.uniform(0.5, 2.5)
        spot = place(rng.uniform(layout.arc_min, layout.arc_max), back + rng.uniform(0.3, 8.0))
        layout.ellipsoid(spot, (r * rng.uniform(0.8, 1.6), r, 0.8 * r), 0.5 * r, "vegetation")


def _poles_and_signs(layout: _Layout, place: Placer, side_i: int) -> None:
    """Poles near the kerb, some carrying a sign facing the traffic; sign posts of their own."""
    rng = layout.rng
    spacing = rng.uniform(8, 35)
    arc = layout.arc_min + rng.uniform(0, spacing)
    while arc < layout.arc_max:
        offset = layout.section.sidewalk_start(side_i) + rng.uniform(0.2, 0.8)
        pole_h = rng.uniform(4.0, 9)  # above the signs it carries
        layout.cylinder(place(arc, offset), rng.uniform(0.05, 0.2), 0.0, pole_h, "pole")
        if rng.random() < 0.5:
            plate, sign_bottom = rng.uniform(0.5, 1.0), rng.uniform(1.8, 3.0)
            layout.box(place(arc, offset - 0.2), 0.04, plate, sign_bottom, sign_bottom + plate, "traffic-sign",
                       yaw=rng.normal(0.0, 0.2))
        arc += spacing * rng.uniform(0.5, 1.5)


#: Parked kinds of vehicle and their share of the parked ones.
PARKED = (("car", 0.8), ("truck", 0.06), ("other-vehicle", 0.06), ("motorcycle", 0.08))


def _parked_vehicles(layout: _Layout, place: Placer, bays: np.ndarray, density: float) -> None:
    """Parked vehicles in the blocks of this side that have a parking bay (``bays``)."""
    rng = layout.rng
    arc = layout.arc_min
    while arc < layout.arc_max:
        block = min(int((arc - layout.arc_min) // BLOCK_M), len(bays) - 1)
        if bays[block] and rng.random() < density:
            kind = PARKED[int(_pick(rng, PARKED))][0]
            length = _vehicle(layout, kind, lambda along, across: place(arc + along, across),
                              layout.section.parking_width / 2, rng.normal(0, 0.03))
            arc += length + rng.uniform(0.5, 3)
        else:
            arc += rng.uniform(4, 7)


def _vehicle(layout: _Layout, kind: str, at: Placer, across: float, yaw: float) -> float:
    """One vehicle of ``kind``, its back at ``at(0, across)``, facing along the street (``yaw``
    off it): a body and a cabin (vehicles), a frame and a rider (two wheels); returns its length."""
    rng, instance = layout.rng, next(layout.next_instance)
    if kind == "car":
        length, width = rng.uniform(3.6, 5.0), rng.uniform(1.6, 1.95)
        body_top, roof = rng.uniform(0.75, 1.0), rng.uniform(1.35, 1.75)
        cabin = rng.uniform(0.45, 0.65) * length
        layout.box(at(length / 2, across), length, width, 0.12, body_top, kind, instance, yaw)
        layout.box(at(length * 0.45, across), cabin, 0.9 * width, body_top, roof, kind, instance, yaw)
    elif kind in ("truck", "other-vehicle"):
        length, width, height = rng.uniform(6, 12), rng.uniform(2.3, 2.6), rng.uniform(2.6, 3.8)
        cab = 2.2 if kind == "truck" else 0.0  # a truck's cab ahead of its load; a bus or trailer is one box
        layout.box(at((length - cab) / 2, across), length - cab, width, 0.35 if cab else 0.3, height, kind, instance, yaw)
        if cab:
            layout.box(at(length - cab / 2, across), cab, width, 0.4, height * 0.8, kind, instance, yaw)
    else:  # bicycle, motorcycle, or their riders: the frame, then the rider on it
        motor = kind.startswith("motorcycl")
        length = rng.uniform(1.9, 2.3) if motor else rng.uniform(1.6, 1.8)
        frame = "motorcycle" if motor else "bicycle"
        label = kind if kind.endswith("ist") else frame
        layout.box(at(length / 2, across), length, 0.6 if motor else 0.12, 0.15, 1.1 if motor else 1.0, label,
                   instance, yaw)
        if label != frame:
            layout.cylinder(at(length * 0.45, across), rng.uniform(0.2, 0.28), 0.8, rng.uniform(1.55, 1.8), label,
                            instance)
    return length


def _sidewalk_users(layout: _Layout, place: Placer, side_i: int) -> None:
    """People standing or walking on the sidewalk, and parked bicycles."""
    rng, section = layout.rng, layout.section
    start, width = section.sidewalk_start(side_i), section.sidewalk[side_i]
    for _ in range(layout.count(rng.uniform(0.01, 0.06))):
        spot = place(rng.uniform(layout.arc_min, layout.arc_max), start + rng.uniform(0.3, width))
        layout.cylinder(spot, rng.uniform(0.18, 0.3), 0.0, rng.uniform(1.5, 1.95), "person", next(layout.next_instance))
    for _ in range(layout.count(rng.uniform(0.0, 0.03))):
        arc = rng.uniform(layout.arc_min, layout.arc_max)
        _vehicle(layout, "bicycle", lambda along, across: place(arc + along, across), start + rng.uniform(0.3, width),
                 rng.choice([0.0, np.pi / 2]))


#: Vehicles in the lanes and their shares.
TRAFFIC = (("car", 0.65), ("truck", 0.05), ("other-vehicle", 0.05), ("bicyclist", 0.13), ("motorcyclist", 0.12))


def _traffic(layout: _Layout, street: Trajectory) -> None:
    """Vehicles and riders standing in the lanes: oncoming ones on the left (riders at its kerb),
    following ones behind the sensor; riders also at the right kerb, clear of the sensor's path."""
    rng, section = layout.rng, layout.section
    for _ in range(layout.count(rng.uniform(0.008, 0.025))):
        kind = TRAFFIC[int(_pick(rng, TRAFFIC))][0]
        rider = kind.endswith("ist")
        arc = rng.uniform(layout.arc_min, layout.arc_max)
        if rng.random() < 0.6:  # oncoming
            lateral = section.road_edge[0] - 0.8 if rider else min(section.lane_width * rng.integers(1, 3),
                                                                   section.road_edge[0] - 1.2)
            yaw, along_sign = np.pi, -1.0
        elif arc < -8 or (rider and abs(arc) > 8):
            lateral, yaw, along_sign = (-section.road_edge[1] + 0.8 if rider else 0.0), 0.0, 1.0
        else:
            continue
        _vehicle(layout, kind, lambda along, across: street.place(arc + along_sign * along, across), lateral,
                 yaw + rng.normal(0, 0.03))
