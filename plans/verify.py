"""The plan certificate, from the brute-force capture judge (plans/cage.py) only: it shares
no code with MaxDelta, Closest or CLEAR.

First the plan's declared discs (`micads.centers`, `micads.radius_m`): the judge proves them
capture discs for the plan's object and robot radius (plans/disc_proof.py) or refuses the plan,
naming the field and the radius the geometry allows; nothing below trusts a radius it has not
proven. Then, for every push (and the final grasp) step, from the robots' previous positions q to the targets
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

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPoint, Polygon, box

from plans.cage import DEFAULT_STEP_RAD, judge_captures
from plans.disc_proof import declared_discs_problem
from plans.geometry import to_world
from plans.plan import Plan

TOLERANCE_M = 1e-7
#: Overlap area (m^2) of polygonised discs that still counts as touching, not colliding.
APPROACH_OVERLAP_M2 = 1e-6
#: The judge's finest orientation step for the certificate (rad): the step of every verdict
#: that fails, and the slack the planner's CLEAR keeps room for.
VERIFY_STEP_RAD = DEFAULT_STEP_RAD
#: The judge's widest step (rad): slices are this far apart wherever the proof holds with the
#: larger slack (cage: arm x step, envelope: object reach x step), finer only where needed.
VERIFY_COARSE_STEP_RAD = 16 * VERIFY_STEP_RAD


@dataclass(frozen=True)
class Certificate:
    certified: bool
    steps_checked: int
    first_failure: int | None = None  # index into plan.steps; None: the discs were refused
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
    answer is the same: the first failing step in plan order). Discs the judge cannot prove
    capture discs refuse the plan before any step (`first_failure` None, the reason names the
    field and the radius the geometry allows)."""
    ctx = _Context.of(plan)
    rho = plan.scene.robot_radius_m
    discs = declared_discs_problem(ctx.v, rho, ctx.centers, plan.micads.radius_m)
    if discs:
        return Certificate(False, 0, None, discs)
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
        # imported here: the planner imports this module for certificate_slack_m alone, and
        # the process pool's modules (multiprocessing, sockets, logging) cost its start
        from concurrent.futures import ProcessPoolExecutor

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
    return corners_problem(ctx, corner_configurations(q, q2), p)


def corners_problem(ctx: _Context, corners: list[np.ndarray], pose) -> str | None:
    """Why the object is not caged, or its envelope not clear, with the robots at one of the
    `corners` (the first such corner in order), or None.

    The judge first slices as coarsely as its proof allows (plans.cage, adaptive steps, all
    corners in lock step), and more finely where the envelope comes near an obstacle or wall
    (envelope_step_limit); the envelope of those slices is tested with the slack of each
    slice's own step. Only a corner whose envelope fails that coarser, stricter test is judged
    again at the uniform fine step VERIFY_STEP_RAD, exactly as without adaptive steps."""
    rho = ctx.plan.scene.robot_radius_m
    scene, v = ctx.plan.scene, ctx.v
    verdicts = judge_captures(
        v,
        rho,
        corners,
        pose,
        step_rad=VERIFY_STEP_RAD,
        coarse_step_rad=VERIFY_COARSE_STEP_RAD,
        keep_slices=True,
        step_limit=lambda thetas, regions: envelope_step_limit(
            v, thetas, regions, scene, ctx.obstacles
        ),
    )
    again = []
    for k, verdict in enumerate(verdicts):
        if not verdict.caged:
            return f"object not caged at a corner configuration: {verdict.reason}"
        if envelope_hit(v, verdict.slices, scene, ctx.obstacles, verdict.slice_steps_rad):
            again.append(k)
    if not again:
        return None
    fine = judge_captures(
        v, rho, [corners[k] for k in again], pose, step_rad=VERIFY_STEP_RAD, keep_slices=True
    )
    for verdict in fine:
        if not verdict.caged:  # cannot happen after a coarse "caged"; kept as a guard
            return f"object not caged at a corner configuration: {verdict.reason}"
        hit = envelope_hit(v, verdict.slices, scene, ctx.obstacles, VERIFY_STEP_RAD)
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


def envelope_hit(v: np.ndarray, slices, scene, obstacles, step_rad) -> str | None:
    """Why the envelope of the judge's slices is not clear, or None when it is. `step_rad` is
    the orientation gap (rad) around every slice, or one gap per slice (adaptive slices).

    All slices at once (vectorised shapely 2); the answer names the first failing slice in
    orientation order, the workspace before the obstacles, as a slice-by-slice loop would."""
    n = len(slices)
    if n == 0:
        return None
    v = np.asarray(v, dtype=float)
    thetas = np.array([t for t, _ in slices], dtype=float)
    regions = np.empty(n, dtype=object)
    regions[:] = [r for _, r in slices]
    steps = np.broadcast_to(np.asarray(step_rad, dtype=float), (n,))
    vmax = float(np.max(np.hypot(*v.T)))
    slack = vmax * steps + TOLERANCE_M  # certificate_slack_m per slice
    reach = vmax + slack  # no object point is farther from the reference point
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
    o = np.stack([v[None, :, 0] * c - v[None, :, 1] * s, v[None, :, 0] * s + v[None, :, 1] * c], -1)
    lo, hi = o.min(axis=1), o.max(axis=1)
    xmin, ymin, xmax, ymax = scene.workspace
    inner = shapely.box(
        xmin - lo[:, 0] + slack,
        ymin - lo[:, 1] + slack,
        xmax - hi[:, 0] - slack,
        ymax - hi[:, 1] - slack,
    )
    first: dict[int, str] = {}  # slice index -> its first problem
    out = np.flatnonzero(~shapely.covers(inner, regions))
    if len(out):
        first[int(out[0])] = f"leaves the workspace near theta = {thetas[out[0]]:.4f} rad"
    rb = shapely.bounds(regions)
    for obs, poly in zip(scene.obstacles, obstacles):
        limit = min(first, default=n)
        ox0, oy0, ox1, oy1 = poly.bounds
        near = np.flatnonzero(
            (ox0 <= rb[:limit, 2] + reach[:limit])
            & (ox1 >= rb[:limit, 0] - reach[:limit])
            & (oy0 <= rb[:limit, 3] + reach[:limit])
            & (oy1 >= rb[:limit, 1] - reach[:limit])
        )  # the others are farther than any object point can reach
        if not len(near):
            continue
        if is_convex_polygon(poly):
            ring = np.asarray(poly.exterior.coords)[:-1]
            sums = (ring[None, :, None, :] - o[near, None, :, :]).reshape(len(near), -1, 2)
            grown = shapely.convex_hull(shapely.multipoints(sums))
        else:
            grown = np.array([minkowski_convex(poly, -o[k]) for k in near], dtype=object)
        hit = near[
            shapely.intersects(shapely.buffer(grown, slack[near], quad_segs=2), regions[near])
        ]
        if len(hit) and int(hit[0]) not in first:
            first[int(hit[0])] = (
                f"touches obstacle {obs.name} near theta = {thetas[hit[0]]:.4f} rad"
            )
    return first[min(first)] if first else None


#: Share of an envelope's clearance the between-slice slack may use (envelope_step_limit).
STEP_LIMIT_SHARE = 0.8


def envelope_step_limit(v: np.ndarray, thetas, regions, scene, obstacles) -> np.ndarray:
    """Per slice (theta, region of the reference point) the largest orientation gap (rad) whose
    slack (object reach x gap, see certificate_slack_m) stays within STEP_LIMIT_SHARE of the
    clearance of the slice's envelope (region + object at theta) from walls and obstacles.

    Only a hint for where the judge slices (plans.cage step_limit): envelope_hit still decides."""
    v = np.asarray(v, dtype=float)
    vmax = float(np.max(np.hypot(*v.T)))
    thetas = np.asarray(thetas, dtype=float)
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
    o = np.stack([v[None, :, 0] * c - v[None, :, 1] * s, v[None, :, 0] * s + v[None, :, 1] * c], -1)
    rb = shapely.bounds(regions)
    lo, hi = o.min(axis=1), o.max(axis=1)
    xmin, ymin, xmax, ymax = scene.workspace
    clear = np.minimum.reduce(
        [
            rb[:, 0] + lo[:, 0] - xmin,
            rb[:, 1] + lo[:, 1] - ymin,
            xmax - rb[:, 2] - hi[:, 0],
            ymax - rb[:, 3] - hi[:, 1],
        ]
    )
    far = vmax * (1 + VERIFY_COARSE_STEP_RAD)  # beyond this no gap up to the coarse one matters
    for poly in obstacles:
        ox0, oy0, ox1, oy1 = poly.bounds
        near = np.flatnonzero(
            (ox0 <= rb[:, 2] + far)
            & (ox1 >= rb[:, 0] - far)
            & (oy0 <= rb[:, 3] + far)
            & (oy1 >= rb[:, 1] - far)
        )
        if not len(near):
            continue
        if is_convex_polygon(poly):
            ring = np.asarray(poly.exterior.coords)[:-1]
            sums = (ring[None, :, None, :] - o[near, None, :, :]).reshape(len(near), -1, 2)
            grown = shapely.convex_hull(shapely.multipoints(sums))
        else:
            grown = np.array([minkowski_convex(poly, -o[k]) for k in near], dtype=object)
        clear[near] = np.minimum(clear[near], shapely.distance(grown, regions[near]))
    return np.maximum(STEP_LIMIT_SHARE * clear - TOLERANCE_M, 0.0) / vmax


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
