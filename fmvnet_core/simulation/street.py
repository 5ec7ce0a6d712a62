"""The simulated street: the path the vehicle drives, the solids laid out along it and the
material of the ground at any point.

World frame = LiDAR frame of scan 0 at its reference instant, ground at z = -height. The vehicle
drives at constant speed and yaw rate, so its path is a straight line or a circular arc, and the
street follows that path. Each seed draws the street's cross-section (lanes, lane width, parking
bays, grass verge, sidewalk width, how far back the buildings stand) and how densely it is
filled. The ground is a plane whose class comes from the lateral offset to the path (road,
parking bays, verge, sidewalk, then per block terrain, other ground or a parking lot), the road
cambered down from its crown to the gutters, the sidewalks raised on it by a kerb
(:meth:`StreetScene.ground_ranges`). Houses are rows of facade segments (setbacks and heights
a little apart, recessed entrances, bays), in terraces or apart with gardens between; fences
are thin panels between posts; hedges, vehicles (body and cabin, or cab and cargo box, over
their wheels), bicycles, motorcycles and signs are yawed boxes too, poles, trunks, people and
riders vertical cylinders, tree crowns and bushes ellipsoids (:mod:`fmvnet_core.simulation.solids`).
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


#: Passes that bring a ray's meeting with the cambered road to the road's height where it meets it.
CAMBER_ITERATIONS = 2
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
    kerb: float  # height of the sidewalks above the road's datum
    camber: float  # the road's cross fall, from its crown (mid-carriageway) down to both gutters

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
            kerb=rng.uniform(0.08, 0.2), camber=rng.uniform(0.01, 0.03),
        )

    def road_drop(self, lateral: np.ndarray) -> np.ndarray:
        """How far the road lies below its datum at a lateral offset: the camber falls from the
        crown to the gutters, the bays and the ground beyond lie at the gutters' height."""
        crown = (self.road_edge[0] - self.road_edge[1]) / 2
        half_width = (self.road_edge[0] + self.road_edge[1]) / 2
        return self.camber * np.minimum(np.abs(lateral - crown), half_width)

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
        the ground, whose datum is ``ground_z``: the raised sidewalk's top where they meet it there,
        else the cambered road (a ray under the kerb's height that meets it in a sidewalk hits the
        kerb's face, which is so put there); inf for rays that do not descend."""
        down = direction[..., 2] < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            t_road = np.where(down, (ground_z - origin[None, :, 2]) / direction[..., 2], np.inf)
            t_walk = np.where(down, (ground_z + self.section.kerb - origin[None, :, 2]) / direction[..., 2], np.inf)
            for _ in range(CAMBER_ITERATIONS):  # the plane under the last hit: the fall is gentle, this converges
                hit = origin[None, :, :2] + np.where(down, t_road, 0.0)[..., None] * direction[..., :2]
                _, lateral = self.trajectory.street_coords(hit[..., 0], hit[..., 1])
                drop = self.section.road_drop(lateral)
                t_road = np.where(down, (ground_z - drop - origin[None, :, 2]) / direction[..., 2], np.inf)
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
    vehicle_density = rng.uniform(0.1, 0.32)  # share of the bays' length taken by parked vehicles
    for side_i, side in enumerate((1.0, -1.0)):
        place = _side_placer(street, section, side)
        open_spans = _buildings_and_lots(layout, place, side_i)
        _vegetation(layout, place, side_i, open_spans)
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


def _buildings_and_lots(layout: _Layout, place: Placer, side_i: int) -> list[tuple[float, float]]:
    """Houses along the side, in a row (terraced: next to next) or apart (detached: a yard
    between), with open lots behind a fence among them; returns the open spans of arc (the yards
    and lots), where the ground beyond the sidewalk shows and gardens grow."""
    rng, section = layout.rng, layout.section
    back = section.sidewalk_end(side_i)
    terraced = rng.random() < 0.5
    open_spans = []
    arc = layout.arc_min + rng.uniform(0, 10)
    while arc < layout.arc_max:
        length = rng.uniform(8, 40)
        if rng.random() < 0.92:
            _house(layout, place, arc, length, back + section.setback[side_i] + rng.uniform(0, 1))
        else:
            _fence(layout, place, arc, length, back + rng.uniform(0.1, 1.5))
            open_spans.append((arc, arc + length))
        gap = rng.uniform(0.0, 1.5) if terraced else rng.uniform(2, 8)
        open_spans.append((arc + length, arc + length + gap))
        arc += length + gap
    return open_spans


def _house(layout: _Layout, place: Placer, arc: float, length: float, front: float) -> None:
    """A house whose facade starts ``front`` beyond the kerb: a row of facade segments with
    slightly different setbacks and heights (a real facade is not one plane), some recessed as
    entrances, some with a bay or porch standing out of them at the ground."""
    rng = layout.rng
    depth, height = rng.uniform(8, 15), rng.uniform(3, 22)
    end = arc + length
    while arc < end - 1.0:
        seg = min(rng.uniform(3, 12), end - arc)
        entrance = rng.random() < 0.15
        if entrance:
            seg = min(rng.uniform(1.2, 2.5), seg)
        setback = front + (rng.uniform(0.6, 1.5) if entrance else rng.uniform(0, 0.6))
        top = height * rng.uniform(0.85, 1.0)
        layout.box(place(arc + seg / 2, setback + depth / 2), seg, depth, 0.0, top, "building")
        if not entrance and seg > 3 and rng.random() < 0.3:  # a bay window, porch or shop front
            out, bay = rng.uniform(0.3, 1.0), rng.uniform(1.5, min(4.0, seg - 1))
            layout.box(place(arc + rng.uniform(bay / 2, seg - bay / 2), setback - out / 2), bay, out, 0.0,
                       rng.uniform(2.5, min(4.0, top)), "building")
        arc += seg


def _fence(layout: _Layout, place: Placer, arc: float, length: float, offset: float) -> None:
    """A low fence ``offset`` beyond the kerb: thin panels between posts, a panel missing or a
    gate open now and then."""
    rng = layout.rng
    height = rng.uniform(0.5, 1.3)
    end = arc + length
    while arc < end:
        panel = min(rng.uniform(2.0, 3.5), end - arc)
        if rng.random() < 0.85:
            layout.box(place(arc + panel / 2, offset), panel, 0.05, 0.05, height, "fence")
        layout.cylinder(place(arc, offset), 0.05, 0.0, height + 0.1, "fence")  # the post it hangs on
        arc += panel


def _vegetation(layout: _Layout, place: Placer, side_i: int, open_spans: list[tuple[float, float]]) -> None:
    """Street trees (a trunk and a crown) on the sidewalk or verge, hedges along its back, and
    gardens where the houses leave room: bushes in the front yards and, in the open spans between
    houses (``open_spans``), bushes and trees further back."""
    rng, section = layout.rng, layout.section
    start, back = section.sidewalk_start(side_i), section.sidewalk_end(side_i)
    tree_spacing, tree_share = rng.uniform(6, 16), rng.uniform(0.2, 0.7)
    arc = layout.arc_min + rng.uniform(0, tree_spacing)
    while arc < layout.arc_max:
        if rng.random() < tree_share:
            _tree(layout, place(arc, rng.uniform(start - section.verge[side_i], start + 1.0)))
        arc += tree_spacing * rng.uniform(0.7, 1.3)
    hedge_share = rng.uniform(0.4, 0.95)
    arc = layout.arc_min + rng.uniform(0, 10)
    while arc < layout.arc_max:
        length = rng.uniform(4, 30)
        if rng.random() < hedge_share:
            hedge_h, hedge_w = rng.uniform(0.6, 2.0), rng.uniform(0.5, 1.5)
            layout.box(place(arc + length / 2, back + hedge_w / 2), length, hedge_w, 0.0, hedge_h, "vegetation")
        arc += length + rng.uniform(1, 10)
    spans = np.array(open_spans).reshape(-1, 2)
    front_yard = section.setback[side_i]
    for _ in range(layout.count(rng.uniform(0.15, 0.45))):
        arc = rng.uniform(layout.arc_min, layout.arc_max)
        in_the_open = bool(np.any((spans[:, 0] <= arc) & (arc < spans[:, 1])))
        if not in_the_open and front_yard < 1.0:
            continue  # no garden: the facade stands at the sidewalk
        spot = place(arc, back + rng.uniform(0.3, 10.0 if in_the_open else front_yard))
        if in_the_open and rng.random() < 0.2:
            _tree(layout, spot)
        else:
            r = rng.uniform(0.5, 2.0)  # a garden's shrubs, mostly below a person's height, a row of them
            layout.ellipsoid(spot, (r * rng.uniform(1.0, 2.5), r, 0.8 * r), 0.5 * r, "vegetation")


def _tree(layout: _Layout, spot: tuple[float, float, float]) -> None:
    """A tree: a bare trunk up to the crown, which starts well above a person's head."""
    rng = layout.rng
    trunk_h = rng.uniform(3.0, 6.0)
    layout.cylinder(spot, rng.uniform(0.08, 0.3), 0.0, trunk_h, "trunk")
    crown, crown_z = rng.uniform(1.5, 4.0), rng.uniform(1.2, 3.0)
    layout.ellipsoid(spot, (crown, crown, crown_z), trunk_h + 0.8 * crown_z, "vegetation")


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
#: Trucks and buses are rare in residential streets (00/000000-000001 hold none); a few keep the
#: classes in the data.
PARKED = (("car", 0.88), ("truck", 0.02), ("other-vehicle", 0.02), ("motorcycle", 0.08))
CAR_CLEARANCE = 0.3  # bumpers and sills above the road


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
        layout.box(at(length / 2, across), length, width, CAR_CLEARANCE, body_top, kind, instance, yaw)
        layout.box(at(length * 0.45, across), cabin, 0.9 * width, body_top, roof, kind, instance, yaw)
        overhang = rng.uniform(0.6, 0.9)  # bumper to axle
        _wheels(layout, at, across, (overhang, length - overhang), 0.6, width, CAR_CLEARANCE, kind, instance, yaw)
    elif kind == "truck":  # a cab, a gap, the cargo box on its frame; the road shows between the axles
        length, width, height = rng.uniform(6, 12), rng.uniform(2.3, 2.55), rng.uniform(3.0, 3.8)
        cab, gap, floor = rng.uniform(2.0, 2.4), rng.uniform(0.3, 0.7), rng.uniform(1.0, 1.25)
        cargo = length - cab - gap
        layout.box(at(cargo / 2, across), cargo, width, floor, height, kind, instance, yaw)
        layout.box(at(length - cab / 2, across), cab, width, 0.5, rng.uniform(2.6, height), kind, instance, yaw)
        rear = rng.uniform(1.0, 1.6)  # back to the rear axle
        _wheels(layout, at, across, (rear,), 1.0, width, floor, kind, instance, yaw)
        _wheels(layout, at, across, (length - cab / 2,), 1.0, width, 0.5, kind, instance, yaw)
    elif kind == "other-vehicle":  # a bus, a caravan or a trailer: one long box above its wheels
        length, width, height = rng.uniform(5, 12), rng.uniform(2.2, 2.55), rng.uniform(2.5, 3.4)
        clearance = rng.uniform(0.3, 0.45)
        layout.box(at(length / 2, across), length, width, clearance, height, kind, instance, yaw)
        overhang = rng.uniform(1.0, 2.5)
        _wheels(layout, at, across, (overhang, length - overhang), 1.0, width, clearance, kind, instance, yaw)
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


def _wheels(layout: _Layout, at: Placer, across: float, axles: tuple[float, ...], diameter: float, width: float,
            top: float, kind: str, instance: int, yaw: float) -> None:
    """The wheels of a vehicle under its body (up to ``top``), one box per axle across its
    width: between the axles, the ground under the body shows. They reach below the road's
    datum, to stand on it wherever its camber lowers it."""
    for along in axles:
        layout.box(at(along, across), diameter, width, -0.3, top, kind, instance, yaw)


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


FOLLOWING_M = 16.0  # the back of a following vehicle at least this far behind the sensor (its front ~1 s back)
#: Vehicles in the lanes and their shares.
TRAFFIC = (("car", 0.7), ("truck", 0.025), ("other-vehicle", 0.025), ("bicyclist", 0.13), ("motorcyclist", 0.12))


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
        elif arc < -FOLLOWING_M or (rider and abs(arc) > 8):
            lateral, yaw, along_sign = (-section.road_edge[1] + 0.8 if rider else 0.0), 0.0, 1.0
        else:
            continue
        _vehicle(layout, kind, lambda along, across: street.place(arc + along_sign * along, across), lateral,
                 yaw + rng.normal(0, 0.03))
