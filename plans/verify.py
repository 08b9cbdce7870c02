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

Approach steps (robots driving from their start to the grasp at p(0)) are checked for the same
clearance of the robots, for robots not meeting each other, and for none driving into the object.

The envelope of slice theta is R_theta ⊕ O_theta (R_theta: the reference-point region); it meets
an obstacle K iff R_theta meets K ⊕ (-O_theta), computed exactly for convex O as the union of K
and the hulls of its edges swept by -O_theta; it is then grown by the largest distance an object
point moves between two slices, so the test is conservative.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPoint, Polygon, box

from plans.cage import DEFAULT_STEP_RAD, judge_capture
from plans.geometry import to_world
from plans.plan import Plan

TOLERANCE_M = 1e-7
#: Overlap area (m^2) of polygonised discs that still counts as touching, not colliding.
APPROACH_OVERLAP_M2 = 1e-6
#: The judge's orientation step for the certificate (rad).
VERIFY_STEP_RAD = DEFAULT_STEP_RAD


@dataclass(frozen=True)
class Certificate:
    certified: bool
    steps_checked: int
    first_failure: int | None = None  # index into plan.steps
    reason: str = ""


def corner_configurations(q: np.ndarray, q_next: np.ndarray) -> list[np.ndarray]:
    return [
        np.array([(q, q_next)[b][i] for i, b in enumerate(bits)]) for bits in np.ndindex(2, 2, 2)
    ]


@dataclass(frozen=True)
class _Context:
    """What every step check needs from the plan, built once (and once per worker process)."""

    plan: Plan
    v: np.ndarray
    centers: np.ndarray
    ws: Polygon
    obstacles: tuple

    @classmethod
    def of(cls, plan: Plan) -> _Context:
        return cls(
            plan,
            plan.scene.object.array(),
            np.array(plan.micads.centers),
            box(*plan.scene.workspace),
            tuple(Polygon(o.vertices) for o in plan.scene.obstacles),
        )


def verify_plan(plan: Plan, progress=None, workers: int = 1) -> Certificate:
    """The certificate of `plan`; `workers` > 1 checks push steps in that many processes (the
    answer is the same: the first failing step in plan order)."""
    ctx = _Context.of(plan)
    rho = plan.scene.robot_radius_m
    checked = 0
    first_push = next(
        (k for k, s in enumerate(plan.steps) if s.kind != "approach"), len(plan.steps)
    )
    placed0 = Polygon(to_world(plan.steps[0].object, ctx.v))
    for k in range(1, first_push):
        reason = approach_problem(
            np.array(plan.steps[k - 1].robots),
            np.array(plan.steps[k].robots),
            rho,
            ctx.ws,
            plan.scene,
            ctx.obstacles,
            placed0,
        )
        if reason:
            return Certificate(False, checked, k, reason)
        checked += 1
    ks = range(first_push, len(plan.steps))
    if workers > 1 and len(ks) > 1:
        with ProcessPoolExecutor(workers, initializer=_init_worker, initargs=(plan,)) as pool:
            for k, reason in zip(ks, pool.map(_worker_step, ks, chunksize=2)):
                if reason:
                    pool.shutdown(wait=True, cancel_futures=True)
                    return Certificate(False, checked, k, reason)
                checked += 1
                if progress:
                    progress(k, len(plan.steps))
        return Certificate(True, checked)
    for k in ks:
        reason = push_step_problem(ctx, k)
        if reason:
            return Certificate(False, checked, k, reason)
        checked += 1
        if progress:
            progress(k, len(plan.steps))
    return Certificate(True, checked)


_WORKER_CONTEXT: _Context | None = None


def _init_worker(plan: Plan) -> None:
    global _WORKER_CONTEXT
    _WORKER_CONTEXT = _Context.of(plan)


def _worker_step(k: int) -> str | None:
    return push_step_problem(_WORKER_CONTEXT, k)


def push_step_problem(ctx: _Context, k: int) -> str | None:
    """Why push (or grasp) step k of the plan is not certified, or None."""
    plan, m = ctx.plan, ctx.plan.micads
    rho = plan.scene.robot_radius_m
    prev, step = plan.steps[k - 1], plan.steps[k]
    q, q2 = np.array(prev.robots), np.array(step.robots)
    p, p2 = prev.object, step.object
    u, u2 = to_world(p, ctx.centers), to_world(p2, ctx.centers)
    shrunk = m.radius_m - plan.margin_m + TOLERANCE_M
    d0 = np.linalg.norm(q - u, axis=1)
    if np.any(d0 > m.radius_m + TOLERANCE_M):
        i = int(np.argmax(d0))
        return f"robot {i} starts {d0[i] - m.radius_m:.2e} m outside its disc"
    if step.kind == "push":
        for name, cen in (("this", u), ("the next", u2)):
            d = np.linalg.norm(q2 - cen, axis=1)
            if np.any(d > shrunk):
                i = int(np.argmax(d))
                return (
                    f"robot {i}'s target is {d[i] - shrunk + TOLERANCE_M:.2e} m "
                    f"outside its margin-shrunk disc at {name} configuration"
                )
    reason = robots_problem(q, q2, rho, ctx.ws, plan.scene, ctx.obstacles)
    if reason:
        return reason
    for corner in corner_configurations(q, q2):
        verdict = judge_capture(ctx.v, rho, corner, p, step_rad=VERIFY_STEP_RAD, keep_slices=True)
        if not verdict.caged:
            return f"object not caged at a corner configuration: {verdict.reason}"
        hit = envelope_hit(ctx.v, verdict.slices, plan.scene, ctx.obstacles, VERIFY_STEP_RAD)
        if hit:
            return f"object envelope {hit}"
    return None


def swept_discs(q: np.ndarray, q2: np.ndarray, rho: float) -> list:
    """Each robot's body (radius rho) swept along its straight segment."""
    return [
        LineString([a, b]).buffer(rho) if np.any(a != b) else shapely.Point(a).buffer(rho)
        for a, b in zip(q, q2)
    ]


def robots_problem(q, q2, rho, ws, scene, obstacles) -> str | None:
    for i, swept in enumerate(swept_discs(q, q2, rho)):
        if not ws.covers(swept):
            return f"robot {i} leaves the workspace"
        for o, poly in zip(scene.obstacles, obstacles):
            if swept.intersects(poly):
                return f"robot {i} touches obstacle {o.name}"
    return None


def approach_problem(q, q2, rho, ws, scene, obstacles, placed_object) -> str | None:
    """An approach step: robots clear of obstacles and walls, of each other, and never inside
    the object at p(0) (touching it at the grasp is the point of the approach)."""
    reason = robots_problem(q, q2, rho, ws, scene, obstacles)
    if reason:
        return "approach: " + reason
    swept = swept_discs(q, q2, rho)
    for i in range(3):
        if swept[i].intersection(placed_object).area > APPROACH_OVERLAP_M2:
            return f"approach: robot {i} drives into the object"
        for j in range(i):
            if swept[i].intersection(swept[j]).area > APPROACH_OVERLAP_M2:
                return f"approach: robots {j} and {i} may collide"
    return None


def certificate_slack_m(object_vertices, step_rad: float = VERIFY_STEP_RAD) -> float:
    """How far (m) the certificate grows the envelope for the motion between two judge slices:
    an object point moves at most its distance from the reference point times the step. The
    planner keeps at least this much more clearance, so a plan it makes can be certified."""
    v = np.asarray(object_vertices, dtype=float)
    return float(np.max(np.hypot(*v.T))) * step_rad + TOLERANCE_M


def envelope_hit(v: np.ndarray, slices, scene, obstacles, step_rad: float) -> str | None:
    """Why the envelope of the judge's slices is not clear, or None when it is."""
    slack = certificate_slack_m(v, step_rad)
    reach = (
        float(np.max(np.hypot(*v.T))) + slack
    )  # no object point is farther from the reference point
    xmin, ymin, xmax, ymax = scene.workspace
    convex = [is_convex_polygon(p) for p in obstacles]
    for theta, region in slices:
        o = to_world((0.0, 0.0, theta), v)
        lo, hi = o.min(axis=0), o.max(axis=0)
        inner = box(
            xmin - lo[0] + slack, ymin - lo[1] + slack, xmax - hi[0] - slack, ymax - hi[1] - slack
        )
        if not inner.covers(region):
            return f"leaves the workspace near theta = {theta:.4f} rad"
        rx0, ry0, rx1, ry1 = region.bounds
        for obs, poly, cvx in zip(scene.obstacles, obstacles, convex):
            ox0, oy0, ox1, oy1 = poly.bounds
            if ox0 > rx1 + reach or ox1 < rx0 - reach or oy0 > ry1 + reach or oy1 < ry0 - reach:
                continue  # farther than any object point can reach
            grown = minkowski_convex(poly, -o, poly_is_convex=cvx).buffer(slack, quad_segs=2)
            if grown.intersects(region):
                return f"touches obstacle {obs.name} near theta = {theta:.4f} rad"
    return None


def is_convex_polygon(poly: Polygon) -> bool:
    return abs(poly.convex_hull.area - poly.area) <= 1e-12 * max(poly.area, 1e-12)


def minkowski_convex(poly: Polygon, convex: np.ndarray, *, poly_is_convex: bool = False):
    """poly ⊕ convex for a simple polygon and a convex point set. For a convex polygon it is the
    hull of all pairwise sums; otherwise the polygon shifted by one point of the convex set,
    united with the hulls of every boundary edge swept by the convex set."""
    ring = np.asarray(poly.exterior.coords)[:-1]
    if poly_is_convex:
        return MultiPoint((ring[:, None, :] + convex[None, :, :]).reshape(-1, 2)).convex_hull
    parts = [shapely.affinity.translate(poly, *convex[0])]
    for a, b in zip(ring, np.roll(ring, -1, axis=0)):
        parts.append(MultiPoint(np.vstack([convex + a, convex + b])).convex_hull)
    return shapely.union_all(parts)
