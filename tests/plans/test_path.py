"""The object path: collision-free at every pose, reproducible, and honest about failure."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from shapely import affinity
from shapely.geometry import box

from plans.modified import modified_object
from plans.path import (
    FreeSpaceChecker,
    ObjectPath,
    PlanningError,
    plan_object_path,
    rotation_radius_m,
)
from plans.scene import load_scene
from runtime.cli import exit_status

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "plans" / "scenes"


@pytest.fixture(scope="module")
def lab():
    return load_scene(SCENES / "lab.yaml")


@pytest.fixture(scope="module")
def lab_grown(lab):
    return modified_object(lab, None, clearance_m=0.05, form="grown")


@pytest.fixture(scope="module")
def lab_path(lab, lab_grown):
    return plan_object_path(lab, lab_grown, seed=0)


def collides(scene, shape, pose) -> str | None:
    """Independent of plans.path: shapely's own affine placement and predicates."""
    placed = affinity.translate(
        affinity.rotate(shape, pose[2], origin=(0, 0), use_radians=True), pose[0], pose[1]
    )
    if not box(*scene.workspace).covers(placed):
        return "workspace"
    for o in scene.obstacles:
        if placed.intersects(o.shape()):
            return o.name
    return None


def dense_params(path: ObjectPath, step_m: float) -> np.ndarray:
    """Parameters so fine that no point of the modified object moves more than ~step_m between them."""
    ts = [path.params]
    for i in range(len(path.params) - 1):
        a, b = path.waypoints[i], path.waypoints[i + 1]
        n = int(math.ceil((math.hypot(*(b[:2] - a[:2])) + 1.5 * abs(b[2] - a[2])) / step_m)) + 1
        ts.append(np.linspace(path.params[i], path.params[i + 1], n))
    return np.unique(np.concatenate(ts))


def test_lab_path_runs_from_start_to_goal(lab, lab_path):
    np.testing.assert_array_equal(lab_path.pose(0.0), lab.start)
    end = lab_path.pose(1.0)
    np.testing.assert_allclose(end[:2], lab.goal[:2], atol=1e-12)
    turns = (end[2] - lab.goal[2]) / (2 * math.pi)
    assert abs(turns - round(turns)) < 1e-12
    assert abs(end[2] - lab.start[2]) <= math.pi + 1e-12  # the short way round


def test_every_interpolated_lab_pose_is_collision_free(lab, lab_grown, lab_path):
    ts = dense_params(lab_path, 0.01)
    assert len(ts) > 1000
    poses = lab_path.pose(ts)
    bad = [(t, what) for t, q in zip(ts, poses) if (what := collides(lab, lab_grown, q))]
    assert bad == []


def test_path_stays_clear_by_the_check_margin_at_every_waypoint(lab, lab_grown, lab_path):
    checker = FreeSpaceChecker(lab, lab_grown)
    assert np.all(checker.clearance_m(lab_path.waypoints) >= checker.margin_m)


def test_same_seed_gives_the_identical_path(lab, lab_grown, lab_path):
    again = plan_object_path(lab, lab_grown, seed=0)
    np.testing.assert_array_equal(again.waypoints, lab_path.waypoints)
    assert again.length_m == lab_path.length_m


def test_open_scene_takes_the_straight_segment():
    scene = load_scene(SCENES / "open.yaml")
    path = plan_object_path(scene, modified_object(scene, None, form="grown"))
    np.testing.assert_array_equal(path.waypoints, [scene.start, scene.goal])
    assert path.length_m == pytest.approx(3.0)
    r = rotation_radius_m(scene)
    assert path.metric_length_m == pytest.approx(math.hypot(3.0, r * scene.goal[2]))


def test_corridor_too_narrow_for_the_grown_object_raises_planning_error():
    # The doorway is 1.4 m wide; the trapezoid grown by 2 rho + eps is at least 1.5 m across.
    scene = load_scene(SCENES / "corridor.yaml")
    with pytest.raises(PlanningError, match=r"no collision-free path .* within 0.3 s") as info:
        plan_object_path(scene, modified_object(scene, None, form="grown"), time_limit_s=0.3)
    assert exit_status(info.value) == 3


def test_colliding_start_names_the_obstacle(lab, lab_grown):
    scene = dataclasses.replace(lab, start=(4.0, 2.3, 0.0))
    with pytest.raises(PlanningError, match=r"at the start .* collides with obstacle 'pillar-1'"):
        plan_object_path(scene, lab_grown)


def test_goal_against_the_wall_is_reported(lab, lab_grown):
    scene = dataclasses.replace(lab, goal=(0.3, 4.0, 0.0))
    with pytest.raises(PlanningError, match=r"at the goal .* sticks out of the workspace"):
        plan_object_path(scene, lab_grown)


def test_certified_motion_check_never_accepts_a_colliding_segment(lab, lab_grown):
    checker = FreeSpaceChecker(lab, lab_grown)
    rng = np.random.default_rng(7)
    accepted = 0
    for _ in range(100):
        # Segments that start next to a pillar or chair and head anywhere nearby.
        o = lab.obstacles[rng.integers(len(lab.obstacles))].array().mean(axis=0)
        a = np.array([*(o + rng.uniform(-1.6, 1.6, 2)), rng.uniform(-math.pi, math.pi)])
        b = a + np.array([*rng.uniform(-1.0, 1.0, 2), rng.uniform(-1.5, 1.5)])
        if not checker.motion_is_valid(a, b):
            continue
        accepted += 1
        f = np.linspace(0.0, 1.0, 300)
        assert all(collides(lab, lab_grown, a + fi * (b - a)) is None for fi in f)
    assert accepted >= 10  # the check is not vacuous


def test_pose_is_linear_in_metric_arc_length():
    r = 0.5
    path = ObjectPath.from_waypoints([(0, 0, 0), (3, 0, 0), (3, 0, 8.0)], rotation_radius_m=r)
    # Segment metric lengths 3 and r * 8 = 4: the corner sits at t = 3/7.
    np.testing.assert_allclose(path.params, [0, 3 / 7, 1])
    assert path.length_m == 3.0 and path.metric_length_m == 7.0
    np.testing.assert_allclose(path.pose(3 / 7), (3, 0, 0))
    np.testing.assert_allclose(path.pose(5 / 7), (3, 0, 4.0))  # theta stays unwrapped past 2 pi
    ts = np.array([[0.0, 0.25], [0.5, 1.0]])
    many = path.pose(ts)
    assert many.shape == (2, 2, 3)
    for t, q in zip(ts.ravel(), many.reshape(-1, 3)):
        np.testing.assert_array_equal(path.pose(float(t)), q)


def test_pose_rejects_parameters_outside_zero_one():
    path = ObjectPath.from_waypoints([(0, 0, 0), (1, 0, 0)], 1.0)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        path.pose(1.5)


def test_path_arrays_are_read_only(lab_path):
    with pytest.raises(ValueError):
        lab_path.waypoints[0, 0] = 1.0


def test_planning_in_a_fresh_interpreter_prints_nothing_at_exit():
    code = (
        "from plans.scene import load_scene; from plans.modified import modified_object; "
        "from plans.path import plan_object_path; s = load_scene('plans/scenes/lab.yaml'); "
        "plan_object_path(s, modified_object(s, None, form='grown'), seed=2)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout == "" and out.stderr == ""
