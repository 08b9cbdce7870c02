"""Brute-force capture judge: is the object caged by three point robots? (independent check)

This module deliberately shares nothing with the MICaD construction: it looks only at the
object polygon, the robot radius, three robot positions and an object pose, and decides by
computing the free configuration space of the object slice by slice.

At orientation theta, robot i (a point on the grown object) forbids the object positions
CO_i(theta) = q_i - R(theta) G, with G the grown object in its own frame (the reflected grown
object placed at q_i). The free slice is the complement of CO_1 u CO_2 u CO_3. The bounded free
regions are the holes of that union. Starting from the hole that holds the object's position,
we follow the overlapping holes in both orientation directions:

* the followed region meets the unbounded free region -> the object escapes;
* it vanishes -> that side of the inescapable region (ICS) is closed;
* both sides close, or the region survives a whole turn -> caged.

The judge errs only towards "escape": the rounded corners of G are chords inside the true arcs
(the c-obstacles are a little smaller than the truth), and two slices count as connected when
they come within the largest distance any c-obstacle boundary point can move between them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Point, Polygon

#: Orientation step between slices (rad).
DEFAULT_STEP_RAD = np.deg2rad(0.5)
#: Area (m^2) below which a slice region counts as empty (numerical dust of polygon booleans).
EMPTY_AREA_M2 = 1e-12
#: Robots this close to the object (m) touch it: the object's pose may sit on the boundary of
#: its free space (a grasp), and the followed region starts as this small disc around it.
TOUCH_M = 1e-7


@dataclass(frozen=True)
class CageVerdict:
    """Outcome of the judge. `theta_range` is the orientation interval (rad) of the followed
    region; `slices` holds (theta, region) pairs when requested (the ICS, slice by slice)."""

    caged: bool
    reason: str
    theta_range: tuple[float, float]
    slices: tuple[tuple[float, Polygon | MultiPolygon], ...] = field(default=(), repr=False)


def _grown_object(vertices: np.ndarray, radius_m: float, quad_segs: int) -> np.ndarray:
    shape = Polygon(np.asarray(vertices, dtype=float)).buffer(radius_m, quad_segs=quad_segs)
    return np.asarray(shape.exterior.coords)[:-1]


def _rot(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


class _Slicer:
    """C-space slices of the object for fixed point robots."""

    def __init__(self, vertices, radius_m: float, robots, quad_segs: int):
        self.g = _grown_object(vertices, radius_m, quad_segs)
        self.robots = np.asarray(robots, dtype=float).reshape(-1, 2)
        self.arm = float(np.max(np.hypot(*self.g.T)))  # farthest grown-object point from origin

    def slice(self, theta: float):
        """(bounded free regions, union of the outer shells) of the slice at orientation theta.

        The c-obstacles are congruent convex sets, so a hole of their union never holds another
        piece of it: the bounded free regions are exactly the interior rings of the union."""
        pts = self.g @ _rot(theta + np.pi).T
        union = shapely.union_all([Polygon(pts + q) for q in self.robots])
        parts = union.geoms if isinstance(union, MultiPolygon) else [union]
        holes = [Polygon(ring) for p in parts for ring in p.interiors]
        shells = shapely.union_all([Polygon(p.exterior) for p in parts])
        return [h for h in holes if h.area > EMPTY_AREA_M2], shells, union


def judge_capture(
    object_vertices,
    robot_radius_m: float,
    robots,
    pose,
    *,
    step_rad: float = DEFAULT_STEP_RAD,
    quad_segs: int = 32,
    keep_slices: bool = False,
) -> CageVerdict:
    """Decide whether point robots `robots` (3, 2) (world frame, m) cage the object of CCW
    `object_vertices` (object frame) grown by `robot_radius_m`, at `pose` (x, y, theta)."""
    sl = _Slicer(object_vertices, robot_radius_m, robots, quad_segs)
    theta0 = float(pose[2])
    p0 = Point(float(pose[0]), float(pose[1]))
    placed = Polygon(
        np.asarray(object_vertices, dtype=float) @ _rot(theta0).T + np.array(pose[:2], dtype=float)
    )
    depth = max(robot_radius_m - placed.distance(Point(q)) for q in sl.robots)
    if depth > TOUCH_M:
        return CageVerdict(
            False,
            f"the robots overlap the object at the given pose (by {depth:.2e} m)",
            (theta0, theta0),
        )
    holes, shells, _ = sl.slice(theta0)
    start = [h for h in holes if h.distance(p0) <= TOUCH_M]
    if not start:
        seed = p0.buffer(TOUCH_M, quad_segs=2)
        if not shells.covers(seed):
            return CageVerdict(
                False,
                "the object is in the unbounded free region: it escapes at once",
                (theta0, theta0),
            )
        # no free area around p0 and enclosed: robots touch the object there (an immobilizing
        # grasp is an isolated free point); follow the point itself
        start = [seed]
    region = shapely.union_all(start)
    # any c-obstacle boundary point moves at most arm * step between two slices
    slack = sl.arm * step_rad
    slices = [(theta0, region)]
    ends = []
    for direction in (+1, -1):
        current, theta, closed = region, theta0, False
        while abs(theta - theta0) < 2 * np.pi:
            theta += direction * step_rad
            holes, shells, _ = sl.slice(theta)
            # an octagon of circumradius slack / cos(pi/8) contains the true slack disc
            reach = current.buffer(slack / np.cos(np.pi / 8), quad_segs=2)
            if not shells.covers(reach):
                return CageVerdict(
                    False,
                    f"escapes near theta = {theta:.4f} rad",
                    (min(theta, theta0), max(theta, theta0)),
                )
            nxt = [h for h in holes if h.intersects(reach)]
            if not nxt:
                closed = True
                break
            current = shapely.union_all(nxt)
            if keep_slices:
                slices.append((theta, current))
        ends.append(theta if closed else theta0 + direction * 2 * np.pi)
        if not closed:
            break  # survived a full turn: bounded for every orientation
    lo, hi = min(ends + [theta0]), max(ends + [theta0])
    if keep_slices:
        slices.sort(key=lambda s: s[0])
    return CageVerdict(True, "caged", (lo, hi), tuple(slices) if keep_slices else ())
