"""The client against a simulated Scout through the fault-injection relay (tests/tools): delayed
links work, corrupted or torn links are survived or reported (ProtocolError, ReplyTimeout,
LinkLost), never a hang, and an abortive close is a LinkLost at once."""

from __future__ import annotations

import asyncio
import math
import time
from urllib.parse import urlsplit

import pytest

from drivers.scout.client import (
    CommandRejected,
    LinkLost,
    ProtocolError,
    ReplyTimeout,
    ScoutClient,
)
from tests.tools.fault_relay import TO_CONTROLLER, FaultRelay, Faults

pytestmark = pytest.mark.timeout(60)


def _target(url: str) -> tuple[str, int]:
    u = urlsplit(url)
    return u.hostname, u.port


def test_drive_through_a_delaying_relay_lands_where_commanded(make_fleet, aio):
    fleet = make_fleet(odometry_errors=False)

    async def go():
        relay = FaultRelay(*_target(fleet.urls[0]), Faults(delay_s=0.03))
        await relay.start()
        try:
            async with ScoutClient(relay.url) as scout:
                t0 = time.monotonic()
                await scout.state()
                round_trip_s = time.monotonic() - t0
                before = fleet.ground_truth()
                await scout.drive(0.3)
                state = await scout.wait_stopped(10.0)
                return round_trip_s, before, fleet.ground_truth(), state
        finally:
            await relay.close()

    round_trip_s, before, after, state = aio(go())
    assert round_trip_s >= 0.06  # the delay is really there, both ways
    (x0, y0, _), (x1, y1, _) = before.robot_poses[0], after.robot_poses[0]
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(0.3, abs=0.01)
    assert state.x_m == pytest.approx(0.3, abs=0.01) and not state.moving


REPORTED = (ProtocolError, ReplyTimeout, CommandRejected, LinkLost)


@pytest.mark.parametrize(
    "faults", [Faults(corrupt_one_in=250, seed=3), Faults(drop_one_in=250, seed=4)], ids=str
)
def test_a_corrupting_or_tearing_link_is_survived_or_reported_never_a_hang(make_fleet, aio, faults):
    fleet = make_fleet(odometry_errors=False)
    reply_s = 0.2
    requests = 60

    async def go():
        relay = FaultRelay(*_target(fleet.urls[1]), faults)
        await relay.start()
        outcomes: dict[str, int] = {}
        slowest = 0.0
        try:
            scout = ScoutClient(relay.url, reply_timeout_s=reply_s)
            await scout.connect()
            for _ in range(requests):
                t0 = time.monotonic()
                try:
                    st = await scout.state()
                    assert st.reply_type == 7
                    kind = "ok"
                except REPORTED as exc:
                    kind = type(exc).__name__
                    if isinstance(exc, LinkLost):
                        await scout.reconnect()
                slowest = max(slowest, time.monotonic() - t0)
                outcomes[kind] = outcomes.get(kind, 0) + 1
            relay.set_faults(Faults())
            await scout.state()  # a clean link works again on the same connection
            await scout.close()
            return outcomes, slowest, relay.corrupted + relay.dropped
        finally:
            await relay.close()

    outcomes, slowest, injected = aio(go())
    assert injected > 0 and outcomes.get("ok", 0) > 0
    assert sum(outcomes.values()) - outcomes.get("ok", 0) > 0  # some faults reached a request
    assert slowest < reply_s + 0.3  # each request ended within its deadline: no hang


def test_an_abortive_close_is_link_lost_at_once_and_reconnects_wait_for_the_listener(
    make_fleet, aio
):
    fleet = make_fleet(odometry_errors=False)
    refuse_s = 0.5

    async def go():
        relay = FaultRelay(*_target(fleet.urls[2]))
        await relay.start()
        try:
            # deadlines far beyond "at once": a reset seen only at a deadline shows as 20 s
            scout = ScoutClient(relay.url, reply_timeout_s=20.0, connect_timeout_s=1.0)
            await scout.connect()
            await scout.state()
            request = asyncio.ensure_future(scout.wait_stopped(20.0))  # in flight when cut
            await asyncio.sleep(0)
            t_cut = time.monotonic()
            relay.abort(refuse_s=refuse_s)
            with pytest.raises(LinkLost):
                await request
            lost_after_s = time.monotonic() - t_cut
            refused = 0
            while True:
                try:
                    st = await scout.reconnect()
                    break
                except LinkLost:
                    refused += 1
                    await asyncio.sleep(0.05)  # retry period of a reconnecting controller
            back_after_s = time.monotonic() - t_cut
            await scout.close()
            return lost_after_s, refused, back_after_s, st
        finally:
            await relay.close()

    lost_after_s, refused, back_after_s, st = aio(go())
    assert lost_after_s < 10.0  # the reset is seen at once, not at the request's deadline
    assert refused >= 1 and back_after_s >= refuse_s - 0.05
    assert st.reply_type == 7


def test_garble_next_corrupts_exactly_one_reply(make_fleet, aio):
    fleet = make_fleet(odometry_errors=False)

    async def go():
        relay = FaultRelay(*_target(fleet.urls[0]))
        await relay.start()
        try:
            async with ScoutClient(relay.url, reply_timeout_s=0.3) as scout:
                relay.garble_next(TO_CONTROLLER, offset=10)
                with pytest.raises(ProtocolError):
                    await scout.state()
                return await scout.state(), relay.corrupted
        finally:
            await relay.close()

    st, corrupted = aio(go())
    assert st.reply_type == 7 and corrupted == 1
