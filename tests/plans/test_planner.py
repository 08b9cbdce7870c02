"""Algorithm 1 and the plan certificate: steps keep the discs overlapping, Closest picks the
overlap point nearest the edge, and the brute-force certificate passes on a real plan and
fails on a tampered one."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from plans.algorithm1 import Stepper
from plans.geometry import to_world
from plans.micad import scene_micads
from plans.modified import modified_object
from plans.path import plan_object_path
from plans.plan import load_plan
from plans.planner import make_plan
from plans.scene import load_scene
from plans.verify import verify_plan

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "plans" / "scenes"


@pytest.fixture(scope="module")
def open_scene():
    return load_scene(SCENES / "open.yaml")


@pytest.fixture(scope="module")
def open_plan(open_scene):
    plan, report = make_plan(open_scene, seed=0, free_bound=True)
    return plan, report


@pytest.fixture(scope="module")
def stepper(open_scene):
    m = scene_micads(open_scene)
    path = plan_object_path(open_scene, modified_object(open_scene, m), seed=0)
    return Stepper(open_scene, m, path, 0.01)


def test_max_delta_is_where_a_shrunk_disc_centre_has_moved_two_radii(stepper):
    for t in (0.0, 0.3, 0.6):
        d = stepper.max_delta(t)
        if t + d >= 1.0:
            continue
        moved = np.linalg.norm(stepper.disc_centers(t + d) - stepper.disc_centers(t), axis=1)
        assert np.max(moved) <= 2 * stepper.r + 1e-9
        assert np.max(moved) >= 2 * stepper.r * 0.97  # the first crossing, not far before it
        # and no earlier t' crossed (dense independent scan)
        ts = np.linspace(t, t + d, 400)
        dense = [
            np.max(np.linalg.norm(stepper.disc_centers(x) - stepper.disc_centers(t), axis=1))
            for x in ts
        ]
        assert max(dense) <= 2 * stepper.r + 1e-9


def test_closest_lies_in_both_discs_and_nearest_the_edge_line(stepper):
    rng = np.random.default_rng(0)
    t, d = 0.2, 0.5 * stepper.max_delta(0.2)
    q = stepper.closest(t, d)
    a, b = stepper.disc_centers(t), stepper.disc_centers(t + d)
    assert np.all(np.linalg.norm(q - a, axis=1) <= stepper.r + 1e-9)
    assert np.all(np.linalg.norm(q - b, axis=1) <= stepper.r + 1e-9)
    pose = stepper.path.pose(t + d)
    for i in range(3):
        # brute force: sample the lens, the best sample is no nearer the grown edge line than q
        ang = rng.uniform(0, 2 * np.pi, 20000)
        rad = stepper.r * np.sqrt(rng.uniform(0, 1, 20000))
        pts = a[i] + np.stack([rad * np.cos(ang), rad * np.sin(ang)], 1)
        pts = pts[np.linalg.norm(pts - b[i], axis=1) <= stepper.r]
        edge = to_world(pose, stepper.edge_lines[i])
        n = stepper.edge_normals[i] @ np.array(
            [[np.cos(pose[2]), np.sin(pose[2])], [-np.sin(pose[2]), np.cos(pose[2])]]
        )
        best = np.max((pts - edge[0]) @ n)
        assert np.dot(q[i] - edge[0], n) >= best - 1e-9


def test_open_plan_steps_end_at_the_goal_grasp(open_plan):
    plan, report = open_plan
    assert plan.steps[0].kind == "approach" and plan.steps[-1].kind == "grasp"
    assert plan.steps[-1].t == 1.0
    assert np.allclose(plan.steps[-1].object, plan.scene.goal, atol=1e-9)
    assert report["steps"] == sum(s.kind == "push" for s in plan.steps)
    assert report["steps"] >= report["free_steps_bound"]


def test_certificate_passes_on_the_open_plan(open_plan):
    cert = verify_plan(open_plan[0])
    assert cert.certified, cert.reason


@pytest.mark.parametrize("workers", [1, 2])
def test_certificate_names_the_step_whose_target_leaves_its_disc(open_plan, workers):
    plan = open_plan[0]
    k = 5
    s = plan.steps[k]
    moved = ((s.robots[0][0] + 0.3, s.robots[0][1]), s.robots[1], s.robots[2])
    bad = dataclasses.replace(
        plan, steps=plan.steps[:k] + (dataclasses.replace(s, robots=moved),) + plan.steps[k + 1 :]
    )
    cert = verify_plan(bad, workers=workers)
    assert not cert.certified and cert.first_failure == k and "robot 0" in cert.reason


def test_certificate_fails_when_an_obstacle_is_put_in_the_envelope(open_plan):
    plan = open_plan[0]
    k = 10
    pose = plan.steps[k].object
    # a small pillar right at a vertex of the object at step k
    vx, vy = to_world(pose, plan.scene.object.array())[2]
    from plans.scene import Polygon

    pillar = Polygon(
        "pillar",
        (
            (vx - 0.02, vy - 0.02),
            (vx + 0.02, vy - 0.02),
            (vx + 0.02, vy + 0.02),
            (vx - 0.02, vy + 0.02),
        ),
    )
    bad = dataclasses.replace(plan, scene=dataclasses.replace(plan.scene, obstacles=(pillar,)))
    cert = verify_plan(bad)
    assert not cert.certified and cert.first_failure <= k


def test_plan_cli_writes_a_loadable_plan_and_prints_the_documented_json(tmp_path):
    out = tmp_path / "open.yaml"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "runtime.cli",
            "plan",
            str(SCENES / "open.yaml"),
            "-o",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert set(data) == {
        "steps",
        "step_kinds",
        "path_length_m",
        "efficiency_m_per_step",
        "radius_m",
        "timings_s",
        "attempts",
        "margin_m",
    }
    assert len(data["attempts"]) == 1 and data["margin_m"] == 0.01  # planned at the first try
    assert set(data["timings_s"]) == {"micads", "modified_object", "path", "algorithm1"}
    plan = load_plan(out)
    assert len(plan.steps) == data["steps"]  # every step, as every command counts them
    assert sum(s.kind == "push" for s in plan.steps) == data["step_kinds"]["push"]


def test_verify_cli_exit_codes(tmp_path):
    good = ROOT / "plans" / "examples" / "open.yaml"
    assert (
        subprocess.run(
            [sys.executable, "-m", "runtime.cli", "verify", str(good), "--json"],
            capture_output=True,
            text=True,
        ).returncode
        == 0
    )
    broken = tmp_path / "broken.yaml"
    broken.write_text(good.read_text().replace("margin_m: 0.01", "margin_m: -1"))
    proc = subprocess.run(
        [sys.executable, "-m", "runtime.cli", "verify", str(broken)], capture_output=True, text=True
    )
    assert (
        proc.returncode == 2
        and "margin_m" in proc.stderr
        and len(proc.stderr.strip().splitlines()) == 1
    )


def test_plan_cli_exits_3_when_no_path_exists(tmp_path):
    scene = (
        (SCENES / "corridor.yaml")
        .read_text()
        .replace("[4.0, 3.0], [6.0, 3.0]", "[4.0, 1.6], [6.0, 1.6]")
    )
    f = tmp_path / "closed.yaml"
    f.write_text(scene)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "runtime.cli",
            "plan",
            str(f),
            "-o",
            str(tmp_path / "p.yaml"),
            "--time-limit",
            "0.5",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 3, proc.stderr
    assert not (tmp_path / "p.yaml").exists()


def test_minkowski_sum_of_convex_and_general_forms_agree_with_sampling():
    from shapely.geometry import Point
    from shapely.geometry import Polygon as SPolygon

    from plans.verify import minkowski_convex

    square = SPolygon([(0, 0), (1, 0), (1, 1), (0, 1)])
    tri = np.array([[0.0, 0.0], [0.3, 0.0], [0.0, 0.2]])
    a = minkowski_convex(square, tri, poly_is_convex=True)
    b = minkowski_convex(square, tri)
    assert a.symmetric_difference(b).area < 1e-12
    rng = np.random.default_rng(0)
    for _ in range(300):  # sums of random points of each lie in the sum
        s = rng.uniform(0, 1, 2)
        w = rng.dirichlet([1, 1, 1]) @ tri
        assert a.buffer(1e-12).covers(Point(s + w))
    assert not a.covers(Point(1.31, 0.0)) and not a.covers(Point(-0.01, 0.5))


def test_certificate_checks_the_approach_through_obstacles():
    plan = load_plan(ROOT / "plans" / "examples" / "lab.yaml")
    n = sum(s.kind == "approach" for s in plan.steps)
    assert n >= 2  # lab has robots_start: the robots drive to the object first
    first = plan.steps[0]
    pillar = plan.scene.obstacles[0]
    cx = float(np.mean([p[0] for p in pillar.vertices]))
    cy = float(np.mean([p[1] for p in pillar.vertices]))
    # teleport robot 0's first approach target into the first pillar
    s1 = plan.steps[1]
    bad1 = dataclasses.replace(s1, robots=((cx, cy), s1.robots[1], s1.robots[2]))
    bad = dataclasses.replace(plan, steps=(first, bad1) + plan.steps[2 : n + 1])
    cert = verify_plan(bad)
    assert not cert.certified and cert.first_failure == 1 and "approach" in cert.reason
