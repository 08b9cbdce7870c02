"""Scene files (`micad-scene/1`): the object, the robots' radius, the workspace and obstacles.

Units are metres and radians. Polygons are stored counter-clockwise (a clockwise polygon in the
file is accepted and reversed). The object must be convex for now (the MICaD construction and
CLEAR assume it); obstacles may be any simple polygon.

The object and each obstacle may give `height_m` (metres above the floor), which only the
simulated overhead cameras use (an obstacle taller than the robots' LED plane hides LEDs from
cameras looking past it). Without it obstacles are `DEFAULT_OBSTACLE_HEIGHT_M` (a chair, a
desk) and the object `DEFAULT_OBJECT_HEIGHT_M` tall.

Values that look like the wrong unit are refused with a hint: an angle beyond +-2 pi
("degrees?") and a robot radius above `MAX_ROBOT_RADIUS_M` ("millimetres?"); every other number
is range-checked against `SCENE_BOUNDS` (the unit in the message).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from shapely.geometry import LinearRing
from shapely.geometry import Polygon as ShapelyPolygon

from plans.fields import Bounds, DataFileError, FieldReader, key_path, load_yaml

SCENE_FORMAT = "micad-scene/1"
#: Vertices closer than this (metres) count as repeated.
VERTEX_TOLERANCE_M = 1e-9
#: A corner whose turning angle has a sine below this counts as collinear.
COLLINEAR_SINE = 1e-9
#: Height (m) of an obstacle that does not give `height_m`.
DEFAULT_OBSTACLE_HEIGHT_M = 0.75
#: Height (m) of the object when it does not give `height_m`.
DEFAULT_OBJECT_HEIGHT_M = 0.3
#: Largest plausible robot radius (m): a Scout's is about 0.2; 200 would be millimetres.
MAX_ROBOT_RADIUS_M = 1.0
#: Largest angle (rad) a pose may give: beyond one turn it is almost surely in degrees.
MAX_ANGLE_RAD = 2.0 * math.pi
#: The physical range of the numbers of a scene (a lab floor; poses lie inside the workspace).
SCENE_BOUNDS: dict[str, Bounds] = {
    "robot_radius": Bounds(0.05, MAX_ROBOT_RADIUS_M, "m", "a Scout's is about 0.2"),
    "coordinate": Bounds(-100.0, 100.0, "m", "within 100 m of the origin"),
    "height_m": Bounds(0.001, 10.0, "m"),
    "clearance": Bounds(0.0, 10.0, "m"),
}


class SceneError(DataFileError):
    """A scene file that cannot be used; the message names file, key path and expectation."""


@dataclass(frozen=True)
class Polygon:
    """A named simple polygon, vertices counter-clockwise, metres."""

    name: str
    vertices: tuple[tuple[float, float], ...]
    height_m: float | None = None  # as written in the file; see Scene.object_height_m

    def array(self) -> np.ndarray:
        """Vertices as an (n, 2) float array."""
        return np.asarray(self.vertices, dtype=float)

    def shape(self) -> ShapelyPolygon:
        return ShapelyPolygon(self.vertices)


@dataclass(frozen=True)
class Scene:
    """A validated scene. `start`/`goal` are object configurations (x_m, y_m, theta_rad)."""

    name: str
    robot_radius_m: float
    object: Polygon
    workspace: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax (m)
    obstacles: tuple[Polygon, ...]
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    robots_start: tuple[tuple[float, float], ...] | None = None
    clearance_m: float | None = None  # epsilon of the modified object, when the scene fixes it
    source: str = field(default="<scene>", compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The scene in `micad-scene/1` form (what a plan file embeds)."""
        out: dict[str, Any] = {
            "format": SCENE_FORMAT,
            "name": self.name,
            "robot_radius": self.robot_radius_m,
            "object": polygon_dict(self.object),
            "workspace": list(self.workspace),
            "obstacles": [polygon_dict(o) for o in self.obstacles],
            "start": list(self.start),
            "goal": list(self.goal),
        }
        if self.robots_start is not None:
            out["robots_start"] = [list(p) for p in self.robots_start]
        if self.clearance_m is not None:
            out["clearance"] = self.clearance_m
        return out

    @property
    def object_height_m(self) -> float:
        """The object's height above the floor (m)."""
        h = self.object.height_m
        return DEFAULT_OBJECT_HEIGHT_M if h is None else h

    def obstacle_heights_m(self) -> tuple[float, ...]:
        """Each obstacle's height above the floor (m), in obstacle order."""
        return tuple(
            DEFAULT_OBSTACLE_HEIGHT_M if o.height_m is None else o.height_m for o in self.obstacles
        )


def polygon_dict(p: Polygon) -> dict[str, Any]:
    out: dict[str, Any] = {"name": p.name, "vertices": [list(v) for v in p.vertices]}
    if (
        p.height_m is not None
    ):  # only when given, so plans of scenes without heights keep their hash
        out["height_m"] = p.height_m
    return out


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file; raises `SceneError`."""
    data = load_yaml(path, SceneError, "scene")
    return scene_from_dict(data, str(path))


def scene_from_dict(
    data: Any, source: str, prefix: str = "", error: type[DataFileError] = SceneError
) -> Scene:
    """Validate a scene mapping: a whole file, or the `scene` part of a plan file, in which case
    `prefix` is its key path and `error` the plan's error type."""
    return read_scene(FieldReader(source, error), data, prefix)


def read_scene(r: FieldReader, data: Any, prefix: str) -> Scene:
    if data is None:
        r.fail(prefix, f"empty; expected a {SCENE_FORMAT} mapping")
    r.expect_format(data, SCENE_FORMAT, prefix)
    d = r.mapping(
        data,
        prefix,
        required=[
            "format",
            "name",
            "robot_radius",
            "object",
            "workspace",
            "obstacles",
            "start",
            "goal",
        ],
        optional=["robots_start", "clearance"],
    )
    fmt = d["format"]
    if fmt != SCENE_FORMAT:
        r.fail(key_path(prefix, "format"), f"expected {SCENE_FORMAT!r}, got {fmt!r}")
    name = r.string(d["name"], key_path(prefix, "name"))
    radius = r.number(d["robot_radius"], key_path(prefix, "robot_radius"), positive=True)
    if radius > MAX_ROBOT_RADIUS_M:
        r.fail(
            key_path(prefix, "robot_radius"),
            f"expected a radius in metres of at most {MAX_ROBOT_RADIUS_M:g} (a Scout's is about "
            f"0.2), got {radius:g}; millimetres?",
        )
    r.number(radius, key_path(prefix, "robot_radius"), bounds=SCENE_BOUNDS["robot_radius"])

    obj_path = key_path(prefix, "object")
    obj = read_polygon(r, d["object"], obj_path)
    if not is_convex(obj.array()):
        r.fail(
            key_path(obj_path, "vertices"),
            "expected a convex polygon (non-convex objects are not supported yet)",
        )

    ws_path = key_path(prefix, "workspace")
    ws = r.vector(d["workspace"], ws_path, 4, SCENE_BOUNDS["coordinate"])
    if not (ws[0] < ws[2] and ws[1] < ws[3]):
        r.fail(
            ws_path,
            f"expected [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax, got {list(ws)}",
        )

    obstacles = _read_obstacles(r, d["obstacles"], key_path(prefix, "obstacles"))

    start = _read_pose(r, d["start"], key_path(prefix, "start"), ws)
    goal = _read_pose(r, d["goal"], key_path(prefix, "goal"), ws)

    robots_start = _read_robots_start(
        r, d.get("robots_start"), key_path(prefix, "robots_start"), ws
    )

    clearance = None
    if d.get("clearance") is not None:
        clearance = r.number(
            d["clearance"],
            key_path(prefix, "clearance"),
            non_negative=True,
            bounds=SCENE_BOUNDS["clearance"],
        )

    return Scene(
        name=name,
        robot_radius_m=radius,
        object=obj,
        workspace=ws,
        obstacles=obstacles,
        start=start,
        goal=goal,
        robots_start=robots_start,
        clearance_m=clearance,
        source=r.source,
    )


def _read_obstacles(r: FieldReader, value: Any, obs_path: str) -> tuple[Polygon, ...]:
    """The obstacle polygons (none for a null list), each name used once."""
    obstacles = tuple(
        read_polygon(r, o, key_path(obs_path, i))
        for i, o in enumerate(r.sequence([] if value is None else value, obs_path))
    )
    names = [o.name for o in obstacles]
    for i, n in enumerate(names):
        if n in names[:i]:
            r.fail(key_path(key_path(obs_path, i), "name"), f"obstacle name {n!r} is used twice")
    return obstacles


def _read_robots_start(
    r: FieldReader, value: Any, rs_path: str, ws: tuple[float, ...]
) -> tuple[tuple[float, ...], ...] | None:
    """Three robot start positions inside the workspace, or None when the scene gives none."""
    if value is None:
        return None
    items = r.sequence(value, rs_path, length=3)
    robots_start = tuple(r.vector(p, key_path(rs_path, i), 2) for i, p in enumerate(items))
    for i, p in enumerate(robots_start):
        if not _inside(ws, p):
            r.fail(
                key_path(rs_path, i), f"robot start {list(p)} is outside the workspace {list(ws)}"
            )
    return robots_start


def _inside(ws: tuple[float, ...], p: tuple[float, ...]) -> bool:
    return ws[0] <= p[0] <= ws[2] and ws[1] <= p[1] <= ws[3]


def _read_pose(
    r: FieldReader, value: Any, path: str, ws: tuple[float, ...]
) -> tuple[float, float, float]:
    pose = r.vector(value, path, 3)
    if abs(pose[2]) > MAX_ANGLE_RAD:
        r.fail(
            key_path(path, 2),
            f"expected theta in radians within +-2 pi ({MAX_ANGLE_RAD:.4f}), got {pose[2]:g}; "
            f"degrees? ({pose[2]:g} deg = {math.radians(pose[2]):.4f} rad)",
        )
    if not _inside(ws, pose):
        r.fail(
            path,
            f"expected [x, y, theta] with (x, y) inside the workspace {list(ws)}, got {list(pose)}",
        )
    return pose  # type: ignore[return-value]


def read_polygon(r: FieldReader, value: Any, path: str) -> Polygon:
    """A polygon mapping {name, vertices, height_m?}: simple, >= 3 distinct non-collinear
    vertices, made CCW; `height_m` > 0 when given."""
    d = r.mapping(value, path, required=["name", "vertices"], optional=["height_m"])
    name = r.string(d["name"], key_path(path, "name"))
    vpath = key_path(path, "vertices")
    items = r.sequence(d["vertices"], vpath, min_length=3)
    pts = [
        r.vector(v, key_path(vpath, i), 2, SCENE_BOUNDS["coordinate"]) for i, v in enumerate(items)
    ]
    a = np.asarray(pts, dtype=float)
    n = len(a)
    for i in range(n):
        for j in range(i):
            if np.hypot(*(a[i] - a[j])) <= VERTEX_TOLERANCE_M:
                r.fail(key_path(vpath, i), f"repeats vertex {j}; expected distinct vertices")
    for i in range(n):
        prev, nxt = a[i - 1], a[(i + 1) % n]
        cross = (a[i][0] - prev[0]) * (nxt[1] - a[i][1]) - (a[i][1] - prev[1]) * (nxt[0] - a[i][0])
        scale = np.hypot(*(a[i] - prev)) * np.hypot(*(nxt - a[i]))
        if abs(cross) <= COLLINEAR_SINE * scale:
            r.fail(
                key_path(vpath, i),
                "is collinear with its neighbours; expected a proper corner (drop the vertex)",
            )
    if not LinearRing(a).is_simple:
        r.fail(vpath, "the polygon intersects itself; expected a simple polygon")
    if signed_area(a) < 0:
        a = a[::-1]
    height = None
    if d.get("height_m") is not None:
        height = r.number(
            d["height_m"],
            key_path(path, "height_m"),
            positive=True,
            bounds=SCENE_BOUNDS["height_m"],
        )
    return Polygon(name=name, vertices=tuple((float(x), float(y)) for x, y in a), height_m=height)


def signed_area(v: np.ndarray) -> float:
    """Shoelace area (m^2), positive for counter-clockwise vertices."""
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def is_convex(v: np.ndarray) -> bool:
    """True when the CCW polygon `v` turns left at every vertex."""
    d1 = v - np.roll(v, 1, axis=0)
    d2 = np.roll(v, -1, axis=0) - v
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    return bool(np.all(cross > 0))
