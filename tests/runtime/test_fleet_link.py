"""One robot's link as the executive drives it, on simulated Scouts: motions are judged by their
progress (at real time, a push slowed by a heavy object completes; one that creeps past the
absolute bound or cannot move the object is a motion fault), a target within one odometry tick
is reached without a command, and a garbled reply to st or gs is asked again."""

from __future__ import annotations

import asyncio
import dataclasses
import math
import sys
import time
from pathlib import Path
from urllib.parse import urlsplit

import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # for tests.tools
    sys.path.insert(0, str(ROOT))

from drivers.scout.protocol import TENTH_INCH_M  # noqa: E402
from drivers.sim.fleet import SimulatedFleet  # noqa: E402
from drivers.sim.world import WorldParams  # noqa: E402
from plans.scene import load_scene  # noqa: E402
from runtime.config import default_fleet  # noqa: E402
from runtime.execution.fleet_link import MotionTiming, RobotLink, profile_time_s  # noqa: E402
from runtime.execution.motion_thresholds import ARRIVED_M  # noqa: E402
from runtime.execution.robot_fault import FaultKind, RobotFault  # noqa: E402
from tests.tools.fault_relay import TO_CONTROLLER, FaultRelay  # noqa: E402

pytestmark = pytest.mark.timeout(60)

SCENE = load_scene(ROOT / "plans" / "scenes" / "lab.yaml")
# Robot 0 stands 1 cm below the object's bottom edge (the lab object is centred at (1.6, 1.6),
# its bottom edge at y = 1.311), facing +y through the object's centre of mass.
PUSHER = (1.6, 1.311 - SCENE.robot_radius_m - 0.01, math.pi / 2)
STARTS = [PUSHER[:2], (2.6, 0.6), (0.6, 3.0)]
HEADINGS = [PUSHER[2], 0.0, 0.0]
#: Floor friction of a 53 kg object is 78 N against the robot's 80 N drive: a slow push.
HEAVY_KG = 53.0
#: 118 N: more than the robot can push.
IMMOVABLE_KG = 80.0
SLACK_S = 0.2


@pytest.fixture
def sim():
    fleets = []

    def make(**kwargs):
        kwargs.setdefault("odometry_errors", False)
        fleet = SimulatedFleet(SCENE, STARTS, robot_headings_rad=HEADINGS, **kwargs).start()
        fleets.append(fleet)
        return fleet

    yield make
    for f in fleets:
        f.close()


def run(coro, timeout_s: float = 30.0):
    return asyncio.run(asyncio.wait_for(coro, timeout_s))


def make_link(url: str, timing: MotionTiming | None = None) -> RobotLink:
    fleet = default_fleet()
    robot = dataclasses.replace(fleet.robots[0], url=url)
    timeouts = dataclasses.replace(fleet.timeouts, motion_slack_s=SLACK_S)
    return RobotLink(
        robot, url, timeouts, poll_s=0.05, timing=timing or MotionTiming(slack_s=SLACK_S)
    )


async def ready(link: RobotLink, pose) -> None:
    await link.connect()
    await link.configure(watchdog_s=2)
    await link.define_pose(*pose)


def old_deadline_s(distance_m: float, link: RobotLink) -> float:
    """The fixed deadline motions had before: speed profile + slack."""
    lim = link.robot.limits
    return profile_time_s(distance_m, lim.speed_mps, lim.accel_mps2) + SLACK_S


PUSH_M = 0.06


def test_a_push_slowed_by_a_heavy_object_completes_at_real_time_while_it_progresses(sim):
    fleet = sim(speed=1.0, params=WorldParams(object_mass_kg=HEAVY_KG))
    target = (PUSHER[0], PUSHER[1] + PUSH_M)

    async def go():
        link = make_link(fleet.urls[0])
        await ready(link, PUSHER)
        t0 = time.monotonic()
        short = await link.move_to(target)
        took = time.monotonic() - t0
        await link.close()
        return link, short, took

    before = fleet.ground_truth()
    link, short, took = run(go())
    after = fleet.ground_truth()
    assert short is None
    assert took > old_deadline_s(PUSH_M, link)  # the fixed deadline would have failed it
    assert math.dist(link.pose[:2], target) <= ARRIVED_M
    assert after.object_pose[1] - before.object_pose[1] > 0.04  # it really pushed


def test_a_push_still_creeping_past_the_absolute_bound_is_a_motion_fault(sim):
    fleet = sim(speed=1.0, params=WorldParams(object_mass_kg=HEAVY_KG))
    tight = MotionTiming(slack_s=SLACK_S, bound_factor=1.0, bound_extra_s=0.0)

    async def go():
        link = make_link(fleet.urls[0], tight)
        await ready(link, PUSHER)
        try:
            await link.move_to((PUSHER[0], PUSHER[1] + PUSH_M))
        finally:
            await link.stop()
            await link.close()

    with pytest.raises(RobotFault, match=r"drive still moving after .* though progressing") as e:
        run(go())
    assert e.value.kind == FaultKind.MOTION


def test_a_push_that_cannot_move_the_object_stalls_and_is_a_fault_unless_contact_is_the_point(
    sim,
):
    fleet = sim(speed=None, params=WorldParams(object_mass_kg=IMMOVABLE_KG))

    async def go(contact_ok: bool):
        link = make_link(fleet.urls[0])
        await ready(link, PUSHER)
        try:
            return await link.move_to((PUSHER[0], PUSHER[1] + PUSH_M), contact_ok=contact_ok)
        finally:
            await link.stop()
            await link.close()

    with pytest.raises(RobotFault, match=r"drive stalled at .* pressing on something") as e:
        run(go(False))
    assert e.value.kind == FaultKind.MOTION
    assert "in contact, stopped there" in run(go(True))


def _commands(fleet, i=0) -> int:
    return fleet.scouts[i].commands_received


@pytest.mark.parametrize(
    "offset",
    [
        (2.5e-3 * math.cos(math.radians(139)), 2.5e-3 * math.sin(math.radians(139))),  # issue 12
        (-TENTH_INCH_M, 0.0),  # one tick behind
        (TENTH_INCH_M * 0.99, -TENTH_INCH_M * 0.99),  # one tick on each axis
    ],
    ids=["2.5mm-at-139deg", "one-tick-behind", "one-tick-each-axis"],
)
def test_a_target_within_one_odometry_tick_is_reached_without_a_command(sim, offset):
    fleet = sim(speed=None)

    async def go():
        link = make_link(fleet.urls[0])
        await ready(link, PUSHER)
        n = _commands(fleet)
        x, y, _ = link.pose
        short = await link.move_to((x + offset[0], y + offset[1]))
        sent = _commands(fleet) - n
        await link.close()
        return short, sent, link

    before = fleet.ground_truth()
    short, sent, link = run(go())
    assert short is None and sent == 0
    assert link.turned_rad == 0.0 and link.moved_m == 0.0
    assert fleet.ground_truth().robot_poses[0] == before.robot_poses[0]


def test_a_target_two_ticks_away_is_driven_to(sim):
    fleet = sim(speed=None)

    async def go():
        link = make_link(fleet.urls[0])
        await ready(link, PUSHER)
        x, y, _ = link.pose
        target = (x - 2 * TENTH_INCH_M, y + 2 * TENTH_INCH_M)
        short = await link.move_to(target)
        await link.close()
        return short, target, link

    short, target, link = run(go())
    assert short is None and link.turned_rad > 0.5  # it turned toward it and drove
    assert math.dist(link.pose[:2], target) <= ARRIVED_M


def _relayed_link(fleet, i=0):
    u = urlsplit(fleet.urls[i])
    relay = FaultRelay(u.hostname, u.port)
    return relay


def test_a_garbled_reply_to_st_or_gs_is_asked_again_but_a_motion_is_never_resent(sim):
    fleet = sim(speed=None)

    async def go():
        relay = _relayed_link(fleet)
        await relay.start()
        link = make_link(relay.url)
        try:
            await ready(link, PUSHER)
            results = {}
            for what in ("stop", "poll"):
                n = _commands(fleet)
                relay.garble_next(TO_CONTROLLER, offset=10)  # inside the next state packet
                state = await getattr(link, what)()
                results[what] = (state.reply_type, _commands(fleet) - n)
            sent = []
            link.client.on_traffic = lambda d, name, _v: d == "tx" and sent.append(name)
            # the drive polls (one 48-byte state packet) before its pr: garble the pr's reply
            relay.garble_next(TO_CONTROLLER, offset=48 + 10)
            with pytest.raises(RobotFault) as e:
                await link.move_to((PUSHER[0], PUSHER[1] + 0.05))
            results["drive"] = (e.value.kind, sent)
            return results
        finally:
            await link.close()
            await relay.close()

    results = run(go())
    assert results["stop"] == (9, 2)  # st's state packet (type 9), sent twice
    assert results["poll"] == (7, 2)  # gs, twice
    kind, sent = results["drive"]
    assert kind == FaultKind.LINK and sent == [
        "gs",
        "pr",
    ]  # never a second pr (the first may have run)
