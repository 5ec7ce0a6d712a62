"""The simulated street's solids and where a ray enters each: yawed boxes, vertical cylinders and
axis-aligned ellipsoids, intersected analytically and vectorised over rays."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

#: Kinds of solid; ``size`` holds half extents (box), (radius, radius, half height) (cylinder)
#: or the three radii (ellipsoid).
BOX, CYLINDER, ELLIPSOID = 0, 1, 2


@dataclass
class Solids:
    """The scene's solids, one row each."""

    kind: list[int] = field(default_factory=list)
    center: list[tuple[float, ...]] = field(default_factory=list)
    size: list[tuple[float, ...]] = field(default_factory=list)
    yaw: list[float] = field(default_factory=list)
    material: list[str] = field(default_factory=list)
    instance: list[int] = field(default_factory=list)

    def add(
        self, kind: int, center: Sequence[float], size: Sequence[float], material: str, yaw: float = 0.0,
        instance: int = 0,
    ) -> None:
        self.kind.append(kind)
        self.center.append(tuple(center))
        self.size.append(tuple(size))
        self.yaw.append(float(yaw))
        self.material.append(material)
        self.instance.append(instance)


def hit_box(origin: np.ndarray, direction: np.ndarray, center: np.ndarray, half: np.ndarray, yaw: float) -> np.ndarray:
    """Ray parameter of the entry into a yawed box (inf on a miss), slab method (a slab the ray
    runs parallel to gives NaN bounds, which fmax / fmin pass over)."""
    c, s = np.cos(yaw), np.sin(yaw)
    rel = origin - center
    q = (c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1], rel[..., 2])
    dl = (c * direction[..., 0] + s * direction[..., 1], -s * direction[..., 0] + c * direction[..., 1],
          direction[..., 2])
    t_near: np.ndarray | float = -np.inf
    t_far: np.ndarray | float = np.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis in range(3):
            inv = 1.0 / dl[axis]
            t1, t2 = (-half[axis] - q[axis]) * inv, (half[axis] - q[axis]) * inv
            t_near, t_far = np.fmax(t_near, np.minimum(t1, t2)), np.fmin(t_far, np.maximum(t1, t2))
    return np.where((t_far >= t_near) & (t_near > 0), t_near, np.inf)


def hit_cylinder(origin: np.ndarray, direction: np.ndarray, center: np.ndarray, size: np.ndarray) -> np.ndarray:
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


def hit_ellipsoid(origin: np.ndarray, direction: np.ndarray, center: np.ndarray, radii: np.ndarray) -> np.ndarray:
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


def hit_solid(
    kind: int, origin: np.ndarray, direction: np.ndarray, center: np.ndarray, size: np.ndarray, yaw: float
) -> np.ndarray:
    """Ray parameter of the entry into a solid of ``kind`` (inf on a miss); only boxes are yawed."""
    if kind == BOX:
        return hit_box(origin, direction, center, size, yaw)
    if kind == CYLINDER:
        return hit_cylinder(origin, direction, center, size)
    return hit_ellipsoid(origin, direction, center, size)
