"""Plan whenever a plan can be found: what a user would do when Algorithm 1 cannot step, done
automatically and reported.

The paper's guarantee needs a modified object that holds every envelope; our default (object
united with the robots' discs, grown by epsilon) is smaller, so an object path can pass where
CLEAR then finds no step. `plan_push` therefore tries, in this order, until Algorithm 1 steps
from t = 0 to 1:

1. the defaults (the given clearance epsilon, form and seed);
2. locally: the stretch of the object path around the place where Algorithm 1 got stuck is
   planned again with more clearance (x 1.5, 2, 3, over a window of 1, 2, 4 m of path either
   side) and spliced in; when Algorithm 1 then gets past the window but sticks further on, the
   next stuck place is treated the same way (up to LOCAL_ROUNDS places);
3. globally: other seeds, then larger clearances with several seeds, then smaller ones (for a
   path the default clearance does not let through), then the grown form (Fig. 13(a));
   together a superset of the grid a user would search by hand (GLOBAL_CLEARANCE_FACTORS x
   GLOBAL_SEEDS).

Every attempt is reported (`Found.attempts`). When all fail, the PlanningError (exit 3) names
the place and the obstacle where Algorithm 1 got stuck last, or why no object path exists.
Each attempt is deterministic (plans.seeded_ompl), so the whole search is too.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import Polygon as ShapelyPolygon

from plans.algorithm1 import PushStep, StepBlocked, Stepper
from plans.geometry import to_world
from plans.micad import Micads
from plans.modified import modified_object
from plans.path import ObjectPath, PlanningError, plan_object_path, rotation_radius_m
from plans.scene import Scene

#: Clearance factors for the local re-planning, tried in order.
LOCAL_FACTORS = (1.5, 2.0, 3.0)
#: Half-widths (m of reference-point path) of the re-planned window, tried in order.
LOCAL_WINDOWS_M = (1.0, 2.0, 4.0)
#: How many stuck places the local re-planning fixes one after the other.
LOCAL_ROUNDS = 4
#: Extra seeds (added to the given one) of the global attempts.
GLOBAL_SEEDS = (0, 1, 2, 3)
#: Clearances of the global attempts, as factors of the given clearance (after the seeds).
GLOBAL_CLEARANCE_FACTORS = (1.5, 2.0, 3.0, 0.5, 0.0)
#: Smallest clearance step (m) when the given clearance is 0 (factors of 0 stay 0).
MIN_CLEARANCE_STEP_M = 0.05


@dataclass
class Found:
    """The object path Algorithm 1 stepped along, its steps, and how it was found."""

    path: ObjectPath
    stepper: Stepper
    push: list[PushStep]
    clearance_m: float
    form: str
    seed: int
    strategy: str
    attempts: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)


def plan_push(
    scene: Scene,
    micads: Micads,
    *,
    margin_m: float,
    seed: int,
    clearance_m: float,
    form: str,
    time_limit_s: float,
    complete: bool = True,
    log: Callable[[str], None] = lambda s: None,
) -> Found:
    """An object path and its Algorithm 1 steps (see the module docstring). With
    `complete=False` only the defaults are tried and their error is raised as it is."""
    search = _Search(scene, micads, margin_m, time_limit_s, log)
    label = f"defaults (clearance {clearance_m:g} m, form {form}, seed {seed})"
    path = None
    try:
        path = search.object_path(scene, clearance_m, form, seed)
        return search.step_along(path, clearance_m, form, seed, label)
    except PlanningError as exc:
        if not complete:
            raise
        search.failed(label, exc)
        search.last_error = exc
    blocked = search.last_error if isinstance(search.last_error, StepBlocked) else None
    found = search.local(path, blocked, clearance_m, form, seed)
    return found or search.global_(clearance_m, form, seed)


class _Search:
    """One `plan_push` search: the attempts so far, the time per phase, the modified objects
    made (one per clearance and form) and the last error."""

    def __init__(self, scene: Scene, micads: Micads, margin_m: float, time_limit_s: float, log):
        self.scene, self.micads, self.margin_m = scene, micads, margin_m
        self.time_limit_s, self.log = time_limit_s, log
        self.timings = {"modified_object": 0.0, "path": 0.0, "algorithm1": 0.0}
        self.attempts: list[str] = []
        self.shapes: dict[tuple[float, str], ShapelyPolygon] = {}
        self.last_error: PlanningError | None = None

    def modified(self, eps: float, form: str) -> ShapelyPolygon:
        if (eps, form) not in self.shapes:
            t0 = time.perf_counter()
            self.shapes[eps, form] = modified_object(
                self.scene, self.micads, clearance_m=eps, form=form
            )
            self.timings["modified_object"] += time.perf_counter() - t0
        return self.shapes[eps, form]

    def object_path(self, scene: Scene, eps: float, form: str, seed: int) -> ObjectPath:
        shape = self.modified(eps, form)
        t0 = time.perf_counter()
        try:
            return plan_object_path(scene, shape, seed=seed, time_limit_s=self.time_limit_s)
        finally:
            self.timings["path"] += time.perf_counter() - t0

    def step_along(self, path: ObjectPath, eps: float, form: str, seed: int, label: str) -> Found:
        """Algorithm 1 along `path`: the Found (attempt recorded), or StepBlocked."""
        t0 = time.perf_counter()
        try:
            stepper = Stepper(self.scene, self.micads, path, self.margin_m)
            push = stepper.run(progress=self._progress)
        finally:
            self.timings["algorithm1"] += time.perf_counter() - t0
        self.attempts.append(f"{label}: planned, {len(push)} push steps")
        return Found(path, stepper, push, eps, form, seed, label, self.attempts, self.timings)

    def _progress(self, t: float, n: int) -> None:
        if n % 10 == 0:
            self.log(f"\rAlgorithm 1: push step {n}, t = {t:.3f}")

    def failed(self, label: str, exc: PlanningError) -> None:
        self.attempts.append(f"{label}: {exc}")
        self.log(f"{label}: {exc}")

    def local(self, path, blocked: StepBlocked | None, clearance_m, form, seed) -> Found | None:
        """Step 2: the stretch around each stuck place re-planned with more clearance."""
        current, rounds = path, 0
        while blocked is not None and current is not None and rounds < LOCAL_ROUNDS:
            rounds += 1
            outcome = self._local_round(current, blocked, clearance_m, form, seed)
            if isinstance(outcome, Found):
                return outcome
            if outcome is None:
                break
            current, blocked = outcome
        if rounds:
            self.log(
                f"local re-planning did not help ({rounds} place(s)); trying global re-planning"
            )
        return None

    def _local_round(self, current, blocked: StepBlocked, clearance_m, form, seed):
        """One stuck place: a Found, or (path, next stuck place) when Algorithm 1 got past the
        window but stuck further on, or None when nothing got past it."""
        for factor in LOCAL_FACTORS:
            eps = _more(clearance_m, factor)
            for half_m in LOCAL_WINDOWS_M:
                label = (
                    f"local clearance {eps:g} m within {half_m:g} m of path around "
                    f"({blocked.pose[0]:.2f}, {blocked.pose[1]:.2f})"
                )
                try:
                    spliced, t_end = _replan_window(
                        self.scene,
                        current,
                        blocked.t,
                        half_m,
                        lambda sc, eps=eps: self.object_path(sc, eps, form, seed),
                    )
                except PlanningError as exc:
                    self.attempts.append(f"{label}: {exc}")
                    continue
                try:
                    return self.step_along(spliced, clearance_m, form, seed, label)
                except StepBlocked as exc:
                    self.attempts.append(f"{label}: {exc}")
                    self.last_error = exc
                    if exc.t > t_end:  # past the window: fix the next place on this path
                        return spliced, exc
        return None

    def global_(self, clearance_m: float, form: str, seed: int) -> Found:
        """Step 3: seeds, clearances, the grown form. When no object path was found at some
        clearance, larger ones of that form are skipped (a larger modified object passes
        less). Raises PlanningError naming why when every attempt fails."""
        no_path = isinstance(self.last_error, PlanningError) and not isinstance(
            self.last_error, StepBlocked
        )
        tried = {(clearance_m, form, seed)}
        pathless: dict[str, float] = {form: clearance_m} if no_path else {}
        for eps, f, s in _global_ladder(clearance_m, form, seed, no_path):
            if (eps, f, s) in tried or eps > pathless.get(f, math.inf):
                continue
            tried.add((eps, f, s))
            label = f"clearance {eps:g} m, form {f}, seed {s}"
            try:
                return self.step_along(self.object_path(self.scene, eps, f, s), eps, f, s, label)
            except PlanningError as exc:
                self.failed(label, exc)
                if isinstance(exc, StepBlocked):
                    self.last_error = exc
                else:
                    pathless[f] = min(pathless.get(f, math.inf), eps)
        error = PlanningError(_why_not(self.scene, self.last_error, len(self.attempts), pathless))
        error.attempts = self.attempts  # type: ignore[attr-defined]
        raise error


def _global_ladder(clearance_m: float, form: str, seed: int, no_path: bool) -> list:
    """The (clearance, form, seed) attempts of the global re-planning, in order: other seeds,
    larger then smaller clearances (smaller first when no path was found), the grown form."""
    smaller = [f for f in GLOBAL_CLEARANCE_FACTORS if f < 1]
    larger = [f for f in GLOBAL_CLEARANCE_FACTORS if f >= 1]
    order = smaller + larger if no_path else larger + smaller
    ladder = [] if no_path else [(clearance_m, form, seed + k) for k in GLOBAL_SEEDS[1:]]
    for factor in order:
        eps = _more(clearance_m, factor) if factor >= 1 else round(clearance_m * factor, 6)
        ladder += [(eps, form, seed + k) for k in GLOBAL_SEEDS]
    if no_path:
        ladder += [(clearance_m, form, seed + k) for k in GLOBAL_SEEDS[1:]]
    ladder += [(clearance_m, "grown", seed + k) for k in GLOBAL_SEEDS[:2]]
    return ladder


def _more(eps: float, factor: float) -> float:
    """A larger clearance: eps x factor, at least MIN_CLEARANCE_STEP_M x (factor - 1) more."""
    return round(max(eps * factor, eps + MIN_CLEARANCE_STEP_M * (factor - 1)), 6)


def _replan_window(
    scene: Scene,
    path: ObjectPath,
    t_stuck: float,
    half_m: float,
    plan: Callable[[Scene], ObjectPath],
) -> tuple[ObjectPath, float]:
    """`path` with the stretch of `half_m` metres (metric arc length) either side of t_stuck
    planned again by `plan` (a scene whose start and goal are the stretch's ends); returns the
    new path and the parameter where the re-planned stretch ends on it. Raises PlanningError
    when the stretch cannot be re-planned (ends too close to obstacles for the new clearance,
    or no path)."""
    span = half_m / max(path.metric_length_m, 1e-12)
    t_a, t_b = max(0.0, t_stuck - span), min(1.0, t_stuck + span)
    a, b = path.pose(t_a), path.pose(t_b)
    sub = plan(dataclasses.replace(scene, start=tuple(map(float, a)), goal=tuple(map(float, b))))
    w, params = path.waypoints, path.params
    middle = np.array(sub.waypoints)
    # the planner may end the stretch a whole number of turns away from b: shift the rest alike
    turns = middle[-1, 2] - b[2]
    before = w[params < t_a]
    after = w[params > t_b] + np.array([0.0, 0.0, turns])
    spliced = ObjectPath.from_waypoints(
        np.vstack([before, middle, after]), rotation_radius_m(scene)
    )
    # from_waypoints drops repeated waypoints: the stretch ends at the waypoint equal to its end
    hits = np.flatnonzero(np.all(np.abs(spliced.waypoints - middle[-1]) < 1e-12, axis=1))
    return spliced, float(spliced.params[hits[-1]]) if len(hits) else 1.0


def _why_not(scene: Scene, error: PlanningError | None, n: int, pathless: dict[str, float]) -> str:
    """One line: where and against which obstacle Algorithm 1 got stuck last, or the path
    planner's reason."""
    if isinstance(error, StepBlocked):
        x, y, theta = error.pose
        pts = to_world(error.pose, scene.object.array())
        placed = ShapelyPolygon(pts)
        near = "the workspace boundary"
        xmin, ymin, xmax, ymax = scene.workspace
        best = float(
            min(
                (pts[:, 0] - xmin).min(),
                (xmax - pts[:, 0]).min(),
                (pts[:, 1] - ymin).min(),
                (ymax - pts[:, 1]).min(),
            )
        )
        for o in scene.obstacles:
            d = float(shapely.distance(placed, o.shape()))
            if d < best:
                best, near = d, f"obstacle {o.name!r}"
        return (
            f"{scene.source}: no plan found after {n} attempts (local and global re-planning, "
            f"seeds, clearances, grown form): Algorithm 1 cannot step at object pose "
            f"({x:.3f}, {y:.3f}, {theta:.3f}), {best:.3f} m from {near}: the robots' discs do "
            f"not fit past {near} there"
        )
    reason = str(error) if error is not None else "no attempt"
    smallest = ", ".join(f"{eps:g} m ({f})" for f, eps in sorted(pathless.items()))
    return (
        f"{scene.source}: no plan found after {n} attempts: no object path for the modified "
        f"object even at clearance {smallest}, seeds included: {reason}"
    )
