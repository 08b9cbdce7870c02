"""The fast certificate is as strict as the uniform-slice one: adaptive slices (coarse where the
proof holds with the larger slack, fine near obstacles) refuse whatever the judge at a uniform
0.5 degree step refuses, and a cached certificate is reused only for the same plan content and
the same judge."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon as ShapelyPolygon

from plans.cage import DEFAULT_STEP_RAD, judge_capture, judge_captures
from plans.geometry import to_world
from plans.micad import compute_micads
from plans.plan import load_plan
from plans.scene import Polygon
from plans.verify import (
    VERIFY_STEP_RAD,
    _Context,
    corner_configurations,
    corners_problem,
    envelope_hit,
)

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def lab_plan():
    return load_plan(ROOT / "plans" / "examples" / "lab.yaml")


@pytest.fixture(scope="module")
def open_plan():
    return load_plan(ROOT / "plans" / "examples" / "open.yaml")


def uniform_problem(ctx, corners, pose) -> str | None:
    """The reference: every corner judged at the uniform fine step, envelope with that slack."""
    rho = ctx.plan.scene.robot_radius_m
    for q in corners:
        verdict = judge_capture(ctx.v, rho, q, pose, step_rad=VERIFY_STEP_RAD, keep_slices=True)
        if not verdict.caged:
            return verdict.reason
        hit = envelope_hit(ctx.v, verdict.slices, ctx.plan.scene, ctx.obstacles, VERIFY_STEP_RAD)
        if hit:
            return hit
    return None


def grown_obstacles(scene, by_m: float):
    grown = []
    for o in scene.obstacles:
        g = ShapelyPolygon(o.vertices).buffer(by_m, join_style="mitre")
        grown.append(Polygon(o.name, tuple(map(tuple, np.asarray(g.exterior.coords)[:-1]))))
    return dataclasses.replace(scene, obstacles=tuple(grown))


def steps_nearest_obstacles(plan, n: int) -> list[int]:
    ctx = _Context.of(plan)
    dist = []
    for k, s in enumerate(plan.steps):
        if s.kind == "approach":
            continue
        placed = ShapelyPolygon(to_world(s.object, ctx.v))
        dist.append((min(placed.distance(o) for o in ctx.obstacles), k))
    return [k for _, k in sorted(dist)[:n]]


def test_adaptive_certificate_refuses_every_step_the_uniform_judge_refuses(lab_plan):
    """Obstacles grown step by step towards the object at the lab's tightest steps: wherever
    the uniform-slice certificate refuses a step, the adaptive one refuses it too."""
    refused = {"uniform": 0, "adaptive": 0}
    for k in steps_nearest_obstacles(lab_plan, 3):
        prev, step = lab_plan.steps[k - 1], lab_plan.steps[k]
        corners = corner_configurations(np.array(prev.robots), np.array(step.robots))
        for by in (0.0, 0.003, 0.006, 0.01, 0.03):
            scene = grown_obstacles(lab_plan.scene, by) if by else lab_plan.scene
            ctx = _Context.of(dataclasses.replace(lab_plan, scene=scene))
            reference = uniform_problem(ctx, corners, prev.object)
            fast = corners_problem(ctx, corners, prev.object)
            refused["uniform"] += reference is not None
            refused["adaptive"] += fast is not None
            if reference is not None:
                assert fast is not None, f"step {k}, obstacles grown by {by} m: {reference}"
    assert refused["uniform"] >= 3  # the growth did reach the envelopes: the test can fail


def test_adaptive_judge_agrees_with_the_uniform_judge_on_and_beyond_the_disc_boundaries():
    v = np.array([[-0.5, -0.288675], [0.5, -0.288675], [0.0, 0.57735]])
    m = compute_micads(v, 0.2)
    rng = np.random.default_rng(3)
    pose = (2.0, 1.5, 0.7)
    configs = []
    for scale in (1.0, 1.2, 1.5):
        ang = rng.uniform(0, 2 * np.pi, (12, 3))
        q = np.array(m.centers)[None] + scale * m.radius_m * np.stack(
            [np.cos(ang), np.sin(ang)], -1
        )
        configs += [to_world(pose, c) for c in q]
    fast = judge_captures(v, 0.2, configs, pose, coarse_step_rad=16 * DEFAULT_STEP_RAD)
    slow = [judge_capture(v, 0.2, c, pose) for c in configs]
    assert [f.caged for f in fast] == [s.caged for s in slow]
    assert 0 < sum(s.caged for s in slow) < len(slow)  # both verdicts occur
