"""A collision-free path of the modified object in SE(2) (Sec. IV; the paper used Move2D, we use OMPL).

The path is a function p: [0, 1] -> (x_m, y_m, theta_rad), piecewise linear in (x, y, theta)
between waypoints, theta unwrapped, parameterised by arc length in the metric

    d(a, b) = sqrt(dx^2 + dy^2 + (R * dtheta)^2)

where R = `rotation_radius_m(scene)` is the circumradius of the object polygon about its
reference point (the largest |vertex| in the object frame), so turning by dtheta counts as far
as the object's outermost vertex travels. R is derived from the scene alone, so anyone holding
a plan file (which embeds the scene) can rebuild p(t) from its waypoints. Two lengths are
reported: `length_m`, the distance the reference point travels (what the paper's efficiency
figure uses), and `metric_length_m`, the length in the metric above.

Collision checking is certified, not sampled: a pose is valid when the modified object lies in
the workspace and at least `check_margin_m` from every obstacle and wall. Along a straight
segment in (x, y, theta) no point of the modified object moves farther than
|d(x, y)| + R_mod |dtheta| (R_mod: the modified object's circumradius), so from a pose with
clearance D the next D - margin/2 of displacement is free; the motion check walks the segment
in such steps (conservative advancement) and every pose between checked ones keeps a clearance
of at least margin/2. The final path is checked again independently at a fixed resolution.

OMPL plans in R^3 over (x, y, R*theta), where its Euclidean distance is exactly the metric
above, towards the goal orientation nearest the start's (theta_goal + 2 pi k, |dtheta| <= pi),
with theta allowed pi beyond either end (so every orientation is reachable everywhere). All OMPL
objects live in a forked child seeded before OMPL creates any random generator
(plans.seeded_ompl), so the same seed gives the same path in any process, after anything.
"""

from __future__ import annotations

import bisect
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
import shapely
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.ops import unary_union

from plans.scene import Scene
from plans.seeded_ompl import run_seeded

#: Default clearance (m) every checked pose of the modified object keeps from obstacles and walls.
DEFAULT_CHECK_MARGIN_M = 0.01
#: Above this many obstacles, candidates for the clearance come from an STRtree.
INDEX_ABOVE = 32
#: Clearances above this (m) are not computed exactly (see clearance_capped_m).
CLEARANCE_CAP_M = 1.0
#: check_path measures the poses its cheap bound does not settle in two threads from this many
#: on (lab: 726 poses, ~36 -> ~20 ms on an idle second core; corridor's 456 cost more so).
SPLIT_ABOVE = 512
#: Poses whose capped clearance a FreeSpaceChecker keeps (then it starts afresh).
CAPPED_KEPT = 1 << 16
#: How far (m) an obstacle's box may be beyond the clearance found so far and still get its
#: distance computed: the box test is exact, GEOS's distance rounds by ~1e-15 m.
_BOX_SLACK_M = 1e-9
#: The planner may turn the object this far (rad) beyond the start and goal orientations.
THETA_SLACK_RAD = math.pi


class PlanningError(RuntimeError):
    """No collision-free path for the modified object (or its start/goal collides)."""


def rotation_radius_m(scene: Scene) -> float:
    """R of the path metric: the object's circumradius about its reference point (m)."""
    return float(np.max(np.hypot(*scene.object.array().T)))


class _Segments(NamedTuple):
    """What `ObjectPath.pose` interpolates with, per segment (each the subtraction it would
    otherwise make per call): its start parameter, its span in t, its waypoint difference;
    whether every span is > 0; and for one t in plain floats the parameters (bisected), each
    segment's start waypoint and its difference (lists)."""

    starts: np.ndarray
    spans: np.ndarray
    deltas: np.ndarray
    all_positive: bool
    params: list
    start_poses: list
    delta_poses: list


@dataclass(frozen=True, eq=False)
class ObjectPath:
    """p(t) for t in [0, 1]: linear in (x, y, theta) between waypoints, t proportional to the
    metric arc length (see the module docstring). Arrays are read-only."""

    waypoints: np.ndarray  # (n, 3): x_m, y_m, theta_rad (unwrapped), n >= 2
    params: np.ndarray  # (n,): t of each waypoint, 0 ... 1, non-decreasing
    rotation_radius_m: float  # R of the metric
    length_m: float  # distance travelled by the reference point
    metric_length_m: float  # length in the metric sqrt(dx^2 + dy^2 + (R dtheta)^2)

    @classmethod
    def from_waypoints(
        cls, waypoints: Sequence[Sequence[float]] | np.ndarray, rotation_radius_m: float
    ) -> ObjectPath:
        """Build p(t) from (x, y, theta) waypoints; consecutive repeats are dropped."""
        w = np.array(waypoints, dtype=float).reshape(-1, 3)
        if len(w) == 0 or not np.all(np.isfinite(w)):
            raise ValueError("an object path needs at least one finite (x, y, theta) waypoint")
        if not (math.isfinite(rotation_radius_m) and rotation_radius_m > 0):
            raise ValueError(f"rotation_radius_m must be > 0, got {rotation_radius_m}")
        keep = np.concatenate([[True], np.any(np.diff(w, axis=0) != 0, axis=1)])
        w = w[keep]
        if len(w) == 1:
            w = np.vstack([w, w])  # start == goal: a constant path
        d = np.diff(w, axis=0)
        trans = np.hypot(d[:, 0], d[:, 1])
        seg = np.sqrt(trans**2 + (rotation_radius_m * d[:, 2]) ** 2)
        total = float(seg.sum())
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        params = cum / total if total > 0 else np.linspace(0.0, 1.0, len(w))
        params[-1] = 1.0
        w.setflags(write=False)
        params.setflags(write=False)
        return cls(
            waypoints=w,
            params=params,
            rotation_radius_m=float(rotation_radius_m),
            length_m=float(trans.sum()),
            metric_length_m=total,
        )

    @property
    def start(self) -> np.ndarray:
        return self.waypoints[0]

    @property
    def end(self) -> np.ndarray:
        return self.waypoints[-1]

    @cached_property
    def _segments(self) -> _Segments:
        """`_Segments` of this path, made at its first `pose`."""
        p, w = self.params, self.waypoints
        span, deltas = p[1:] - p[:-1], w[1:] - w[:-1]
        return _Segments(
            p[:-1],
            span,
            deltas,
            bool(np.all(span > 0)),
            p.tolist(),
            w[:-1].tolist(),
            deltas.tolist(),
        )

    def pose_floats(self, t: float) -> tuple[float, float, float]:
        """p(t) of one t (clamped to [0, 1], not checked) in plain floats: the arithmetic of
        `pose`, without numpy's cost per call (Algorithm 1 asks thousands of times)."""
        segments = self._segments
        params = segments.params
        tc = min(max(float(t), 0.0), 1.0)
        i = min(max(bisect.bisect_right(params, tc) - 1, 0), len(params) - 2)
        span = params[i + 1] - params[i]
        f = (tc - params[i]) / span if span > 0 else 0.0
        (ax, ay, at), (dx, dy, dt) = segments.start_poses[i], segments.delta_poses[i]
        return ax + f * dx, ay + f * dy, at + f * dt

    def pose(self, t: float | np.ndarray) -> np.ndarray:
        """p(t): shape (3,) for a scalar t, (m, 3) for an array of m values, all in [0, 1]."""
        if isinstance(
            t, (float, int)
        ):  # scalar fast path: Algorithm 1 calls this thousands of times
            if not -1e-12 <= t <= 1.0 + 1e-12:
                raise ValueError(f"path parameter t must lie in [0, 1], got {t}")
            return np.array(self.pose_floats(t))
        ts = np.asarray(t, dtype=float)
        if not ((ts >= -1e-12) & (ts <= 1.0 + 1e-12)).all():
            raise ValueError(f"path parameter t must lie in [0, 1], got {t}")
        # np.clip's arithmetic (maximum, then minimum) without its wrapper's cost
        flat = np.minimum(np.maximum(ts.reshape(-1), 0.0), 1.0)
        # Index of the segment holding t ("right" keeps a repeated parameter on its later segment).
        i = np.searchsorted(self.params, flat, side="right") - 1
        i = np.minimum(np.maximum(i, 0), len(self.params) - 2)
        segments = self._segments
        t0, span = segments.starts[i], segments.spans[i]
        if segments.all_positive:
            f = (flat - t0) / span
        else:
            f = np.divide(flat - t0, span, out=np.zeros_like(flat), where=span > 0)
        out = self.waypoints[i] + f[:, None] * segments.deltas[i]
        return out[0] if ts.ndim == 0 else out.reshape(ts.shape + (3,))


def place(coords: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Object-frame points (k, 2) at poses (m, 3) -> world points (m, k, 2)."""
    return np.stack(place_xy(coords, poses), axis=-1)


def place_xy(coords: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`place`'s world x and y, each (m, k), not stacked."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    x = coords[None, :, 0] * c - coords[None, :, 1] * s + poses[:, 0, None]
    y = coords[None, :, 0] * s + coords[None, :, 1] * c + poses[:, 1, None]
    return x, y


class FreeSpaceChecker:
    """Clearance of the modified object (object frame) at world poses, against one scene.

    Holds the prepared obstacles, their bounding boxes and the ring of the modified object.
    """

    def __init__(
        self, scene: Scene, modified: ShapelyPolygon, margin_m: float = DEFAULT_CHECK_MARGIN_M
    ):
        if not (math.isfinite(margin_m) and margin_m > 0):
            raise ValueError(f"check margin must be > 0 (m), got {margin_m}")
        if modified.is_empty or modified.geom_type != "Polygon":
            raise ValueError(f"the modified object must be one polygon, got {modified.geom_type}")
        self.scene = scene
        self.margin_m = float(margin_m)
        self.ring = np.asarray(modified.exterior.coords, dtype=float)[:-1]
        self.ring_c = self.ring[:, 0] + 1j * self.ring[:, 1]
        self.reach_m = float(np.max(np.abs(self.ring_c)))  # R_mod
        self.obstacles = [o.shape() for o in scene.obstacles]
        for o in self.obstacles:
            shapely.prepare(o)
        self.boxes = [tuple(map(float, o.bounds)) for o in self.obstacles]
        self.union = unary_union(self.obstacles) if self.obstacles else None
        if self.union is not None:
            shapely.prepare(self.union)
        # With many obstacles a spatial index picks the candidates; with a few a loop is faster.
        self.tree = shapely.STRtree(self.obstacles) if len(self.obstacles) > INDEX_ABOVE else None
        # clearance_capped_m by pose: OMPL asks again for tree states (a state's validity, then
        # every motion walked from it), and the answer for the same floats is the same
        self._capped: dict[tuple[float, float, float], float] = {}
        # see _clearance_capped_m: a polygon array whose coordinates are replaced per pose
        self._scratch = np.array(shapely.polygons(self.ring), dtype=object)
        self._closed_ring = np.append(self.ring_c, self.ring_c[:1])

    def placed(self, pose: Sequence[float]) -> ShapelyPolygon:
        """The modified object at one pose, as a shapely polygon (world frame)."""
        return shapely.polygons(place(self.ring, np.asarray(pose, dtype=float))[0])

    def clearance_m(self, poses: np.ndarray, union=None) -> np.ndarray:
        """Exact distance (m) from the modified object at each pose (m, 3) to the nearest obstacle or
        wall; 0 when it touches or overlaps an obstacle, negative when it leaves the workspace.
        `union`: the obstacles' union to measure against (default the checker's; a prepared
        geometry is one thread's at a time)."""
        pts = place(self.ring, poses)
        xmin, ymin, xmax, ymax = self.scene.workspace
        wall = np.minimum.reduce(
            [pts[..., 0] - xmin, xmax - pts[..., 0], pts[..., 1] - ymin, ymax - pts[..., 1]]
        ).min(axis=1)
        if self.union is None:
            return wall
        union = self.union if union is None else union
        return np.minimum(wall, shapely.distance(union, shapely.polygons(pts)))

    def clearance_capped_m(self, pose: Sequence[float]) -> float:
        """min(clearance, CLEARANCE_CAP_M) at one pose, fast: only obstacles whose bounding box
        comes within reach + cap of the reference point can be nearer than the cap."""
        key = (float(pose[0]), float(pose[1]), float(pose[2]))
        hit = self._capped.get(key)
        if hit is None:
            if len(self._capped) >= CAPPED_KEPT:
                self._capped.clear()
            hit = self._capped[key] = self._clearance_capped_m(*key)
        return hit

    def _clearance_capped_m(self, x: float, y: float, theta: float) -> float:
        # the ring closed by its first vertex, placed: what the polygon below is given
        z = self._closed_ring * complex(math.cos(theta), math.sin(theta)) + complex(x, y)
        re, im = z.real, z.imag  # four plain reductions cost less than two along an axis
        lx, hx, ly, hy = float(re.min()), float(re.max()), float(im.min()), float(im.max())
        xmin, ymin, xmax, ymax = self.scene.workspace
        best = float(min(CLEARANCE_CAP_M, lx - xmin, xmax - hx, ly - ymin, ymax - hy))
        if best <= 0.0:
            return best
        shape = None
        limit = self.reach_m + best
        candidates = (
            range(len(self.boxes))
            if self.tree is None
            else self.tree.query(shapely.box(x - limit, y - limit, x + limit, y + limit))
        )
        for i in candidates:  # a plain loop beats numpy on a few boxes
            bx0, by0, bx1, by1 = self.boxes[i]
            dx = max(bx0 - x, x - bx1, 0.0)
            dy = max(by0 - y, y - by1, 0.0)
            if dx * dx + dy * dy >= limit * limit:
                continue
            # the object is no nearer the obstacle than its box is to the obstacle's box: an
            # obstacle whose box is farther than best cannot lower it (_BOX_SLACK_M covers
            # GEOS's rounding), so its distance is not computed
            gx = max(bx0 - hx, lx - bx1, 0.0)
            gy = max(by0 - hy, ly - by1, 0.0)
            if gx * gx + gy * gy > (best + _BOX_SLACK_M) ** 2:
                continue
            if shape is None:
                # the checker's scratch polygon given these vertices: cheaper than a new one
                # (shapely.set_coordinates checks and copies first; these are float64 already)
                shapely.lib.set_coordinates(self._scratch, z.view(np.float64).reshape(-1, 2))
                shape = self._scratch.item()
            best = min(best, float(shapely.lib.distance(self.obstacles[i], shape)))
            limit = self.reach_m + best
        return best

    def is_valid(self, pose: Sequence[float]) -> bool:
        return bool(
            self.clearance_capped_m(pose) >= self.margin_m
        )  # a Python bool: OMPL rejects numpy's

    def sweep_bound_m(self, a: np.ndarray, b: np.ndarray) -> float:
        """Upper bound on how far any point of the modified object moves from pose a to pose b."""
        return float(math.hypot(b[0] - a[0], b[1] - a[1]) + self.reach_m * abs(b[2] - a[2]))

    def motion_is_valid(self, a: Sequence[float], b: Sequence[float]) -> bool:
        """True when every pose on the straight segment a -> b keeps clearance >= margin/2
        (certified by conservative advancement; both ends must have clearance >= margin)."""
        # plain floats: the same operations as numpy's a + f * (b - a), without its per-call cost
        ax, ay, at = (float(v) for v in a)
        dx, dy, dt = (float(v) - w for v, w in zip(b, (ax, ay, at)))
        bound = self.sweep_bound_m(a, b)
        f = 0.0
        while True:
            d = self.clearance_capped_m((ax + f * dx, ay + f * dy, at + f * dt))
            if d < self.margin_m:
                return False
            if f >= 1.0 or bound == 0.0:
                return True
            f = min(1.0, f + (d - 0.5 * self.margin_m) / bound)

    def blockers(self, pose: Sequence[float]) -> str:
        """What the modified object at `pose` hits or comes within the margin of, in words."""
        q = np.asarray(pose, dtype=float)
        shape = self.placed(q)
        found = []
        xmin, ymin, xmax, ymax = self.scene.workspace
        if not shapely.box(xmin, ymin, xmax, ymax).contains(shape):
            found.append(f"sticks out of the workspace {list(self.scene.workspace)}")
        else:
            pts = place(self.ring, q)[0]
            wall = float(
                min(
                    (pts[:, 0] - xmin).min(),
                    (xmax - pts[:, 0]).min(),
                    (pts[:, 1] - ymin).min(),
                    (ymax - pts[:, 1]).min(),
                )
            )
            if wall < self.margin_m:
                found.append(f"is {wall:.4f} m from the workspace boundary")
        for i, obstacle in enumerate(self.obstacles):
            d = float(shapely.distance(obstacle, shape))
            name = self.scene.obstacles[i].name
            if d == 0.0:
                found.append(f"collides with obstacle {name!r}")
            elif d < self.margin_m:
                found.append(f"is {d:.4f} m from obstacle {name!r}")
        return "; ".join(found) + f" (the planner keeps {self.margin_m} m from obstacles and walls)"

    def _exact_clearance(self, q: np.ndarray, idx: np.ndarray, union=None) -> np.ndarray:
        """clearance_m of the poses q[idx], 4096 at a time (the arrays per pose are large)."""
        parts = [self.clearance_m(q[idx[k : k + 4096]], union) for k in range(0, len(idx), 4096)]
        return np.concatenate(parts) if parts else np.empty(0)

    def check_path(self, path: ObjectPath) -> tuple[bool, float]:
        """Independent check of a whole path at a fixed resolution: poses sampled so that no point
        of the modified object moves more than 0.8 margin between neighbours, each needing a
        clearance >= 0.45 margin, so every pose in between keeps clearance >= 0.05 margin > 0 (the
        object cannot slip through anything between samples; the planner guarantees margin/2
        everywhere). Returns (ok, t of the worst sample)."""
        step, need = 0.8 * self.margin_m, 0.45 * self.margin_m
        poses, ts = [], []
        w, p = path.waypoints, path.params
        for i in range(len(w) - 1):
            n = max(1, math.ceil(self.sweep_bound_m(w[i], w[i + 1]) / step))
            f = np.arange(n) / n
            poses.append(w[i] + f[:, None] * (w[i + 1] - w[i]))
            ts.append(p[i] + f * (p[i + 1] - p[i]))
        poses.append(w[-1:])
        ts.append(p[-1:])
        q, t = np.vstack(poses), np.concatenate(ts)
        # A cheap lower bound first (the reference point's clearance minus the reach); the exact
        # clearance only where the bound does not settle it.
        xmin, ymin, xmax, ymax = self.scene.workspace
        clear = np.minimum.reduce([q[:, 0] - xmin, xmax - q[:, 0], q[:, 1] - ymin, ymax - q[:, 1]])
        if self.union is not None:
            clear = np.minimum(clear, shapely.distance(self.union, shapely.points(q[:, :2])))
        clear = clear - self.reach_m
        todo = np.flatnonzero(clear < need)
        # GEOS lets go of the GIL: the second half of the poses is measured on another core
        # against an identical copy of the prepared union (each prepared geometry in one thread)
        split = self.union is not None and len(todo) >= SPLIT_ABOVE
        first, second = np.array_split(todo, 2) if split else (todo, todo[:0])
        if split:
            copy = shapely.from_wkb(shapely.to_wkb(self.union))
            shapely.prepare(copy)
            later = _Background(self._exact_clearance, q, second, copy)
        clear[first] = self._exact_clearance(q, first)
        if split:
            clear[second] = later.result()
        worst = int(np.argmin(clear))
        return bool(clear[worst] >= need), float(t[worst])


class _Background:
    """fn(*args) in a thread started at once; `result()` waits for it and returns its value or
    raises its exception."""

    def __init__(self, fn, *args):
        self._value = self._error = None
        self._thread = threading.Thread(target=self._run, args=(fn, args), daemon=True)
        self._thread.start()

    def _run(self, fn, args) -> None:
        try:
            self._value = fn(*args)
        except BaseException as exc:  # noqa: BLE001 - handed to the caller by result()
            self._error = exc

    def result(self):
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value


def plan_object_path(
    scene: Scene,
    modified: ShapelyPolygon,
    *,
    seed: int = 0,
    time_limit_s: float = 5.0,
    check_margin_m: float = DEFAULT_CHECK_MARGIN_M,
) -> ObjectPath:
    """A collision-free path of `modified` (object frame) from `scene.start` to `scene.goal`.

    The straight segment is used when it is free; otherwise OMPL's RRTConnect with a fixed
    `seed` (same inputs -> same path), then OMPL's path simplifier. p(0) is exactly
    `scene.start`; p(1) is `scene.goal` with theta shifted by the multiple of 2 pi that puts it
    within pi of the start's theta.
    Raises PlanningError when start or goal collides (naming what) or no path is found.
    """
    if not (math.isfinite(time_limit_s) and time_limit_s > 0):
        raise ValueError(f"time limit must be > 0 s, got {time_limit_s}")
    if not (isinstance(seed, int) and 0 <= seed < 2**32 - 1):
        raise ValueError(f"seed must be an integer in [0, 2^32 - 2], got {seed!r}")
    checker = FreeSpaceChecker(scene, modified, check_margin_m)
    big_r = rotation_radius_m(scene)
    start = np.asarray(scene.start, dtype=float)
    goal = np.asarray(scene.goal, dtype=float)
    for label, pose in (("start", start), ("goal", goal)):
        if not checker.is_valid(pose):
            raise PlanningError(
                f"{scene.source}: no path can exist: the modified object at the {label} "
                f"{[float(v) for v in pose]} {checker.blockers(pose)}"
            )
    # The goal orientation nearest the start's (|dtheta| <= pi); the planner may turn up to a
    # further THETA_SLACK_RAD beyond either end, which reaches every orientation everywhere.
    goal = goal + (0.0, 0.0, 2 * math.pi * round((start[2] - goal[2]) / (2 * math.pi)))
    lo = min(start[2], goal[2]) - THETA_SLACK_RAD
    hi = max(start[2], goal[2]) + THETA_SLACK_RAD
    if checker.motion_is_valid(start, goal):
        waypoints = np.vstack([start, goal])
    else:
        waypoints = _solve_with_ompl(
            scene, checker, start, goal, big_r, (lo, hi), seed, time_limit_s
        )
    path = ObjectPath.from_waypoints(waypoints, big_r)
    ok, worst_t = checker.check_path(path)
    if not ok:  # the certified motion checks make this unreachable; a failure here is a bug
        raise RuntimeError(
            f"planned object path fails the independent collision check at t={worst_t:.4f}"
        )
    return path


def _solve_with_ompl(
    scene: Scene,
    checker: FreeSpaceChecker,
    start: np.ndarray,
    goal_pose: np.ndarray,
    big_r: float,
    theta_range: tuple[float, float],
    seed: int,
    time_limit_s: float,
) -> np.ndarray:
    waypoints = run_seeded(
        lambda: _ompl_rrt_connect(
            scene, checker, start, goal_pose, big_r, theta_range, seed, time_limit_s
        ),
        seed,
    )
    # theta went through R * theta and back: put the exact end poses back.
    waypoints[0] = start
    waypoints[-1] = goal_pose
    return waypoints


def _ompl_rrt_connect(
    scene: Scene,
    checker: FreeSpaceChecker,
    start: np.ndarray,
    goal_pose: np.ndarray,
    big_r: float,
    theta_range: tuple[float, float],
    seed: int,
    time_limit_s: float,
) -> np.ndarray:
    """RRT-Connect + OMPL's simplifier; runs in the seeded child (plans.seeded_ompl)."""
    from ompl import base as ob
    from ompl import geometric as og

    def to_pose(s) -> tuple[float, float, float]:  # plain floats: the checker wants no more
        return (s[0], s[1], s[2] / big_r)

    class CertifiedMotionValidator(ob.MotionValidator):
        """OMPL's motion check replaced by the certified conservative-advancement walk."""

        def checkMotion(self, s1, s2, *last_valid):  # noqa: N802 - OMPL's name
            return bool(checker.motion_is_valid(to_pose(s1), to_pose(s2)))

    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    xmin, ymin, xmax, ymax = scene.workspace
    for i, (low, high) in enumerate(
        [(xmin, xmax), (ymin, ymax), (theta_range[0] * big_r, theta_range[1] * big_r)]
    ):
        bounds.setLow(i, low)
        bounds.setHigh(i, high)
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    si = setup.getSpaceInformation()
    setup.setStateValidityChecker(lambda s: checker.is_valid(to_pose(s)))
    validator = CertifiedMotionValidator(si)
    si.setMotionValidator(validator)

    def state(pose: np.ndarray):
        st = space.allocState()
        st[0], st[1], st[2] = float(pose[0]), float(pose[1]), float(pose[2] * big_r)
        return st

    setup.setStartAndGoalStates(state(start), state(goal_pose))
    setup.setPlanner(og.RRTConnect(si))
    setup.solve(float(time_limit_s))
    if not setup.haveExactSolutionPath():
        raise PlanningError(
            f"{scene.source}: no collision-free path for the modified object from {list(scene.start)} "
            f"to {list(scene.goal)} found within {time_limit_s} s (RRTConnect, seed {seed})"
        )
    setup.simplifySolution()  # shortcuts, B-spline smoothing, vertex reduction (one round)
    states = setup.getSolutionPath().getStates()
    waypoints = np.array([to_pose(s) for s in states])
    return waypoints
