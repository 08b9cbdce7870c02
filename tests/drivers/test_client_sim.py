"""ScoutClient against simulated Scouts, over TCP and over a pty, checked against ground truth."""

from __future__ import annotations

import asyncio
import math
import socket

import pytest

from drivers.scout.client import (
    AccessRequest,
    CommandRejected,
    LinkLost,
    MotionTimeout,
    ScoutClient,
    normalise_url,
)
from drivers.scout.protocol import (
    COMMANDS,
    Command,
    Nak,
    StatePacket,
    command,
    decode_reply,
    expected_reply_type,
    frame_bytes,
    parse_frame,
)
from drivers.sim.fleet import Serving

pytestmark = pytest.mark.timeout(60)


def travelled(before, after, i=0):
    (x0, y0, _), (x1, y1, _) = before.robot_poses[i], after.robot_poses[i]
    return math.hypot(x1 - x0, y1 - y0)


def turned(before, after, i=0):
    return math.remainder(after.robot_poses[i][2] - before.robot_poses[i][2], 2 * math.pi)


@pytest.mark.parametrize("transport", ["tcp", "pty"])
def test_drive_one_metre_moves_ground_truth_one_metre(make_fleet, aio, transport):
    fleet = make_fleet(odometry_errors=False, serving=Serving(transport))

    async def go():
        async with ScoutClient(fleet.urls[0]) as scout:
            before = fleet.ground_truth()
            await scout.drive(1.0)
            state = await scout.wait_stopped(10.0)
            return before, fleet.ground_truth(), state

    before, after, state = aio(go())
    assert travelled(before, after) == pytest.approx(1.0, abs=0.01)
    assert after.robot_poses[0][2] == pytest.approx(before.robot_poses[0][2], abs=0.005)
    assert state.x_m == pytest.approx(1.0, abs=0.01) and not state.moving


@pytest.mark.parametrize("transport", ["tcp", "pty"])
def test_turn_quarter_turn_turns_ground_truth_a_quarter_turn(make_fleet, aio, transport):
    fleet = make_fleet(odometry_errors=False, serving=Serving(transport))

    async def go():
        async with ScoutClient(fleet.urls[1]) as scout:
            before = fleet.ground_truth()
            await scout.turn(math.pi / 2)
            state = await scout.wait_stopped(10.0)
            return before, fleet.ground_truth(), state

    before, after, state = aio(go())
    assert turned(before, after, 1) == pytest.approx(math.pi / 2, abs=0.01)
    assert travelled(before, after, 1) < 0.01  # in place
    assert state.heading_rad == pytest.approx(math.pi / 2, abs=0.01)


def test_turn_then_drive_at_speed_50_lands_where_commanded(make_fleet, aio):
    fleet = make_fleet(odometry_errors=False, speed=50.0)

    async def go():
        async with ScoutClient(fleet.urls[0]) as scout:
            await scout.set_watchdog(2.0)
            before = fleet.ground_truth()
            await scout.turn(math.pi / 4)
            await scout.wait_stopped(10.0)
            await scout.drive(1.0)
            await scout.wait_stopped(10.0)
            return before, fleet.ground_truth()

    before, after = aio(go())
    x0, y0, _ = before.robot_poses[0]
    x1, y1, h1 = after.robot_poses[0]
    assert x1 - x0 == pytest.approx(math.cos(math.pi / 4), abs=0.01)
    assert y1 - y0 == pytest.approx(math.sin(math.pi / 4), abs=0.01)
    assert h1 == pytest.approx(math.pi / 4, abs=0.01)


def test_define_pose_sets_odometry_and_polling_state_tracks_the_motion(make_fleet, aio):
    fleet = make_fleet(odometry_errors=False, speed=20.0)

    async def go():
        async with ScoutClient(fleet.urls[0]) as scout:
            x, y, _ = fleet.ground_truth().robot_poses[0]
            st = await scout.define_pose(x, y, 0.0)
            assert (st.x_m, st.y_m) == pytest.approx((x, y), abs=0.003)
            await scout.drive(0.5)
            seen_moving = False
            for _ in range(2000):  # the executive's heartbeat polling
                st = await scout.state()
                seen_moving |= st.moving
                if seen_moving and not st.moving:
                    break
            return seen_moving, st, fleet.ground_truth()

    seen_moving, st, truth = aio(go())
    assert seen_moving and not st.moving
    assert st.x_m == pytest.approx(truth.robot_poses[0][0], abs=0.01)
    assert st.y_m == pytest.approx(truth.robot_poses[0][1], abs=0.01)


def test_odometry_drifts_from_truth_with_the_error_model_and_not_without(make_fleet, aio):
    async def square(fleet):
        async with ScoutClient(fleet.urls[0]) as scout:
            x, y, h = fleet.ground_truth().robot_poses[0]
            await scout.define_pose(x, y, h)
            for _ in range(4):
                await scout.drive(1.0)
                await scout.wait_stopped(10.0)
                await scout.turn(math.pi / 2)
                st = await scout.wait_stopped(10.0)
            tx, ty, _ = fleet.ground_truth().robot_poses[0]
            return math.hypot(st.x_m - tx, st.y_m - ty)

    scene_starts = [(1.0, 4.0), (3.0, 6.5), (5.0, 6.5)]
    drift_on = aio(square(make_fleet(robot_starts=scene_starts, odometry_errors=True, seed=3)))
    drift_off = aio(square(make_fleet(robot_starts=scene_starts, odometry_errors=False)))
    assert drift_off < 0.006
    assert 0.01 < drift_on < 0.3


def test_odometry_errors_are_reproducible_from_the_seed(make_fleet):
    a = make_fleet(seed=7)
    b = make_fleet(seed=7)
    c = make_fleet(seed=8)
    ea = [s.odometry.errors for s in a.bases]
    assert ea == [s.odometry.errors for s in b.bases]
    assert ea != [s.odometry.errors for s in c.bases]


def test_watchdog_stops_a_silent_controllers_robot_but_not_a_polling_one(make_fleet, aio):
    fleet = make_fleet(speed=1.0, robot_starts=[(2.0, 4.0), (3.0, 6.5), (5.0, 6.5)])

    async def go():
        async with ScoutClient(fleet.urls[0]) as scout:
            await scout.set_watchdog(1.0)
            await scout.velocity(0.2, 0.0)
            for _ in range(12):  # heartbeat every 0.125 s for 1.5 s
                st = await scout.state()
                await asyncio.sleep(0.125)
            still_moving = st.moving
            fired_while_polled = fleet.scouts[0].watchdog_fired
            await asyncio.sleep(1.5)  # the silence the watchdog must notice
            fired = fleet.scouts[0].watchdog_fired
            return still_moving, fired_while_polled, fired, await scout.wait_stopped(5.0)

    still_moving, fired_while_polled, fired, after = aio(go())
    assert still_moving and fired_while_polled == 0
    assert fired == 1
    assert not after.moving  # vm alone would never end: the watchdog stopped it


def test_cutting_the_link_raises_linklost_in_the_pending_call_and_reconnect_rearms(make_fleet, aio):
    fleet = make_fleet(speed=1.0)
    traffic = []

    async def go():
        scout = ScoutClient(fleet.urls[0], on_traffic=lambda d, n, v: traffic.append((d, n)))
        await scout.connect()
        await scout.set_watchdog(5.0)
        await scout.velocity(0.05, 0.0)
        loop = asyncio.get_running_loop()
        loop.call_later(0.2, fleet.cut_link, 0)
        with pytest.raises(LinkLost):
            await scout.wait_stopped(4.0)  # would otherwise wait 4 s and raise MotionTimeout
        with pytest.raises(LinkLost):
            await scout.state()  # and every call after it, at once
        traffic.clear()
        st = await scout.reconnect()
        await scout.stop()
        await scout.close()
        return st

    st = aio(go())
    assert ("tx", "conf_tm") in traffic
    assert st.moving  # the robot kept going: nothing stopped it


def test_a_second_controller_reads_but_cannot_move_a_robot_another_holds(make_fleet, aio):
    fleet = make_fleet()

    async def go():
        async with ScoutClient(fleet.urls[2], access_request=AccessRequest(claim=True)) as first:
            async with ScoutClient(fleet.urls[2], reply_timeout_s=2.0) as second:
                read = await second.state()
                with pytest.raises(CommandRejected):
                    await second.velocity(0.1, 0.0)
            return read, await first.state()

    read, st = aio(go())
    assert read.reply_type == 7 and st.reply_type == 7 and not st.moving


def test_every_scout_command_gets_the_reply_type_the_table_gives(make_fleet, aio):
    fleet = make_fleet()
    sample_args = {
        "ws": (1, 1, 0, 1),
        "conf_sn": (10,) + tuple(range(16)),
        "conf_ser": (0, 38400),
        "mv": (1, 50, 1, 50, 0, 0),
        "conf_tm": (0,),
        "sp": (100, 100, 0),
        "ac": (100, 100, 0),
    }

    async def go():
        seen = {}
        async with ScoutClient(fleet.urls[0]) as scout:
            for name, spec in COMMANDS.items():
                cmd = command(name, *sample_args.get(name, (0,) * len(spec.fields)))
                reply = await scout.request(cmd, timeout_s=3.0)
                seen[name] = reply
            await scout.stop()
        return seen

    seen = aio(go())
    for name, reply in seen.items():
        cmd = command(name, *([0] * len(COMMANDS[name].fields)))
        expected = expected_reply_type(cmd)
        got = reply.type if isinstance(reply, StatePacket) else parse_frame(reply.encode()).type
        assert got == expected, name


def test_traffic_hook_sees_every_command_and_its_decoded_reply(make_fleet, aio):
    fleet = make_fleet()
    traffic = []

    async def go():
        async with ScoutClient(fleet.urls[0], on_traffic=lambda *t: traffic.append(t)) as scout:
            await scout.state()
            await scout.drive(0.1)
            await scout.wait_stopped(5.0)

    aio(go())
    names = [(d, n) for d, n, _ in traffic]
    assert names[:4] == [("tx", "gs"), ("rx", "gs"), ("tx", "pr"), ("rx", "pr")]
    assert isinstance(traffic[2][2], Command) and traffic[2][2].args[0] == traffic[2][2].args[1]
    assert type(traffic[1][2]).__name__ == "ScoutState"


def test_unknown_types_get_nak_and_garbage_gets_no_answer(make_fleet):
    fleet = make_fleet()
    port = int(fleet.urls[0].rsplit(":", 1)[1])
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(frame_bytes(6, b"\x00" * 7))  # ct(): an N200 command
        assert recv_exactly(s, 6) == Nak().encode()
        s.sendall(b"\x55\xaa\x01\x05\x00garbage" + command("gs").encode())
        reply = decode_reply(parse_frame(recv_exactly(s, 48)))
        assert isinstance(reply, StatePacket) and reply.type == 7


def test_the_client_raises_commandrejected_on_nak(make_fleet, aio):
    fleet = make_fleet()

    async def go():
        async with ScoutClient(fleet.urls[0]) as scout:
            with pytest.raises(CommandRejected):
                await scout.request(command("mv", 6, 100, 0, 0, 0, 0))  # mv mode PA: not on a Scout
            return await scout.state()

    assert aio(go()).reply_type == 7


def test_a_robot_pushing_a_wall_stalls_and_its_odometry_reports_the_short_distance(
    make_fleet, aio, lab_scene
):
    r = lab_scene.robot_radius_m
    fleet = make_fleet(
        odometry_errors=False,
        robot_starts=[(0.5, 4.0), (3.0, 6.5), (5.0, 6.5)],
        robot_headings_rad=[math.pi, 0.0, 0.0],
    )

    async def go():
        async with ScoutClient(fleet.urls[0]) as scout:
            await scout.define_pose(0.5, 4.0, math.pi)
            await scout.drive(1.0)  # the wall is 0.3 m away
            with pytest.raises(MotionTimeout) as info:
                await scout.wait_stopped(1.0)
            await scout.stop()
            return info.value.state, fleet.ground_truth()

    state, truth = aio(go())
    assert truth.robot_poses[0][0] >= r - 0.002  # it did not pass through the wall
    assert state.x_m == pytest.approx(r, abs=0.01)  # odometry: moved ~0.3 m, not 1 m


def test_socket_url_without_port_gets_the_ndirect_default():
    assert normalise_url("socket://robot1") == "socket://robot1:65001"
    assert normalise_url("socket://10.0.0.2:7000") == "socket://10.0.0.2:7000"
    assert normalise_url("socket://[::1]") == "socket://[::1]:65001"
    assert normalise_url("/dev/ttyS0") == "/dev/ttyS0"


def recv_exactly(sock: socket.socket, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        assert chunk, "connection closed"
        data += chunk
    return data


#: How much later (s of robot time) than the motion's end a poll may first see it stopped.
POLL_LATE_S = 0.5


def test_set_limits_sets_the_wheel_speed_a_drive_and_a_turn_take(make_fleet, aio):
    fleet = make_fleet(odometry_errors=False, speed=20.0)
    traffic = []

    async def go():
        async with ScoutClient(
            fleet.urls[0], on_traffic=lambda d, n, v: traffic.append((d, n, v))
        ) as scout:
            await scout.set_limits(0.25, 1.0, turn_speed_radps=1.0)
            t0 = (await scout.drive(0.5)).robot_time_s
            t1 = (await scout.wait_stopped(10.0)).robot_time_s
            t2 = (await scout.turn(math.pi / 2)).robot_time_s
            t3 = (await scout.wait_stopped(10.0)).robot_time_s
            return t1 - t0, t3 - t2

    drive_s, turn_s = aio(go())
    # trapezoid: distance / speed + speed / acceleration; the poll that sees the robot stopped
    # may come late on a loaded machine (at 20x, 10 ms of wall time is 0.2 s), never early
    drive = 0.5 / 0.25 + 0.25 / 1.0
    assert drive - 0.1 <= drive_s <= drive + POLL_LATE_S
    half_track = fleet.bases[0].odometry.track_width_m / 2
    turn = (math.pi / 2) / 1.0 + 1.0 * half_track / 1.0
    assert turn - 0.1 <= turn_s <= turn + POLL_LATE_S
    sent_sp = [v.args[0] for d, n, v in traffic if d == "tx" and n == "sp"]
    assert sent_sp == [98, round(half_track / 0.00254)]  # 0.25 m/s, then the turn's wheel speed


def test_ground_truth_hook_is_called_every_interval_of_simulated_time(make_fleet, aio):
    fleet = make_fleet(odometry_errors=False, speed=None)
    truths = []
    fleet.on_ground_truth(truths.append, 0.25)

    async def go():
        async with ScoutClient(fleet.urls[0]) as scout:
            await scout.drive(0.5)
            await scout.wait_stopped(10.0)

    aio(go())
    snapshot = list(truths)
    gaps = [b.sim_time_s - a.sim_time_s for a, b in zip(snapshot, snapshot[1:])]
    assert len(snapshot) >= 6  # the drive takes 1.5 s of simulated time
    assert all(g == pytest.approx(0.25, abs=1.5 / 240) for g in gaps)
    xs = [t.robot_poses[0][0] for t in snapshot]
    # forward all along, except that the wheel position loop may settle back by a fraction of a
    # millimetre after a slight overshoot at the end of the move
    assert all(b >= a - 1e-3 for a, b in zip(xs, xs[1:])) and xs[-1] - xs[0] > 0.3


@pytest.mark.parametrize("order", ["right-first", "left-first"])
def test_per_wheel_motion_goes_out_in_the_wheel_order_and_the_next_drive_resends_its_limits(
    make_fleet, aio, order
):
    fleet = make_fleet(odometry_errors=False, speed=20.0)
    traffic = []

    async def go():
        async with ScoutClient(
            fleet.urls[0], wheel_order=order, on_traffic=lambda d, n, v: traffic.append((d, n, v))
        ) as scout:
            await scout.set_limits(0.25, 1.0)
            await scout.set_wheel_speeds(0.1, 0.0)  # a wheel held still still gets 1/10 in/s
            await scout.move_wheels(0.0254, -0.0127)
            await scout.wait_stopped(10.0)
            await scout.drive(0.01)  # the drive's own limits again, not the press-turn's
            await scout.wait_stopped(10.0)

    aio(go())
    sent = [(n, v.args[:2]) for d, n, v in traffic if d == "tx" and n in ("sp", "pr")]
    first = (lambda r, l: (r, l)) if order == "right-first" else (lambda r, l: (l, r))
    assert sent == [
        ("sp", (98, 98)),
        ("sp", first(39, 1)),
        ("pr", first(10, -5)),
        ("sp", (98, 98)),
        ("pr", (4, 4)),
    ]


def test_the_reply_to_a_cancelled_request_is_expected_and_a_stray_one_is_not(
    make_fleet, aio, caplog
):
    """A caller that gives up on a request (a run pausing cancels its robots' polls and
    motions) still gets a reply on the wire, before or while the next request (here st) waits:
    the client takes it quietly and st gets its own reply. (When the reply is read before the
    cancellation lands, the request takes it itself: also quiet.) A packet nobody asked for is
    warned of."""
    fleet = make_fleet()
    traffic = []

    async def go():
        asking: list[asyncio.Task] = []

        def hook(direction, name, value):
            traffic.append((direction, name, value))
            if direction == "tx" and name == "gs" and asking:
                asking.pop().cancel()  # once its gs is on the wire, before the reply is read

        # the holder, as a run is: its requests are answered in order (a reader's reads are
        # paced, its st is not, so a reader's st may overtake its gs)
        claim = AccessRequest(claim=True)
        async with ScoutClient(fleet.urls[0], on_traffic=hook, access_request=claim) as scout:
            asking.append(asyncio.ensure_future(scout.state()))
            cancelled = asking[0]
            try:
                await cancelled
            except asyncio.CancelledError:
                pass
            stopped = await scout.stop()  # at once: the gs reply may still be on its way
            scout._on_frame(parse_frame(frame_bytes(7, bytes(42))))  # a gs reply nobody asked for
        return cancelled, stopped

    with caplog.at_level("DEBUG", logger="drivers.scout.client"):
        cancelled, stopped = aio(go())
    assert not stopped.moving
    names = [(d, n) for d, n, _ in traffic]
    gs_replies = [n for d, n in names if d == "rx" and n in ("gs", "gs (cancelled)")]
    assert gs_replies == (["gs (cancelled)"] if cancelled.cancelled() else ["gs"])
    st_reply = names.index(("rx", "st"))
    assert names.index(("tx", "st")) < st_reply
    assert type(traffic[st_reply][2]).__name__ == "ScoutState"
    assert names[-1] == ("rx", "unexpected")
    warned = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warned) == 1 and "unexpected packet of type 7" in warned[0]
