"""The final grasp, closed by the executive through the real driver on simulated Scouts (physics):
it removes a position error the object carries inside the final cage, it never turns the object
further from its goal, and every robot ends inside its capture disc at its contact.

Each test runs a three-step plan on the open scene: the robots stand where the last push step
leaves them (g_i + margin n_i, the point of the shrunk disc nearest edge i: steps 0 and 1), then
the grasp (g_i). The simulated object is placed off its goal pose by the given error, inside the cage, before
the robots start.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from plans.geometry import to_world
from plans.micad import compute_micads
from plans.plan import Plan, Step, save_plan
from plans.scene import load_scene
from runtime.commands.run import execute_plan

ROOT = Path(__file__).resolve().parents[2]
GOAL = (3.0, 2.0, 0.3)
MARGIN_M = 0.01
#: A robot at the contact may stand this far outside its disc (plans/slack.py: r - sqrt(r^2 - e^2)
#: for an along-edge error e <= margin) plus the odometry's wire tick of slack in the stall.
DISC_TOLERANCE_M = 0.001


def grasp_plan(path: Path) -> Plan:
    """Plan for the object at GOAL: robots at g_i + margin n_i (steps 0, 1), then the grasp g_i."""
    sc = load_scene(ROOT / "plans" / "scenes" / "open.yaml")
    sc = dataclasses.replace(sc, start=GOAL, goal=GOAL, robots_start=None)
    m = compute_micads(sc.object.array(), sc.robot_radius_m)
    g = np.asarray(to_world(GOAL, np.asarray(m.contacts)))
    c = np.asarray(to_world(GOAL, np.asarray(m.centers)))
    n = (c - g) / np.linalg.norm(c - g, axis=1)[:, None]
    stand = g + MARGIN_M * n

    def pts(a) -> tuple:
        return tuple(tuple(float(v) for v in p) for p in a)

    plan = Plan(
        scene=sc,
        micads=m,
        margin_m=MARGIN_M,
        path=(GOAL, GOAL),
        steps=(
            Step(0.0, GOAL, pts(stand), "approach"),
            Step(1.0, GOAL, pts(stand), "push"),
            Step(1.0, GOAL, pts(g), "grasp"),
        ),
        planner={"version": "test", "seed": 0, "created": "2026-01-01T00:00:00+00:00"},
    )
    return save_plan(plan, path)


def close_grasp(tmp_path: Path, object_error):
    """Run the grasp plan with the simulated object placed at GOAL + `object_error` (dx_m, dy_m,
    dtheta_rad) before the robots start; (plan, summary, true object pose, true robot poses)."""
    plan = grasp_plan(tmp_path / "grasp.yaml")
    held = {}

    def place(executive, sim) -> None:
        def move() -> None:  # on the simulator's thread, between physics steps
            body = sim.world.object_body
            body.position = (GOAL[0] + object_error[0], GOAL[1] + object_error[1])
            body.angle = GOAL[2] + object_error[2]
            body.velocity, body.angular_velocity = (0.0, 0.0), 0.0

        sim._call(move)  # the fleet's own hook for changing the world while it runs (cut_link)
        held["sim"] = sim

    outcome = execute_plan(plan.source, speed=None, runs_dir=tmp_path / "runs", on_started=place)
    assert outcome.summary["state"] == "completed", outcome.summary
    assert outcome.summary["guarantee_held"] is True
    from runtime.commands.run import wait_for_rest

    truth = wait_for_rest(held["sim"])
    return plan, outcome.summary, truth.object_pose, truth.robot_poses


def angle_error_rad(pose) -> float:
    return math.remainder(pose[2] - GOAL[2], 2.0 * math.pi)


def assert_robots_at_contacts_inside_discs(plan: Plan, robot_poses) -> None:
    r = plan.micads.radius_m
    centres = to_world(GOAL, np.asarray(plan.micads.centers))
    for i, ((x, y, _), (gx, gy), (cx, cy)) in enumerate(
        zip(robot_poses, plan.steps[-1].robots, centres)
    ):
        assert math.hypot(x - gx, y - gy) <= plan.margin_m, f"robot {i} not at its contact"
        assert math.hypot(x - cx, y - cy) <= r + DISC_TOLERANCE_M, f"robot {i} outside its disc"


def test_closing_removes_a_position_error_the_object_carries_inside_the_cage(tmp_path):
    plan, summary, obj, robots = close_grasp(tmp_path, (0.005, -0.003, math.radians(1.0)))
    assert summary["sim"]["object_final_error_m"] <= 0.002
    assert abs(angle_error_rad(obj)) <= math.radians(1.5)
    assert_robots_at_contacts_inside_discs(plan, robots)


@pytest.mark.parametrize("degrees", [-6.0, 6.0])
def test_closing_never_turns_a_rotated_object_further_from_its_goal(tmp_path, degrees):
    # With robot-object friction 0.36 the closing does not remove a rotation this small (it jams:
    # benchmarks/grasp.py, drivers/sim/world.py) but it must not make it worse, nor leave the cage.
    plan, _summary, obj, robots = close_grasp(tmp_path, (0.0, 0.0, math.radians(degrees)))
    err = angle_error_rad(obj)
    assert abs(err) <= abs(math.radians(degrees)) + math.radians(0.3)
    assert_robots_at_contacts_inside_discs(plan, robots)
