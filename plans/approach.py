"""The approach: each robot from its start position to its grasp point g_i(0) at p(0).

Robots move one at a time (the others wait where they are), so they cannot meet; each robot's
centre keeps out of the obstacles, the workspace walls and the other robots (all grown by the
robot radius, plus `clearance_m`) and out of the object at p(0) grown by the robot radius, up to
its MICaD centre u_i(0); the last segment u_i(0) -> g_i(0) is the straight move into contact.
A straight line is used when it is free, else an OMPL RRT-Connect path in the plane, simplified.
"""

from __future__ import annotations

import itertools

import numpy as np
from shapely.geometry import LineString, Point, Polygon, box
from shapely.ops import unary_union
from shapely.prepared import prep

from plans.geometry import to_world
from plans.path import PlanningError
from plans.scene import Scene
from plans.seeded_ompl import run_seeded


def approach_paths(
    scene: Scene,
    starts: np.ndarray,
    centers: np.ndarray,
    grasps: np.ndarray,
    *,
    seed: int = 0,
    clearance_m: float = 0.02,
    time_limit_s: float = 2.0,
) -> list[tuple[int, list]]:
    """(robot index, waypoints from its start to its grasp) per robot, in the order they move."""
    rho = scene.robot_radius_m
    pose0 = scene.start
    obj = Polygon(to_world(pose0, scene.object.array())).buffer(rho + 1e-3)
    walls = box(*scene.workspace).buffer(-(rho + clearance_m))
    static = unary_union(
        [Polygon(o.vertices).buffer(rho + clearance_m) for o in scene.obstacles] + [obj]
    )
    errors = []
    for order in itertools.permutations(range(3)):
        where = [np.asarray(p, dtype=float) for p in starts]
        result = []
        try:
            for i in order:
                others = [Point(where[j]).buffer(2 * rho + clearance_m) for j in range(3) if j != i]
                blocked = unary_union([static, *others])
                way = _plane_path(
                    where[i], centers[i], blocked, walls, seed=seed + i, time_limit_s=time_limit_s
                )
                way.append(np.asarray(grasps[i], dtype=float))
                result.append((i, way))
                where[i] = grasps[i]
            return result
        except PlanningError as exc:
            errors.append(str(exc))
    raise PlanningError(f"no approach for the robots from robots_start: {errors[0]}")


def _plane_path(
    a: np.ndarray, b: np.ndarray, blocked, walls, *, seed: int, time_limit_s: float
) -> list:
    free_blocked = prep(blocked)
    inside = prep(walls)

    def valid_segment(p, q) -> bool:
        seg = LineString([p, q]) if np.any(p != q) else Point(p)
        return inside.covers(seg) and not free_blocked.intersects(seg)

    if not valid_segment(a, a):
        raise PlanningError(
            f"robot start ({a[0]:.3f}, {a[1]:.3f}) is inside an obstacle, the object or a wall"
        )
    if not valid_segment(b, b):
        raise PlanningError(
            f"the disc centre ({b[0]:.3f}, {b[1]:.3f}) at the start pose is blocked"
        )
    if valid_segment(a, b):
        return [a, b]
    return _ompl_plane(a, b, valid_segment, walls.bounds, seed=seed, time_limit_s=time_limit_s)


def _ompl_plane(a, b, valid_segment, bounds, *, seed: int, time_limit_s: float) -> list:
    # In a child seeded before OMPL draws any random number (plans.seeded_ompl).
    return run_seeded(
        lambda: _rrt_connect_plane(a, b, valid_segment, bounds, time_limit_s=time_limit_s), seed
    )


def _rrt_connect_plane(a, b, valid_segment, bounds, *, time_limit_s: float) -> list:
    from ompl import base as ob  # local: no OMPL objects outlive the call
    from ompl import geometric as og

    space = ob.RealVectorStateSpace(2)
    lim = ob.RealVectorBounds(2)
    for axis, (low, high) in enumerate(((bounds[0], bounds[2]), (bounds[1], bounds[3]))):
        lim.setLow(axis, low)
        lim.setHigh(axis, high)
    space.setBounds(lim)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(
        lambda s: valid_segment(np.array([s[0], s[1]]), np.array([s[0], s[1]]))
    )
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(0.005)
    start, goal = space.allocState(), space.allocState()
    start[0], start[1] = float(a[0]), float(a[1])
    goal[0], goal[1] = float(b[0]), float(b[1])
    ss.setStartAndGoalStates(start, goal)
    ss.setPlanner(og.RRTConnect(si))
    solved = ss.solve(time_limit_s)
    if not solved or not ss.haveExactSolutionPath():
        raise PlanningError(
            f"no collision-free approach from ({a[0]:.3f}, {a[1]:.3f}) within {time_limit_s} s"
        )
    ss.simplifySolution()
    path = ss.getSolutionPath()
    pts = [
        np.array([path.getState(k)[0], path.getState(k)[1]]) for k in range(path.getStateCount())
    ]
    # re-check every segment exactly (OMPL checks at a resolution)
    for p, q in zip(pts, pts[1:]):
        if not valid_segment(p, q):
            raise PlanningError(
                "the approach path found by OMPL touches an obstacle between its states"
            )
    return pts
