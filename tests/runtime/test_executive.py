"""The fleet executive on simulated Scouts (real driver, loopback TCP, physics): runs complete, record
what happened, pause past the hard cap, stop everything when a robot is lost, take localizer fixes."""

from __future__ import annotations

import copy
import dataclasses
import math
import statistics
import threading
from pathlib import Path

import numpy as np
import pytest

from plans.fields import parse_yaml
from plans.geometry import to_world
from plans.micad import compute_micads
from plans.path import ObjectPath, rotation_radius_m
from plans.plan import Plan, Step, save_plan
from plans.scene import load_scene
from runtime.cli import run_status
from runtime.config import DEFAULT_FLEET_YAML, fleet_from_dict
from runtime.execution.gating import POSE_ROUNDING_M
from runtime.localization.localizer import Fix
from runtime.records.journal import read_journal
from runtime.records.review import read_rows, review_recording
from runtime.session import RunHooks, RunRequest, SimSettings, run_plan
from tests.tools.raw_request import request_once

ROOT = Path(__file__).resolve().parents[2]
IDS = ("scout-1", "scout-2", "scout-3")


def push_plan(path: Path, *, dx_m: float = 0.5, n_push: int = 3, scene: str = "open") -> Plan:
    """A short plan on a shipped scene: the object is pushed `dx_m` along +x. The robots stand at the
    grasp g(0), go to the MICaD centres at each push step and close the grasp g(1) at the end.

    Its push steps are longer than the discs allow (targets outside the previous step's discs), so
    it cannot be certified: the tests of the executive's mechanics run it with
    `no_guarantee=True` (tests/runtime/test_guarantee.py tests the guarantee on certified plans)."""
    sc = load_scene(ROOT / "plans" / "scenes" / f"{scene}.yaml")
    goal = (sc.start[0] + dx_m, sc.start[1], sc.start[2])
    sc = dataclasses.replace(sc, goal=goal, robots_start=None)
    m = compute_micads(sc.object.array(), sc.robot_radius_m)
    p = ObjectPath.from_waypoints([sc.start, goal], rotation_radius_m(sc))

    def at(t: float, points) -> tuple:
        return tuple(tuple(float(v) for v in w) for w in to_world(p.pose(t), np.asarray(points)))

    steps = [Step(0.0, tuple(map(float, p.pose(0.0))), at(0.0, m.contacts), "approach")]
    steps += [
        Step(float(t), tuple(map(float, p.pose(t))), at(t, m.centers), "push")
        for t in np.linspace(0.0, 1.0, n_push + 1)[1:-1]
    ]
    steps.append(Step(1.0, tuple(map(float, p.pose(1.0))), at(1.0, m.contacts), "grasp"))
    plan = Plan(
        scene=sc,
        micads=m,
        margin_m=0.01,
        path=(tuple(sc.start), goal),
        steps=tuple(steps),
        planner={
            "version": "test",
            "seed": 0,
            "created": "2026-01-01T00:00:00+00:00",
            "timings_s": {},
        },
    )
    return save_plan(plan, path)


def run_uncertified(plan: Plan, runs_dir: Path, *, speed: float | None = None, **request):
    """`plan` (a `push_plan`: not certified, so `no_guarantee=True`) on the in-process simulator
    at `speed` (None: as fast as it goes), the other RunRequest fields from `request`."""
    return run_plan(
        RunRequest(
            plan.source,
            runs_dir=runs_dir,
            no_guarantee=True,
            sim=SimSettings(speed=speed),
            **request,
        )
    )


def make_fleet(**sections):
    """The default (simulated) fleet with some sections overridden, e.g. gating={"hard_cap_m": 0.02}."""
    data = parse_yaml(DEFAULT_FLEET_YAML, "<test>", ValueError)
    for key, values in sections.items():
        data[key] = {**(data.get(key) or {}), **values}
    return fleet_from_dict(copy.deepcopy(data), "<test fleet>")


#: How near its target the odometry may say a robot ended a step of `push_plan`: its position
#: loop reaches a free target within two 2.54 mm ticks (most do: see the median below), but
#: this plan is not certified and its robots press on the object at once; when the simulator
#: is starved of CPU their motions start apart in simulated time, and the object one pushes
#: shoves another past its target (CI: 10.9 mm at a push step) or stops it short at the
#: closing grasp (7.1 mm). The ground truth test's bound.
ARRIVED_WITHIN_M = 0.02


def rows_of(rows, entity):
    return [r for r in rows if r.entity == entity]


class Captured:
    """`on_started` hook that keeps the simulated fleet and executive for later inspection."""

    def __init__(self, then=None):
        self.sim = None
        self.executive = None
        self.then = then

    def __call__(self, executive, sim):
        self.executive, self.sim = executive, sim
        if self.then is not None:
            self.then(executive, sim)


@pytest.fixture(scope="module")
def completed_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("completed")
    plan = push_plan(tmp / "push.yaml")
    cap = Captured()
    # 20x, not as fast as it goes: free-running on a loaded machine, scout-2 ended step 1 now and
    # then 13 mm past its target (1 of 6 runs beside two busy loops; 0 of 4 at 20x)
    outcome = run_uncertified(plan, tmp / "runs", speed=20.0, hooks=RunHooks(on_started=cap))
    return plan, outcome, cap.sim


def test_short_simulated_run_completes_and_the_robots_end_at_the_last_targets(completed_run):
    plan, outcome, sim = completed_run
    assert run_status(outcome.result) == 0
    assert outcome.summary["state"] == "completed"
    assert outcome.summary["steps_done"] == outcome.summary["steps"] == len(plan.steps)
    truth = sim.ground_truth()
    for (tx, ty), (x, y, _) in zip(plan.steps[-1].robots, truth.robot_poses):
        assert math.hypot(x - tx, y - ty) < 0.02
    # the object was really pushed to the goal (ground truth, not the executive's belief)
    assert outcome.summary["sim"]["object_final_error_m"] < 0.03
    assert set(outcome.summary) == {
        "state",
        "steps_done",
        "steps",
        "step_kinds",
        "duration_s",
        "run_dir",
        "rrd",
        "max_disc_radius_m",
        "closed_loop",
        "guarantee_held",
        "fixes",
        "smallest_slack_margin_m",
        "no_guarantee",
        "uncertified_steps",
        "sim",
        "plan",
    }
    assert outcome.summary["closed_loop"] is False  # the request's default: no localizer
    # the plan cannot be certified: it was run with --no-guarantee, and the run says so
    assert outcome.summary["no_guarantee"] is True and outcome.summary["guarantee_held"] is False
    assert outcome.summary["uncertified_steps"]


def test_journal_holds_every_step_once_with_beliefs_near_the_targets(completed_run):
    plan, outcome, _ = completed_run
    contents = read_journal(outcome.run_dir)
    assert [s.step for s in contents.steps] == list(range(len(plan.steps)))
    assert contents.in_progress is None
    off = [
        math.hypot(b.x_m - tx, b.y_m - ty)
        for record, step in zip(contents.steps, plan.steps)
        for b, (tx, ty) in zip(record.beliefs, step.robots)
    ]
    assert max(off) < ARRIVED_WITHIN_M
    assert statistics.median(off) < 0.006  # most reach their targets within two ticks
    radii = [b.radius_m for b in contents.steps[-1].beliefs]
    assert max(radii) == pytest.approx(outcome.summary["max_disc_radius_m"], abs=1e-6)
    assert all(r > 0 for r in radii)  # the discs grew with the path driven


def test_recording_has_plan_beliefs_discs_targets_traffic_states_and_ground_truth(completed_run):
    plan, outcome, _ = completed_run
    rows, props, truncated = read_rows(outcome.rrd)
    assert not truncated
    entities = {r.entity for r in rows}
    for rid in IDS:
        for e in (
            f"world/robots/{rid}/believed",
            f"world/robots/{rid}/target",
            f"robots/{rid}/commands",
            f"robots/{rid}/replies",
            f"plots/disc_radius/{rid}",
            f"sim/robots/{rid}",
        ):
            assert e in entities, e
    for e in (
        "world/plan/path",
        "world/plan/micads",
        "world/object/nominal",
        "world/workspace",
        "events",
        "state",
        "plots/progress",
        "sim/object",
        "summary",
    ):
        assert e in entities, e
    assert props["micad"]["plan_hash"] == plan.hash

    last = len(plan.steps) - 1
    for i, rid in enumerate(IDS):
        target = [r for r in rows_of(rows, f"world/robots/{rid}/target") if r.step == last][-1]
        assert (target.values["x_m"], target.values["y_m"]) == pytest.approx(
            plan.steps[last].robots[i]
        )
        believed = rows_of(rows, f"world/robots/{rid}/believed")
        assert len(believed) > 3 * len(plan.steps)  # per state update, not only per step
        end = believed[-1].values
        assert (
            math.hypot(
                end["x_m"] - plan.steps[last].robots[i][0],
                end["y_m"] - plan.steps[last].robots[i][1],
            )
            < ARRIVED_WITHIN_M
        )
        commands = [r.values["TextLog:text"] for r in rows_of(rows, f"robots/{rid}/commands")]
        assert any(c.startswith("conf_tm(") for c in commands) and any(
            c.startswith("dp(") for c in commands
        )
        assert any(c.startswith("pr(") for c in commands) and commands[-1].startswith("st()")
        assert "[01 " in commands[0]  # the real bytes: a packet starts with 0x01
        replies = rows_of(rows, f"robots/{rid}/replies")
        assert any(r.values.get("moving") is True for r in replies)
    nominal = [r for r in rows_of(rows, "world/object/nominal") if r.step == last][-1].values
    assert (nominal["x_m"], nominal["y_m"], nominal["theta_rad"]) == pytest.approx(
        plan.steps[last].object
    )
    progress = rows_of(rows, "plots/progress")
    assert progress[-1].values["steps_done"] == len(plan.steps)
    states = [
        r.values["to_state"] for r in rows_of(rows, "events") if r.values.get("kind") == "state"
    ]
    assert states == ["queued", "underway", "completed"]
    sim_object = rows_of(rows, "sim/object")[-1].values
    assert math.hypot(
        sim_object["x_m"] - plan.scene.goal[0], sim_object["y_m"] - plan.scene.goal[1]
    ) == pytest.approx(outcome.summary["sim"]["object_final_error_m"], abs=1e-5)
    rv = review_recording(outcome.rrd)
    assert rv.state == "completed" and rv.steps_done == len(plan.steps)
    assert rv.sim_final["object_final_error_m"] == outcome.summary["sim"]["object_final_error_m"]


def test_hard_cap_pauses_before_the_step_that_would_pass_it_even_without_the_guarantee(tmp_path):
    plan = push_plan(tmp_path / "push.yaml", dx_m=0.6, n_push=4)
    fleet = make_fleet(gating={"hard_cap_m": 0.012})
    outcome = run_uncertified(plan, tmp_path / "runs", fleet=fleet)
    assert run_status(outcome.result) == 1
    r = outcome.result
    assert r.state == "paused"
    assert "hard cap 0.0120 m" in r.reason and "resume" in r.reason
    contents = read_journal(outcome.run_dir)
    assert 0 < len(contents.steps) < len(plan.steps)
    # nothing past the cap was driven: every journalled disc is within it
    assert all(b.radius_m <= 0.012 for rec in contents.steps for b in rec.beliefs)
    assert contents.in_progress is None  # the refused step was never started
    rv = review_recording(outcome.rrd)
    assert rv.state == "paused"
    events = [row.values for row in read_rows(outcome.rrd)[0] if row.entity == "events"]
    assert any(v.get("kind") == "fix-pause" for v in events)


def test_lost_robot_stops_every_robot_and_fails_the_run(tmp_path):
    plan = push_plan(tmp_path / "push.yaml", dx_m=0.6, n_push=4)
    fleet = make_fleet(timeouts={"reply_s": 0.3, "heartbeat_s": 0.1, "watchdog_s": 1})
    cut = CutLinkDuringStep(robot=1, step=2)
    outcome = run_uncertified(
        plan,
        tmp_path / "runs",
        speed=20.0,
        fleet=fleet,
        hooks=RunHooks(on_progress=cut.on_progress, on_started=cut),
    )
    r = outcome.result
    assert cut.done.is_set()
    assert r.state == "failed" and run_status(outcome.result) == 1
    assert r.reason.startswith("scout-2: ") and "all robots stopped" in r.reason
    assert r.steps_done == 2  # steps 0, 1 done; step 2 was under way
    rows = read_rows(outcome.rrd)[0]
    fault_at = [
        row.time_s for row in rows_of(rows, "events") if row.values.get("to_state") == "failed"
    ][0]
    for rid in ("scout-1", "scout-3"):  # the two still connected were told to stop at once
        sent = [
            row
            for row in rows_of(rows, f"robots/{rid}/commands")
            if row.values["TextLog:text"].startswith("st()")
        ]
        assert any(row.time_s <= fault_at for row in sent)
    truth = cut.sim.ground_truth()  # after the run: everything at rest (scout-2 by its watchdog)
    assert all(math.isfinite(v) for pose in truth.robot_poses for v in pose)
    assert cut.sim.scouts[0].base.moving is False and cut.sim.scouts[2].base.moving is False
    assert cut.sim.scouts[1].base.moving is False


def test_lost_robot_that_reconnects_within_the_wait_pauses_then_completes(tmp_path):
    plan = push_plan(tmp_path / "push.yaml", dx_m=0.6, n_push=4)
    fleet = make_fleet(timeouts={"reply_s": 0.3, "heartbeat_s": 0.1, "watchdog_s": 1})
    cut = CutLinkDuringStep(robot=1, step=2)
    outcome = run_uncertified(
        plan,
        tmp_path / "runs",
        speed=20.0,
        fleet=fleet,
        wait_reconnect_s=5.0,
        hooks=RunHooks(on_progress=cut.on_progress, on_started=cut),
    )
    assert cut.done.is_set()
    assert outcome.result.state == "completed", outcome.result.reason
    contents = read_journal(outcome.run_dir)
    assert [s.step for s in contents.steps] == list(range(len(plan.steps)))
    rows = read_rows(outcome.rrd)[0]
    changes = [
        (row.values["to_state"], row.values["reason"])
        for row in rows_of(rows, "events")
        if row.values.get("kind") == "state"
    ]
    assert [c[0] for c in changes] == ["queued", "underway", "paused", "underway", "completed"]
    assert "scout-2" in changes[2][1] and "reconnect" in changes[2][1]
    assert outcome.summary["sim"]["object_final_error_m"] < 0.05


class CutLinkDuringStep:
    """Drops robot `robot`'s link from the robot's side shortly after step `step` begins."""

    def __init__(self, robot: int, step: int, delay_s: float = 0.02):
        self.robot, self.step, self.delay_s = robot, step, delay_s
        self.sim = None
        self.done = threading.Event()

    def __call__(self, executive, sim):
        self.sim = sim

    def on_progress(self, done, steps, first, elapsed):
        if done == self.step and not self.done.is_set():  # step `done` is the next to begin

            def cut():
                self.sim.cut_link(self.robot)
                self.done.set()

            threading.Timer(self.delay_s, cut).start()


class TruthLocalizer:
    """A stand-in for the overhead cameras: the simulated robot's true pose, bound 5 mm, and a
    wrong answer (1 m off) for scout-3 at its first request, which must be rejected."""

    def __init__(self):
        self.sim = None
        self.asked: list[tuple[str, float]] = []
        self._fooled = False

    async def fix(self, robot_id, since_s):
        import time

        self.asked.append((robot_id, since_s))
        i = IDS.index(robot_id)
        x, y, th = self.sim.ground_truth().robot_poses[i]
        if robot_id == "scout-3" and not self._fooled:
            self._fooled = True
            x += 1.0
        return Fix(robot_id, x, y, th, 0.005, time.monotonic(), heading_bound_rad=0.001)


def test_localizer_fixes_inside_the_disc_are_taken_and_the_odometry_follows_them(tmp_path):
    plan = push_plan(tmp_path / "push.yaml", dx_m=0.6, n_push=4)
    loc = TruthLocalizer()
    fleet = make_fleet(gating={"budget_m": 0.004, "hard_cap_m": 0.1})

    def on_sim(plan, fleet, sim):  # the localizer factory: this one sees the simulator
        loc.sim = sim
        return loc

    hooks = RunHooks(localizer=on_sim)
    outcome = run_uncertified(plan, tmp_path / "runs", fleet=fleet, hooks=hooks)
    assert outcome.result.state == "completed"
    assert loc.asked
    rows = read_rows(outcome.rrd)[0]
    kinds = [row.values.get("kind") for row in rows_of(rows, "events")]
    assert "fix-accepted" in kinds and "fix-rejected" in kinds
    contents = read_journal(outcome.run_dir)
    fixes = [rec.extra["fixes"] for rec in contents.steps]
    assert any("rejected" in f["scout-3"] for f in fixes)
    # an accepted fix makes the disc the fix's bound (+ what dp's 1/10 inch rounding loses) and
    # redefines the robot's odometry (dp)
    accepted = [r.values for r in rows if r.entity.startswith("fixes/")]
    accepted = [v for v in accepted if v["status"] == "accepted"]
    after = pytest.approx(0.005 + POSE_ROUNDING_M)
    assert accepted and all(v["radius_after_m"] == after for v in accepted)
    rid = next(
        r.entity.split("/")[1]
        for r in rows
        if r.entity.startswith("fixes/") and r.values["status"] == "accepted"
    )
    dps = [
        row
        for row in rows_of(rows, f"robots/{rid}/commands")
        if row.values["TextLog:text"].startswith("dp(")
    ]
    assert len(dps) >= 2  # the origin at the start, then the fix
    rv = review_recording(outcome.rrd)
    assert len(rv.rejected_fixes) >= 1 and "outside the disc" in rv.rejected_fixes[0]["reason"]
    assert rv.fixes["accepted"] == len(accepted) and rv.fixes["rejected"] >= 1


def test_fleet_of_socket_urls_is_driven_as_hardware_without_a_simulator_of_its_own(tmp_path):
    """A fleet file naming socket:// robots (here simulated Scouts served by this test, as
    `micad sim` or `micad scout-bridge` would) is driven as real robots: no in-process simulator,
    no `sim` section, the recording where --rrd says."""
    from drivers.sim.fleet import SimulatedFleet

    plan = push_plan(tmp_path / "push.yaml", dx_m=0.3, n_push=2)
    with SimulatedFleet(plan.scene, [tuple(p) for p in plan.steps[0].robots], speed=None) as robots:
        fleet_file = tmp_path / "fleet.yaml"
        fleet_file.write_text(
            "format: micad-fleet/1\nrobots:\n"
            + "".join(f"  - {{id: {rid}, url: '{url}'}}\n" for rid, url in zip(IDS, robots.urls))
        )
        rrd = tmp_path / "elsewhere" / "run.rrd"
        outcome = run_plan(
            RunRequest(
                plan.source,
                fleet_path=fleet_file,
                runs_dir=tmp_path / "runs",
                rrd=rrd,
                no_guarantee=True,
            )
        )
        truth = robots.ground_truth()
    assert outcome.result.state == "completed", outcome.result.reason
    assert "sim" not in outcome.summary and outcome.summary["rrd"] == str(rrd)
    assert rrd.is_file() and not (outcome.run_dir / "recording.rrd").exists()
    for (tx, ty), (x, y, _) in zip(plan.steps[-1].robots, truth.robot_poses):
        assert math.hypot(x - tx, y - ty) < 0.02
    entities = {r.entity for r in read_rows(rrd)[0]}
    assert not any(e.startswith("sim/") for e in entities)


def _stop_from_another_terminal(url: str) -> bytes:
    """st on a connection of its own, as `micad fleet stop` sends it: the robot's reply."""
    from drivers.scout.protocol import ST, frame_bytes

    return request_once(url, frame_bytes(ST))


def test_a_stop_from_another_terminal_between_two_steps_pauses_the_run_before_it_moves_again(
    tmp_path,
):
    """The stop lands while every robot stands (right after step 1 is journalled), so it cuts
    no motion short: the robot's listener refuses the next one, and the run pauses there."""
    plan = push_plan(tmp_path / "push.yaml")
    cap = Captured()
    replies = []

    def after_step(done, steps, first, elapsed_s):
        if done == 2 and not replies:
            replies.append(_stop_from_another_terminal(cap.sim.urls[1]))

    outcome = run_uncertified(
        plan, tmp_path / "runs", speed=20.0, hooks=RunHooks(on_started=cap, on_progress=after_step)
    )
    assert len(replies) == 1 and replies[0][3] == 9  # st answered on its own connection
    assert outcome.summary["state"] == "paused" and outcome.summary["steps_done"] == 2
    reason = outcome.summary["reason"]
    assert reason.startswith("scout-2 was stopped from outside at step 2: its ")
    assert "was refused: its listener holds a stop from another connection" in reason
    assert run_status(outcome.result) == 1
