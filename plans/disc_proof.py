"""The judge's proof that a plan's declared discs are capture discs (Sec. II: robot i anywhere
in its disc, the three independently, and the object is caged), by the brute-force capture test
of plans/cage.py alone: nothing here comes from the MICaD construction (plans/micad.py).

The runtime trusts the plan's `micads.centers` and `micads.radius_m` (a robot whose uncertainty
disc fits inside its disc keeps the cage), so the judge proves them instead of believing them.

Why one judge call proves a whole continuum of robot positions: at orientation theta, robot i at
q_i forbids the object positions q_i - R(theta) G (G the object grown by rho). Whatever point
q_i of the disc D_i = disc(u_i, r) the robot is at, it forbids at least the intersection of
those sets over D_i, which is {x : D_i within x + R(theta) G} = u_i - R(theta) (G eroded by r),
and for a convex object G eroded by r is the object grown by rho - r. So the free space of any
robot configuration in the discs lies inside the free space of three point robots at the
centres u_i with the object grown by rho - r; when the judge finds the object caged in the
latter, its free region there is bounded, and so is its (smaller) free region for every
configuration in the discs. The judge errs only towards "escape", so the proof is sound; it is
a sufficient test, and a disc it cannot prove is refused.

A disc must also keep its robot off the object at the plan's pose (a robot of radius rho
anywhere in the disc at most touches the object): r <= distance(u_i, object) - rho.

The largest radius the geometry allows for the declared centres is found by bisection on these
two tests (the cage test is monotone: a smaller disc forbids more).
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import Polygon

from plans.cage import DEFAULT_STEP_RAD, judge_capture

#: A declared radius may exceed what the tests prove by this much (m): rounding of the file.
DISC_TOLERANCE_M = 1e-7
#: The bisection for the allowed radius stops when its bracket is this narrow (m).
ALLOWED_RESOLUTION_M = 1e-5
#: The judge's finest and widest orientation steps (rad) for the proof (adaptive slices).
PROOF_STEP_RAD = DEFAULT_STEP_RAD
PROOF_COARSE_STEP_RAD = 16 * DEFAULT_STEP_RAD


def clear_radius_m(object_vertices, robot_radius_m: float, centers) -> float:
    """The largest r whose discs around `centers` (object frame) keep a robot of radius rho off
    the object: min_i distance(u_i, object) - rho; negative when a centre is that close (or
    inside)."""
    body = Polygon(np.asarray(object_vertices, dtype=float))
    pts = shapely.points(np.asarray(centers, dtype=float))
    d = shapely.distance(body, pts)
    d = np.where(shapely.contains(body, pts), -np.inf, d)
    return float(np.min(d)) - float(robot_radius_m)


def discs_cage(object_vertices, robot_radius_m: float, centers, radius_m: float) -> bool:
    """True when the judge proves that robots anywhere in the discs of `radius_m` around
    `centers` (object frame) cage the object at the origin pose (see the module docstring):
    point robots at the centres cage the object grown by rho - r."""
    v = np.asarray(object_vertices, dtype=float)
    grown = float(robot_radius_m) - float(radius_m)
    if grown < 0 and Polygon(v).buffer(grown).is_empty:
        return False  # the discs are larger than the object itself: nothing is forbidden
    verdict = judge_capture(
        v,
        grown,
        np.asarray(centers, dtype=float),
        (0.0, 0.0, 0.0),
        step_rad=PROOF_STEP_RAD,
        coarse_step_rad=PROOF_COARSE_STEP_RAD,
    )
    return verdict.caged


def allowed_radius_m(object_vertices, robot_radius_m: float, centers, upper_m: float) -> float:
    """The largest radius up to `upper_m` (within ALLOWED_RESOLUTION_M) that both tests prove
    for discs around `centers`; 0 when none does."""
    hi = min(float(upper_m), clear_radius_m(object_vertices, robot_radius_m, centers))
    if hi <= 0 or not discs_cage(object_vertices, robot_radius_m, centers, 0.0):
        return 0.0
    if discs_cage(object_vertices, robot_radius_m, centers, hi):
        return hi
    lo = 0.0
    while hi - lo > ALLOWED_RESOLUTION_M:
        mid = 0.5 * (lo + hi)
        lo, hi = (
            (mid, hi) if discs_cage(object_vertices, robot_radius_m, centers, mid) else (lo, mid)
        )
    return lo


def declared_discs_problem(object_vertices, robot_radius_m: float, centers, radius_m: float):
    """Why discs of `radius_m` around `centers` (object frame) are not proven capture discs
    for the object and robot radius, naming the plan field and the radius the geometry allows;
    None when they are proven."""
    r = float(radius_m)
    room = clear_radius_m(object_vertices, robot_radius_m, centers)
    if r <= room + DISC_TOLERANCE_M and discs_cage(object_vertices, robot_radius_m, centers, r):
        return None
    allowed = allowed_radius_m(object_vertices, robot_radius_m, centers, r)
    if allowed <= 0:
        return (
            f"micads.centers: no disc around these centres is a capture disc for this object "
            f"and robot radius {robot_radius_m:g} m (a robot there touches the object or the "
            "object escapes from robots at the centres)"
        )
    shown = math.floor(allowed * 1e6) / 1e6  # never print more than was proven
    why = (
        "a robot in a disc that large overlaps the object"
        if r > room + DISC_TOLERANCE_M
        else "the brute-force judge cannot prove robots anywhere in such discs cage the object"
    )
    return (
        f"micads.radius_m: {r:.6g} m is not a capture disc radius for this object and robot "
        f"radius {robot_radius_m:g} m ({why}): the geometry allows at most {shown:.6f} m for "
        "discs around micads.centers"
    )
