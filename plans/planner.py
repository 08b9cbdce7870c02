"""The planner pipeline: scene -> MICaDs -> modified object -> object path -> Algorithm 1 steps
-> Plan (with timings per phase). `micad plan` is a thin wrapper around `make_plan`."""

from __future__ import annotations

import time
from collections.abc import Callable
from datetime import UTC, datetime

import numpy as np

from plans.algorithm1 import PushStep, Stepper
from plans.approach import approach_paths
from plans.completion import Found, plan_push
from plans.defaults import DEFAULT_MARGIN_M
from plans.micad import Micads, scene_micads
from plans.modified import FORMS, ModifiedObjectError, resolve_clearance
from plans.path import ObjectPath
from plans.plan import Plan, Step, StepKind
from plans.scene import Scene
from plans.version import package_version


def planner_version() -> str:
    """The version plan files record: the installed package's (plans.version)."""
    return package_version()


def make_plan(
    scene: Scene,
    *,
    seed: int = 0,
    margin_m: float = DEFAULT_MARGIN_M,
    clearance_m: float | None = None,
    form: str = "discs",
    time_limit_s: float = 5.0,
    free_bound: bool = False,
    complete: bool = True,
    log: Callable[[str], None] = lambda s: None,
) -> tuple[Plan, dict]:
    """A plan for `scene` and a report dict (steps, path length, timings, the attempts made,
    and with `free_bound` the steps MaxDelta alone would need: a figure for people, costing
    another pass along the path, so it is computed only when asked for).

    With `complete` (the default) a path along which Algorithm 1 cannot step is re-planned
    locally with more clearance, then globally with other seeds, clearances and forms
    (plans.completion), until Algorithm 1 steps through; otherwise the first failure raises."""
    timings = {}
    t0 = time.perf_counter()
    micads = scene_micads(scene)
    timings["micads"] = time.perf_counter() - t0
    log(f"MICaDs: edges {list(micads.edges)}, r = {micads.radius_m:.4f} m ({micads.method})")

    eps = resolve_clearance(scene, clearance_m)
    if form not in FORMS:
        raise ModifiedObjectError(
            f"modified object form must be one of {list(FORMS)}, got {form!r}"
        )
    found = plan_push(
        scene,
        micads,
        margin_m=margin_m,
        seed=seed,
        clearance_m=eps,
        form=form,
        time_limit_s=time_limit_s,
        complete=complete,
        log=log,
    )
    if len(found.attempts) > 1:
        log(f"planned after {len(found.attempts)} attempts: {found.strategy}")
    path, stepper, push = found.path, found.stepper, found.push
    timings.update(found.timings)
    log(f"object path: {len(path.waypoints)} waypoints, {path.length_m:.3f} m")

    t0 = time.perf_counter()
    steps = plan_steps(scene, path, stepper, push, seed)
    timings["algorithm1"] += time.perf_counter() - t0

    plan = Plan(
        scene=scene,
        micads=micads,
        margin_m=float(margin_m),
        path=tuple(tuple(float(x) for x in w) for w in path.waypoints),
        steps=tuple(steps),
        planner={
            "version": planner_version(),
            "seed": int(seed),
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
            "timings_s": {k: round(v, 6) for k, v in timings.items()},
            "options": _options(eps, form, seed, found),
        },
    )
    return plan, _report(found, micads, timings, free_bound)


def plan_steps(
    scene: Scene, path: ObjectPath, stepper: Stepper, push: list[PushStep], seed: int
) -> list[Step]:
    """The plan's steps: the approach (robots from the scene's `robots_start` to the grasp at
    p(0), or standing there already), the Algorithm 1 push steps, the final grasp g(1)."""
    g0 = stepper.grasp(0.0)
    p0 = tuple(float(x) for x in path.pose(0.0))
    steps: list[Step] = []
    if scene.robots_start is not None:
        where = np.array(scene.robots_start, dtype=float)
        steps.append(Step(0.0, p0, _robots(where), StepKind.APPROACH))
        for i, way in approach_paths(scene, where, stepper.disc_centers(0.0), g0, seed=seed):
            for point in way[1:]:
                where = where.copy()
                where[i] = point
                steps.append(Step(0.0, p0, _robots(where), StepKind.APPROACH))
    else:
        steps.append(Step(0.0, p0, _robots(g0), StepKind.APPROACH))
    for s in push:
        pose = tuple(float(x) for x in path.pose(s.t))
        steps.append(Step(float(s.t), pose, _robots(s.robots), StepKind.PUSH))
    end = tuple(float(x) for x in path.pose(1.0))
    steps.append(Step(1.0, end, _robots(stepper.grasp(1.0)), StepKind.GRASP))
    return steps


def _report(found: Found, micads: Micads, timings: dict, free_bound: bool) -> dict:
    """make_plan's report (see there)."""
    path, push = found.path, found.push
    return {
        "steps": len(push),
        "path_length_m": path.length_m,
        "efficiency_m_per_step": path.length_m / max(len(push), 1),
        "radius_m": micads.radius_m,
        "free_steps_bound": found.stepper.free_steps_bound() if free_bound else None,
        "timings_s": timings,
        "attempts": list(found.attempts),
        "strategy": found.strategy,
    }


def _options(eps: float, form: str, seed: int, found: Found) -> dict:
    """planner.options: the options asked for, and (when the first attempt failed) what the
    plan was made with."""
    out = {"clearance_m": float(eps), "form": form}
    if len(found.attempts) > 1:
        out.update(
            strategy=found.strategy,
            used_clearance_m=float(found.clearance_m),
            used_form=found.form,
            used_seed=int(found.seed),
            attempts=len(found.attempts),
        )
    return out


def _robots(q: np.ndarray):
    return tuple((float(x), float(y)) for x, y in np.asarray(q))
