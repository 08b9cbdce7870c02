"""The final grasp, closed by the executive through the real driver on simulated Scouts (physics),
and its settle (runtime/execution/grasp_settle.py): the closing removes a position error the object
carries inside the final cage; the settle turns a rotation the closing jams on back toward the
goal (in the direction the plan predicts, or, predicted wrong, the other way once the robots are
pushed back), never leaves it worse, keeps every robot at its contact, and is skipped with an
event when it cannot be certified.

Each test runs a three-step plan on the open scene: the robots stand where the last push step
leaves them (g_i + margin n_i, the point of the shrunk disc nearest edge i: steps 0 and 1), then
the grasp (g_i). The simulated object is placed off its goal pose by the given error, inside the
cage, before the robots start; the test reads the simulator's truth (at rest) when the settle
begins and when the run has ended.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import runtime.execution.executive as executive_module
import runtime.execution.grasp_geometry as grasp_geometry
import runtime.execution.grasp_settle as grasp_settle
from plans.geometry import to_world
from plans.micad import compute_micads
from plans.plan import Plan, Step, save_plan
from plans.scene import load_scene
from runtime.config import default_fleet
from runtime.session import RunHooks, RunRequest, SimSettings, run_plan, wait_for_rest

ROOT = Path(__file__).resolve().parents[2]
GOAL = (3.0, 2.0, 0.3)
MARGIN_M = 0.01
#: Simulated seconds per wall second. Paced rather than as fast as it goes: the settle's press-
#: turns must start and stop together, and an unpaced simulator runs ahead of the executive by
#: a different amount on every machine load.
SPEED = 10.0
#: How far (m) the settle may leave a robot farther from its contact than the closing did: a
#: jammed object turning under the robots' press-turns drags them along their edges a little,
#: their tyres' sideways grip (drivers/sim/world.py) notwithstanding (benchmarks/grasp.py: up to
#: 3.4 mm along the edge over 12 full runs).
SETTLE_DRAG_M = 0.005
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


@dataclasses.dataclass
class Grasp:
    """What one run of the grasp plan did: the plan, its summary, the simulator's truth when the
    settle began (None: no settle ran) and at the end, the settle's events."""

    plan: Plan
    summary: dict
    before: object
    after: object
    events: list[tuple[str, dict]]

    def texts(self, kind: str = grasp_settle.SETTLE) -> list[str]:
        return [text for text, fields in self.events if fields.get("kind") == kind]


def close_grasp(
    tmp_path: Path,
    object_error,
    *,
    prior: int | None = None,
    fleet=None,
    closed_loop: bool = False,
) -> Grasp:
    """Run the grasp plan with the simulated object placed at GOAL + `object_error` (dx_m, dy_m,
    dtheta_rad) before the robots start. `prior`: the rotation's sign the settle is told the plan
    predicts (None: what the plan predicts, nothing for this plan). `closed_loop`: with the open
    scene's simulated cameras and the localizer (else odometry only)."""
    plan = grasp_plan(tmp_path / "grasp.yaml")
    held: dict = {"events": []}
    settle = executive_module.settle_grasp

    def place(executive, sim) -> None:
        def move() -> None:  # on the simulator's thread, between physics steps
            body = sim.world.object_body
            body.position = (GOAL[0] + object_error[0], GOAL[1] + object_error[1])
            body.angle = GOAL[2] + object_error[2]
            body.velocity, body.angular_velocity = (0.0, 0.0), 0.0

        sim._call(move)  # the fleet's own hook for changing the world while it runs (cut_link)
        held["sim"] = sim

    async def watched(plan_, links, beliefs, gate, log_event):
        held["before"] = await _at_rest(held["sim"])

        def log(text, **fields):
            held["events"].append((text, fields))
            log_event(text, **fields)

        return await settle(plan_, links, beliefs, gate, log)

    mp = pytest.MonkeyPatch()
    mp.setattr(executive_module, "settle_grasp", watched)
    if prior is not None:
        mp.setattr(grasp_settle, "lag_sign", lambda plan_: prior)
    try:
        outcome = run_plan(
            RunRequest(
                plan.source,
                runs_dir=tmp_path / "runs",
                fleet=fleet,
                closed_loop=closed_loop,
                sim=SimSettings(speed=SPEED),
                hooks=RunHooks(on_started=place),
            )
        )
    finally:
        mp.undo()
    assert outcome.summary["state"] == "completed", outcome.summary
    assert outcome.summary["guarantee_held"] is True
    after = wait_for_rest(held["sim"])
    return Grasp(plan, outcome.summary, held.get("before"), after, held["events"])


async def _at_rest(sim, still_s: float = 0.2, tolerance: float = 1e-4):
    """The simulator's truth once nothing has moved for `still_s` of simulated time (waiting
    on the event loop: the executive's robots keep being polled)."""
    ref = sim.ground_truth()
    for _ in range(500):
        await asyncio.sleep(0.01)
        now = sim.ground_truth()
        if now.sim_time_s - ref.sim_time_s >= still_s:
            moved = [(ref.object_pose, now.object_pose)]
            moved += list(zip(ref.robot_poses, now.robot_poses))
            if all(abs(p[k] - q[k]) <= tolerance for p, q in moved for k in range(3)):
                return now
            ref = now
    return sim.ground_truth()


def angle_error_rad(pose) -> float:
    return math.remainder(pose[2] - GOAL[2], 2.0 * math.pi)


def contact_offsets_m(plan: Plan, robot_poses) -> np.ndarray:
    """Each robot's distance (m) from its contact g_i."""
    g = np.asarray(plan.steps[-1].robots)
    return np.hypot(*(np.array([p[:2] for p in robot_poses]) - g).T)


def assert_robots_at_contacts_inside_discs(plan: Plan, robot_poses) -> None:
    r = plan.micads.radius_m
    centres = to_world(GOAL, np.asarray(plan.micads.centers))
    for i, ((x, y, _), (gx, gy), (cx, cy)) in enumerate(
        zip(robot_poses, plan.steps[-1].robots, centres)
    ):
        assert math.hypot(x - gx, y - gy) <= plan.margin_m, f"robot {i} not at its contact"
        assert math.hypot(x - cx, y - cy) <= r + DISC_TOLERANCE_M, f"robot {i} outside its disc"


def test_closing_removes_a_position_error_the_object_carries_inside_the_cage(tmp_path):
    run = close_grasp(tmp_path, (0.005, -0.003, math.radians(1.0)))
    assert run.summary["sim"]["object_final_error_m"] <= 0.002
    assert abs(angle_error_rad(run.after.object_pose)) <= math.radians(1.5)
    assert_robots_at_contacts_inside_discs(run.plan, run.after.robot_poses)


@pytest.mark.parametrize("degrees", [6.0, -6.0, 10.0, -10.0])
def test_settle_turns_a_jammed_rotation_back_to_within_3_deg_and_never_worse(tmp_path, degrees):
    # the closing jams on this rotation (robot-object friction 0.36: drivers/sim/world.py); the
    # settle is told the sign the plan would predict (the object lags behind its last rotation)
    run = close_grasp(tmp_path, (0.0, 0.0, math.radians(degrees)), prior=1 if degrees > 0 else -1)
    before = angle_error_rad(run.before.object_pose)
    after = angle_error_rad(run.after.object_pose)
    assert abs(before) >= math.radians(3.0), "the closing removed the rotation by itself"
    assert abs(after) <= math.radians(3.0), run.texts()
    assert abs(after) <= abs(before), run.texts()
    assert run.summary["sim"]["object_final_error_m"] <= 0.01
    assert any("settle ended" in t for t in run.texts())
    # every robot at its contact, or (a 10 deg jam: the closing turning the object a little
    # drags a pressing robot along its edge, unseen by its odometry) not moved much farther
    offsets = contact_offsets_m(run.plan, run.after.robot_poses)
    closed = contact_offsets_m(run.plan, run.before.robot_poses)
    assert np.all(np.maximum(closed, run.plan.margin_m) + SETTLE_DRAG_M >= offsets), (
        offsets,
        closed,
    )
    if abs(degrees) < 8.0:
        assert np.all(offsets <= run.plan.margin_m), offsets


def test_in_closed_loop_the_settle_measures_the_gaps_from_every_robots_fix(tmp_path):
    # odometry reports 1/10 inch and has drifted over the closing's drive, while a few degrees
    # are a millimetre or two of mean gap: the rotation is told from fixes
    run = close_grasp(tmp_path, (0.0, 0.0, math.radians(6.0)), prior=1, closed_loop=True)
    assert run.summary["closed_loop"] is True
    measured = next(i for i, (t, _) in enumerate(run.events) if "mean contact gap" in t)
    fixed = [f for _, f in run.events[:measured] if f.get("kind") == "settle-fix"]
    assert sorted(f["robot_id"] for f in fixed if f["accepted"]) == sorted(default_fleet().ids)
    assert abs(angle_error_rad(run.after.object_pose)) <= math.radians(3.0), run.texts()


def test_settle_told_the_wrong_sign_turns_back_once_the_robots_are_pushed_back(tmp_path):
    run = close_grasp(tmp_path, (0.0, 0.0, math.radians(6.0)), prior=-1)
    before = angle_error_rad(run.before.object_pose)
    after = angle_error_rad(run.after.object_pose)
    assert any("pushed back: reversing" in t for t in run.texts())
    assert abs(after) <= math.radians(3.0)
    assert abs(after) <= abs(before)
    assert np.all(contact_offsets_m(run.plan, run.after.robot_poses) <= run.plan.margin_m)


def test_settle_that_cannot_be_certified_is_skipped_with_an_event(tmp_path):
    # 2 mm of disc growth per step: the grasp still fits its 10 mm contact slack, the
    # settle's first press does not; nothing of it is driven and the run completes
    fleet = default_fleet()
    robots = tuple(
        dataclasses.replace(r, odometry=dataclasses.replace(r.odometry, growth_per_step_m=0.002))
        for r in fleet.robots
    )
    run = close_grasp(
        tmp_path, (0.0, 0.0, math.radians(6.0)), fleet=dataclasses.replace(fleet, robots=robots)
    )
    ended = [t for t in run.texts() if "settle ended" in t]
    assert ended and "cannot be certified" in ended[0] and "not driven" in ended[0]
    assert not run.texts("settle-check")
    # nothing moved: the robots and the object stand where the closing left them
    for p, q in zip(run.before.robot_poses, run.after.robot_poses):
        assert math.hypot(p[0] - q[0], p[1] - q[1]) <= 0.0005
    assert abs(
        angle_error_rad(run.after.object_pose) - angle_error_rad(run.before.object_pose)
    ) <= (math.radians(0.1))


def _robots_touching(plan: Plan, shift, theta_rad: float) -> np.ndarray:
    """Where the robots closing along their normals touch the grown edges of the goal object
    turned by `theta_rad` about the normal point and shifted by `shift` (m)."""
    geom = grasp_geometry.grasp_geometry(plan)
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    u_turned = geom.normals @ np.array([[c, s], [-s, c]])
    t = np.asarray(shift, dtype=float)
    # (rho_i + s_i) u_i . u_i' - u_i' . t = rho_i along the normal line through g_i
    gaps = (geom.rho_m * (1.0 - c) + u_turned @ t) / c
    return geom.contacts + gaps[:, None] * geom.normals


@pytest.mark.parametrize("shift", [(0.0, 0.0), (0.004, -0.002)])
def test_mean_gap_tells_the_rotation_about_the_normal_point_whatever_the_shift(tmp_path, shift):
    plan = grasp_plan(tmp_path / "grasp.yaml")
    geom = grasp_geometry.grasp_geometry(plan)
    for deg in (-10.0, -3.0, 4.0, 8.0):
        theta = math.radians(deg)
        s = grasp_geometry.mean_gap_m(geom, _robots_touching(plan, shift, theta))
        assert s == pytest.approx(float(grasp_geometry.gap_of_rotation_m(geom, theta)), abs=1e-9)
        assert grasp_geometry.rotation_of_gap_rad(geom, s) == pytest.approx(abs(theta), abs=1e-7)


def test_fit_finds_the_rotations_sign_from_a_stage_that_turned_it(tmp_path):
    geom = grasp_geometry.grasp_geometry(grasp_plan(tmp_path / "grasp.yaml"))
    for theta0, turned in ((0.1, -0.06), (-0.1, -0.06), (0.05, 0.08)):
        offset = 0.0013  # the believed positions' own error shifts every gap alike
        gaps = [
            float(grasp_geometry.gap_of_rotation_m(geom, theta0 + d)) + offset
            for d in (0.0, turned)
        ]
        fit, c, rms = grasp_geometry.fit_rotation(geom, gaps, [0.0, turned])
        assert fit == pytest.approx(theta0, abs=1e-4)
        assert c == pytest.approx(offset, abs=1e-6)


def test_robot_turns_of_the_same_sense_as_the_error_turn_the_object_back(tmp_path):
    geom = grasp_geometry.grasp_geometry(grasp_plan(tmp_path / "grasp.yaml"))
    turns = grasp_geometry.robot_turns_rad(geom, -0.05)  # to remove +0.05 rad
    assert np.all(turns > 0)  # counter-clockwise robots turn the object clockwise
    assert turns == pytest.approx(geom.edge_distance_m * 0.05 / geom.robot_radius_m)
    assert grasp_geometry.object_turn_rad(geom, turns) == pytest.approx(-0.05)


def test_the_predicted_lag_is_against_the_plans_last_rotation():
    from plans.plan import load_plan

    examples = ROOT / "plans" / "examples"
    # the lab plan ends turning clockwise, the open plan counter-clockwise, the corridor not
    assert grasp_geometry.lag_sign(load_plan(examples / "lab.yaml")) == 1
    assert grasp_geometry.lag_sign(load_plan(examples / "open.yaml")) == -1
    assert grasp_geometry.lag_sign(load_plan(examples / "corridor.yaml")) == 0
