"""The plan certificate, from the brute-force capture judge (plans/cage.py) only: it shares
no code with MaxDelta, Closest or CLEAR.

For every push (and the final grasp) step, from the robots' previous positions q to the targets
q', with p, p' the object configurations of the two steps:

1. each q_i lies in its disc Omega_i(p) and each q'_i in Omega_i(p) and Omega_i(p') shrunk by the
   margin (so a robot off by up to the margin is still inside its true discs);
2. at each of the 8 corner configurations (each robot at q_i or q'_i, Lemma 7) the judge finds the
   object caged (from the pose p, which every corner leaves free), and the envelope (the union of
   the object over the judge's ICS slices) is inside the workspace and clear of every obstacle;
3. each robot's disc of real radius swept along its segment is inside the workspace and clear of
   every obstacle.

The envelope of slice theta is R_theta ⊕ O_theta (R_theta: the reference-point region); it meets
an obstacle K iff R_theta meets K ⊕ (-O_theta), computed exactly for convex O as the union of K
and the hulls of its edges swept by -O_theta; it is then grown by the largest distance an object
point moves between two slices, so the test is conservative.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPoint, Polygon, box

from plans.cage import DEFAULT_STEP_RAD, judge_capture
from plans.geometry import to_world
from plans.plan import Plan

TOLERANCE_M = 1e-7
#: The judge's orientation step for the certificate (rad).
VERIFY_STEP_RAD = DEFAULT_STEP_RAD


@dataclass(frozen=True)
class Certificate:
    certified: bool
    steps_checked: int
    first_failure: int | None = None  # index into plan.steps
    reason: str = ""


def corner_configurations(q: np.ndarray, q_next: np.ndarray) -> list[np.ndarray]:
    return [np.array([(q, q_next)[b][i] for i, b in enumerate(bits)])
            for bits in np.ndindex(2, 2, 2)]


def verify_plan(plan: Plan, progress=None) -> Certificate:
    scene, m = plan.scene, plan.micads
    v = scene.object.array()
    rho = scene.robot_radius_m
    centers = np.array(m.centers)
    ws = box(*scene.workspace)
    obstacles = [Polygon(o.vertices) for o in scene.obstacles]
    checked = 0
    first_push = next((k for k, s in enumerate(plan.steps) if s.kind != "approach"), len(plan.steps))
    for k in range(first_push, len(plan.steps)):
        prev, step = plan.steps[k - 1], plan.steps[k]
        q, q2 = np.array(prev.robots), np.array(step.robots)
        p, p2 = prev.object, step.object
        u, u2 = to_world(p, centers), to_world(p2, centers)
        shrunk = m.radius_m - plan.margin_m + TOLERANCE_M
        d0 = np.linalg.norm(q - u, axis=1)
        if np.any(d0 > m.radius_m + TOLERANCE_M):
            i = int(np.argmax(d0))
            return Certificate(False, checked, k, f"robot {i} starts {d0[i] - m.radius_m:.2e} m outside its disc")
        if step.kind == "push":
            for name, cen in (("this", u), ("the next", u2)):
                d = np.linalg.norm(q2 - cen, axis=1)
                if np.any(d > shrunk):
                    i = int(np.argmax(d))
                    return Certificate(False, checked, k, f"robot {i}'s target is {d[i] - shrunk + TOLERANCE_M:.2e} m "
                                                          f"outside its margin-shrunk disc at {name} configuration")
        for i in range(3):
            swept = LineString([q[i], q2[i]]).buffer(rho) if np.any(q[i] != q2[i]) else shapely.Point(q[i]).buffer(rho)
            if not ws.covers(swept):
                return Certificate(False, checked, k, f"robot {i} leaves the workspace")
            for o, poly in zip(scene.obstacles, obstacles):
                if swept.intersects(poly):
                    return Certificate(False, checked, k, f"robot {i} touches obstacle {o.name}")
        for corner in corner_configurations(q, q2):
            verdict = judge_capture(v, rho, corner, p, step_rad=VERIFY_STEP_RAD, keep_slices=True)
            if not verdict.caged:
                return Certificate(False, checked, k, f"object not caged at a corner configuration: {verdict.reason}")
            hit = envelope_hit(v, verdict.slices, scene, obstacles, VERIFY_STEP_RAD)
            if hit:
                return Certificate(False, checked, k, f"object envelope {hit}")
        checked += 1
        if progress:
            progress(k, len(plan.steps))
    return Certificate(True, checked)


def certificate_slack_m(object_vertices, step_rad: float = VERIFY_STEP_RAD) -> float:
    """How far (m) the certificate grows the envelope for the motion between two judge slices:
    an object point moves at most its distance from the reference point times the step. The
    planner keeps at least this much more clearance, so a plan it makes can be certified."""
    v = np.asarray(object_vertices, dtype=float)
    return float(np.max(np.hypot(*v.T))) * step_rad + TOLERANCE_M


def envelope_hit(v: np.ndarray, slices, scene, obstacles, step_rad: float) -> str | None:
    """Why the envelope of the judge's slices is not clear, or None when it is."""
    slack = certificate_slack_m(v, step_rad)
    xmin, ymin, xmax, ymax = scene.workspace
    for theta, region in slices:
        o = to_world((0.0, 0.0, theta), v)
        lo, hi = o.min(axis=0), o.max(axis=0)
        inner = box(xmin - lo[0] + slack, ymin - lo[1] + slack, xmax - hi[0] - slack, ymax - hi[1] - slack)
        if not inner.covers(region):
            return f"leaves the workspace near theta = {theta:.4f} rad"
        reflected = -o
        for obs, poly in zip(scene.obstacles, obstacles):
            grown = minkowski_convex(poly, reflected).buffer(slack, quad_segs=2)
            if grown.intersects(region):
                return f"touches obstacle {obs.name} near theta = {theta:.4f} rad"
    return None


def minkowski_convex(poly: Polygon, convex: np.ndarray):
    """poly ⊕ convex for a simple polygon and a convex point set: the polygon shifted by one point
    of the convex set, united with the hulls of every boundary edge swept by the convex set."""
    ring = np.asarray(poly.exterior.coords)
    parts = [shapely.affinity.translate(poly, *convex[0])]
    for a, b in zip(ring[:-1], ring[1:]):
        parts.append(MultiPoint(np.vstack([convex + a, convex + b])).convex_hull)
    return shapely.union_all(parts)
