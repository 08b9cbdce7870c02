"""Pre-flight (runtime/execution/preflight.py) against simulated Scouts over TCP and pseudo-terminals:
every robot is reached or named with its likely cause, every problem is reported at once, and
the placements are the plan's first step, facing +x."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path

import pytest
import serial

from drivers.scout.client import AccessRequest, ScoutClient
from drivers.sim.fleet import Serving, SimulatedFleet
from plans.plan import load_plan
from runtime.cli import exit_status
from runtime.config import default_fleet, fleet_from_dict
from runtime.execution import preflight as pf
from runtime.execution.preflight import PreflightError, preflight, require_ready

pytestmark = pytest.mark.timeout(60)

ROOT = Path(__file__).resolve().parents[2]
PLAN = ROOT / "plans" / "examples" / "lab.yaml"


@pytest.fixture(scope="module")
def plan():
    return load_plan(PLAN)


@pytest.fixture
def sim(plan):
    fleet = SimulatedFleet(plan.scene, [tuple(p) for p in plan.steps[0].robots], speed=None)
    fleet.start()
    yield fleet
    fleet.close()


def fleet_for(urls, **extra):
    data = {
        "format": "micad-fleet/1",
        "robots": [{"id": f"scout-{i + 1}", "url": u} for i, u in enumerate(urls)],
        "timeouts": {"connect_s": 2.0, "reply_s": 0.5, "heartbeat_s": 0.2, "watchdog_s": 2},
        **extra,
    }
    return fleet_from_dict(data, "test-fleet.yaml")


class Holder:
    """Another controller holding one robot (as a run would), on its own event loop thread."""

    def __init__(self, url: str, *, drive_mps: float = 0.0):
        self.url, self.drive_mps = url, drive_mps

    async def __aenter__(self):
        self.client = ScoutClient(self.url, access_request=AccessRequest(claim=True))
        await self.client.connect()
        await self.client.state()
        if self.drive_mps:
            await self.client.velocity(self.drive_mps, 0.0)
        return self.client

    async def __aexit__(self, *exc):
        await self.client.stop()
        await self.client.close()


def test_every_robot_answers_and_the_placements_are_the_first_step_facing_plus_x(sim, plan):
    report = preflight(fleet_for(sim.urls), plan)
    assert report.ok, report.text()
    assert [c.reached for c in report.robots] == [True, True, True]
    assert all(c.battery_v > 11.5 and c.bumpers == 0 and not c.moving for c in report.robots)
    assert [(p.robot_id, p.x_m, p.y_m, p.heading_rad) for p in report.placements] == [
        (f"scout-{i + 1}", x, y, 0.0) for i, (x, y) in enumerate(plan.steps[0].robots)
    ]
    text = report.text()
    assert "at x 0.600 m, y 0.600 m, facing +x" in text and text.endswith("fit for the plan")
    json.dumps(report.to_dict())  # serialisable as it is
    require_ready(report)  # no exception


def test_a_busy_robot_a_refused_address_and_a_missing_device_are_all_reported_at_once(sim, plan):
    fleet = fleet_for([sim.urls[0], "socket://127.0.0.1:9", "/dev/ttyNO-SUCH-SCOUT"])

    async def go():
        async with Holder(sim.urls[0]):
            return await pf.preflight_async(fleet, plan)

    report = asyncio.run(go())
    causes = [c.cause for c in report.robots]
    assert causes[0].startswith("busy: another controller holds it")
    assert causes[1].startswith("refused: nothing listens")
    assert causes[2].startswith("no such device")
    assert len(report.problems) == 3 and all(
        p.startswith(f"scout-{i + 1} (") for i, p in enumerate(report.problems)
    )
    with pytest.raises(PreflightError) as err:
        require_ready(report)
    message = str(err.value)
    assert exit_status(err.value) == 2 and "\n" not in message
    assert message.startswith("test-fleet.yaml: not ready (3 problems): scout-1 (")


def test_a_robot_still_moving_is_a_problem_that_names_how_to_stop_it(sim, plan):
    async def drive_and_leave():
        client = ScoutClient(sim.urls[2])
        await client.connect()
        await client.velocity(0.05, 0.0)  # the simulated robot keeps going after we leave
        await client.close()

    asyncio.run(drive_and_leave())
    try:
        report = preflight(fleet_for(sim.urls), plan)
        assert [bool(c.problems) for c in report.robots] == [False, False, True]
        (problem,) = report.problems
        assert "scout-3" in problem and "moving" in problem
        assert f"micad scout stop {sim.urls[2]}" in problem
    finally:

        async def stop():
            async with ScoutClient(sim.urls[2]) as c:
                await c.stop()

        asyncio.run(stop())


def test_a_low_battery_is_named_with_its_voltage(sim, plan, monkeypatch):
    monkeypatch.setattr(pf, "LOW_BATTERY_V", 12.5)  # the simulated pack reads 12.09 V
    report = preflight(fleet_for(sim.urls), plan)
    assert len(report.problems) == 3
    assert all("battery 12.09 V, below 12.5 V: charge it" in p for p in report.problems)


def test_a_serial_line_held_by_another_process_is_busy(plan):
    with SimulatedFleet(plan.scene, speed=None, serving=Serving("pty")) as sim:
        held = serial.serial_for_url(sim.urls[1], exclusive=True, timeout=0)
        try:
            report = preflight(fleet_for(sim.urls), plan)
        finally:
            held.close()
    assert [c.reached for c in report.robots] == [True, False, True]
    assert report.robots[1].cause.startswith("busy: another process holds the serial line")


def test_a_hard_cap_below_the_plans_margin_is_one_of_the_problems(sim, plan):
    fleet = fleet_for(sim.urls, gating={"hard_cap_m": plan.margin_m / 2})
    report = preflight(fleet, plan)
    (problem,) = report.problems
    assert "gating.hard_cap_m" in problem and "below the budget" in problem


def test_simulated_robots_are_not_opened_and_resume_poses_replace_the_first_step(plan):
    poses = [(1.0, 1.0, math.pi / 2), (2.0, 1.0, math.pi), (3.0, 1.0, -0.3)]
    report = preflight(default_fleet(), plan, start_poses=poses)
    assert report.ok and all(c.url == "sim" for c in report.robots)
    assert [(p.x_m, p.y_m, p.heading_rad) for p in report.placements] == poses
    assert [p.facing.split(" ")[0] for p in report.placements] == ["+y", "-x", "heading"]


def test_without_a_plan_only_the_robots_are_checked(sim):
    report = preflight(fleet_for(sim.urls))
    assert report.ok and report.placements == () and report.plan is None


def test_a_resumed_run_is_checked_for_the_step_it_resumes_at(sim, plan):
    """A run resumed after its grasp finds the robots at the object (bumpers pressed): that is a
    note for a push step, a problem only when the step resumed at is an approach."""
    kinds = [s.kind for s in plan.steps]
    push = kinds.index("push")
    poses = [(x, y, 0.0) for x, y in plan.steps[push - 1].robots]
    report = preflight(fleet_for(sim.urls), plan, start_poses=poses, step=push)
    assert report.first_step == "push"
    assert preflight(fleet_for(sim.urls), plan, start_poses=poses).first_step == kinds[0]


def test_a_pressed_bumper_before_an_approach_is_refused_with_a_way_to_free_it(sim, plan):
    """scout-2's front bumper sector reports pressed (the simulated world's bumper bits, sent
    as the protocol's gs bytes) when the plan starts with an approach: one problem, naming how
    to back the robot off; the others are fine."""
    world = sim.world
    pressed = lambda index: 0b1 if index == 1 else 0  # noqa: E731
    world.bumper_bits = pressed
    report = preflight(fleet_for(sim.urls), plan)
    assert report.first_step == "approach" and not report.ok
    (problem,) = report.problems
    url = sim.urls[1]
    assert problem.startswith(f"scout-2 ({url}): bumper pressed (0x000001)")
    assert f"`micad scout jog {url} --forward -0.05`" in problem
    assert f"`micad scout state {url}`" in problem
