"""scout-bridge between a TCP controller and a simulated Scout's serial line (a real pty)."""

from __future__ import annotations

import asyncio
import math

import pytest

from drivers.scout.bridge import ScoutBridge
from drivers.scout.client import CommandRejected, ScoutClient
from drivers.scout.protocol import StatePacket, command, decode_reply, parse_frame
from drivers.sim.fleet import Serving

pytestmark = pytest.mark.timeout(60)


def bridged_fleet(make_fleet):
    return make_fleet(serving=Serving("pty"), odometry_errors=False)


def test_bridge_relays_a_drive_to_the_base_and_its_replies_back(make_fleet, aio):
    fleet = bridged_fleet(make_fleet)

    async def go():
        bridge = ScoutBridge(fleet.urls[0], port=0)
        await bridge.start()
        try:
            async with ScoutClient(f"socket://127.0.0.1:{bridge.port}") as scout:
                before = fleet.ground_truth()
                await scout.drive(0.5)
                st = await scout.wait_stopped(10.0)
                return before, fleet.ground_truth(), st
        finally:
            await bridge.close()

    before, after, st = aio(go())
    (x0, y0, _), (x1, y1, _) = before.robot_poses[0], after.robot_poses[0]
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(0.5, abs=0.01)
    assert st.x_m == pytest.approx(0.5, abs=0.01)


def test_bridge_stops_the_base_when_its_controller_goes_away(make_fleet, aio):
    fleet = bridged_fleet(make_fleet)

    async def go():
        bridge = ScoutBridge(fleet.urls[0], port=0)
        await bridge.start()
        url = f"socket://127.0.0.1:{bridge.port}"
        try:
            first = ScoutClient(url)
            await first.connect()
            await first.velocity(0.1, 0.0)  # would run until told otherwise (no watchdog)
            await first.close()  # vanish without st()
            await asyncio.wait_for(bridge.idle.wait(), 5.0)
            async with ScoutClient(url) as second:
                st = await second.wait_stopped(3.0)  # MotionTimeout if nobody had stopped it
                return st, await second.state()
        finally:
            await bridge.close()

    st, st2 = aio(go())
    assert not st.moving and st.reply_type == 31 and st2.reply_type == 7
    assert fleet.scouts[0].watchdog_fired == 0


def test_bridge_answers_a_second_controllers_reads_and_refuses_its_motion(make_fleet, aio):
    fleet = bridged_fleet(make_fleet)

    async def go():
        bridge = ScoutBridge(fleet.urls[1], port=0)
        await bridge.start()
        url = f"socket://127.0.0.1:{bridge.port}"
        try:
            async with ScoutClient(url) as first:
                await first.set_watchdog(2.0)  # a holder-only command: first holds the robot
                async with ScoutClient(url) as second:
                    read = await second.state()
                    with pytest.raises(CommandRejected):
                        await second.drive(0.2)
                return read, await first.state(), bridge.refused
        finally:
            await bridge.close()

    read, st, refused = aio(go())
    assert read.reply_type == 7 and st.reply_type == 7 and not st.moving and refused == 1


def test_bridge_drops_garbage_from_the_controller_and_relays_the_frame_after_it(make_fleet, aio):
    fleet = bridged_fleet(make_fleet)

    async def go():
        bridge = ScoutBridge(fleet.urls[2], port=0)
        await bridge.start()
        try:
            reader, writer = await asyncio.open_connection("127.0.0.1", bridge.port)
            writer.write(b"\x00\x01\x09\x00junk" + command("gs").encode())
            await writer.drain()
            data = await asyncio.wait_for(reader.readexactly(48), 5.0)
            writer.close()
            return data, bridge.relayed_to_base
        finally:
            await bridge.close()

    data, relayed = aio(go())
    reply = decode_reply(parse_frame(data))
    assert isinstance(reply, StatePacket) and reply.type == 7
    assert relayed == 1
