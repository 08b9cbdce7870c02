"""Who may drive a robot: anyone reads and stops, the holder alone moves; a holder whose link
drops keeps the robot reserved and gets it back with its claim token; a token bridge moves only
for a controller that proves the secret; a plain Ndirect client keeps working.

Real TCP on 127.0.0.1 against simulated Scouts and scout-bridge (over a simulated serial line,
a real pty). The plain client below writes the protocol's bytes by hand, from the fact sheet
(framing, sign-magnitude integers), not with our codec or client.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import sys
from pathlib import Path
from urllib.parse import urlsplit

import pytest

from drivers.scout import handshake as hs
from drivers.scout.access import AccessRules
from drivers.scout.bridge import ScoutBridge
from drivers.scout.client import (
    AccessRequest,
    CommandRejected,
    RobotHeld,
    ScoutClient,
    SecretRefused,
    SettingsError,
)
from drivers.sim.fleet import Serving
from runtime.config import FleetError, fleet_from_dict, fleet_to_dict

pytestmark = pytest.mark.timeout(90)

ROOT = Path(__file__).resolve().parents[2]


# -- a plain Ndirect client, bytes by hand ------------------------------------------------------


def ndirect(packet_type: int, payload: bytes = b"") -> bytes:
    """A packet as the fact sheet frames it: 01, N (type + payload + checksum) little-endian,
    type, payload, checksum (sum of every byte before it, mod 256), 5C."""
    n = len(payload) + 2
    head = bytes([0x01, n & 0xFF, n >> 8, packet_type]) + payload
    return head + bytes([sum(head) % 256, 0x5C])


def s16(v: int) -> bytes:
    """Sign-magnitude, little-endian: low byte |v| mod 256, high byte |v| div 256 (+128 if < 0)."""
    return bytes([abs(v) % 256, abs(v) // 256 + (128 if v < 0 else 0)])


GS = bytes.fromhex("01 02 00 07 0A 5C")  # the fact sheet's gs()
VM_100_M50 = bytes.fromhex(
    "01 08 00 05 64 00 32 80 00 00 24 5C"
)  # the fact sheet's vm(100, -50, 0)
ST = ndirect(9)
NAK = bytes.fromhex("01 02 00 08 0B 5C")
MOTOR_MOVING = 0x03  # motor status bits 0-1


def pr(right: int, left: int) -> bytes:
    return ndirect(3, s16(right) + s16(left) + s16(0))


def ws(timeout_s: int) -> bytes:
    return ndirect(31, bytes([1, 1, 0, timeout_s]))


class PlainClient:
    """One request at a time, as Ndirect sends them; `request` returns the whole reply packet."""

    async def open(self, url: str) -> PlainClient:
        u = urlsplit(url)
        self.reader, self.writer = await asyncio.open_connection(u.hostname, u.port)
        return self

    async def request(self, packet: bytes, timeout_s: float = 5.0) -> bytes:
        self.writer.write(packet)
        await self.writer.drain()
        async with asyncio.timeout(timeout_s):
            head = await self.reader.readexactly(3)
            assert head[0] == 0x01, head
            n = head[1] | head[2] << 8
            return head + await self.reader.readexactly(n + 1)

    async def motor(self) -> int:
        """The motor status byte of a gs reply (state packet offset p = 36, wire offset 39)."""
        reply = await self.request(GS)
        assert reply[3] == 7 and len(reply) == 48
        return reply[39]

    async def until_motor(self, moving: bool, timeout_s: float = 10.0) -> None:
        """Ask gs until the motor status says moving (or at rest): the robot's own answer."""
        async with asyncio.timeout(timeout_s):
            while bool(await self.motor() & MOTOR_MOVING) != moving:
                pass

    def close(self) -> None:
        self.writer.close()


def moved_m(before, after, i: int) -> float:
    (x0, y0, _), (x1, y1, _) = before.robot_poses[i], after.robot_poses[i]
    return math.hypot(x1 - x0, y1 - y0)


def token_file(tmp_path: Path, secret: str, name: str = "scout.token") -> Path:
    path = tmp_path / name
    path.write_text(secret + "\n")
    path.chmod(0o600)
    return path


async def status(url: str) -> str:
    async with ScoutClient(url, access_request=AccessRequest(look=True)) as c:
        return c.access.robot


# -- the reconnect window ----------------------------------------------------------------------


def test_a_takeover_in_the_reconnect_window_is_refused_and_the_holders_reconnect_admitted(
    make_fleet, aio, caplog
):
    fleet = make_fleet(odometry_errors=False)  # reserve_s: the default 10 s
    url = fleet.urls[0]
    caplog.set_level(logging.INFO, logger="micad.access")

    async def go():
        lost = asyncio.Event()
        holder = ScoutClient(
            url, access_request=AccessRequest(claim=True), on_lost=lambda exc: lost.set()
        )
        await holder.connect()
        granted = holder.claim_token
        intruder = await PlainClient().open(url)  # waiting on the robot's port
        assert (await intruder.request(GS))[3] == 7  # anyone may read
        fleet.cut_link(0)  # the holder's link drops
        await asyncio.wait_for(lost.wait(), 5.0)
        seen = await status(url)
        before = fleet.ground_truth()
        nak = await intruder.request(pr(200, 200))
        motor = await intruder.motor()
        still = fleet.ground_truth()
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        back = await holder.reconnect()  # presents the claim token
        admit_ms = (loop.time() - t0) * 1000.0
        nak_after = await intruder.request(pr(200, 200))  # held again: still not the intruder's
        await holder.drive(0.1)
        await holder.wait_stopped(10.0)
        after = fleet.ground_truth()
        intruder.close()
        await holder.close()
        return granted, holder, seen, before, nak, motor, still, back, admit_ms, nak_after, after

    granted, holder, seen, before, nak, motor, still, back, admit_ms, nak_after, after = aio(go())
    assert granted is not None and seen == "reserved"
    assert nak == NAK and nak_after == NAK  # the protocol's NAK, exactly
    assert motor & MOTOR_MOVING == 0 and moved_m(before, still, 0) < 1e-6  # the robot did not move
    assert back.reply_type == 7 and not back.moving
    assert moved_m(still, after, 0) == pytest.approx(0.1, abs=0.005)  # the holder drives again
    print(f"holder's reconnect admitted in {admit_ms:.1f} ms (connect, claim, gs)")
    assert fleet._endpoints[0].refused == 2
    refusals = [
        r.getMessage() for r in caplog.records if "refused pr(200, 200, 0)" in r.getMessage()
    ]
    assert len(refusals) == 2 and "reserved" in refusals[0] and "held" in refusals[1]


def test_a_stop_from_another_connection_holds_until_a_new_session_takes_the_robot(
    make_fleet, aio, caplog
):
    """An operator's st while the holder stands between two motions: the holder's next motion
    is refused (its reads are not), also after its own reconnection with the claim token; a
    new session that claims the robot drives it."""
    fleet = make_fleet(odometry_errors=False)
    url = fleet.urls[0]
    caplog.set_level(logging.INFO, logger="micad.access")

    async def go():
        holder = ScoutClient(url, access_request=AccessRequest(claim=True))
        await holder.connect()
        await holder.state()
        operator = await PlainClient().open(url)
        stopped = await operator.request(ST)  # the robot is at rest: st changes nothing on it
        before = fleet.ground_truth()
        refused = []
        with pytest.raises(CommandRejected) as first:
            await holder.drive(0.1)
        refused.append(str(first.value))
        read = await holder.state()  # anyone reads, the holder too
        await holder.reconnect()  # its own link again: the claim token proved
        with pytest.raises(CommandRejected) as again:
            await holder.drive(0.1)
        refused.append(str(again.value))
        still = fleet.ground_truth()
        await holder.close()
        operator.close()
        async with ScoutClient(url, access_request=AccessRequest(claim=True)) as fresh:
            await fresh.drive(0.1)  # a new session: the stop was not its
            await fresh.wait_stopped(10.0)
        return stopped, before, refused, read, still, fleet.ground_truth()

    stopped, before, refused, read, still, after = aio(go())
    assert stopped[3] == 9 and not read.moving
    assert all("NAK to pr(" in r for r in refused)
    assert moved_m(before, still, 0) < 1e-6  # the refused motions never reached the robot
    assert moved_m(still, after, 0) == pytest.approx(0.1, abs=0.005)
    assert fleet._endpoints[0].stops == 1 and fleet._endpoints[0].refused == 2
    notes = [r.getMessage() for r in caplog.records]
    assert any("motion refused until a new session takes the robot" in m for m in notes)
    assert sum("refused pr(" in m and "stopped by a stop from" in m for m in notes) == 2


def test_reserve_0_frees_the_robot_at_once_as_before(make_fleet, aio):
    fleet = make_fleet(odometry_errors=False, serving=Serving(access=AccessRules(reserve_s=0)))
    url = fleet.urls[1]

    async def go():
        lost = asyncio.Event()
        holder = ScoutClient(
            url, access_request=AccessRequest(claim=True), on_lost=lambda exc: lost.set()
        )
        await holder.connect()
        other = await PlainClient().open(url)
        fleet.cut_link(1)
        await asyncio.wait_for(lost.wait(), 5.0)
        seen = await status(url)
        before = fleet.ground_truth()
        reply = await other.request(pr(50, 50))  # 5 in per wheel: obeyed, the robot is free
        await other.until_motor(moving=True)
        stopped = await other.request(ws(10))
        with pytest.raises(RobotHeld) as held:  # the plain controller holds it now
            await holder.reconnect()
        other.close()
        return seen, before, reply, stopped, fleet.ground_truth(), str(held.value)

    seen, before, reply, stopped, after, held = aio(go())
    assert seen == "free" and reply[3] == 3 and stopped[3] == 31
    assert moved_m(before, after, 1) == pytest.approx(0.127, abs=0.005)
    assert "busy: the robot is held by another controller" in held


def test_a_holder_that_closes_its_link_leaves_no_reservation(make_fleet, aio):
    fleet = make_fleet(odometry_errors=False)
    url = fleet.urls[2]

    async def go():
        async with ScoutClient(url, access_request=AccessRequest(claim=True)) as holder:
            await holder.state()
        seen = await status(url)
        other = await PlainClient().open(url)
        reply = await other.request(VM_100_M50)
        await other.until_motor(moving=True)
        await other.request(ST)
        await other.until_motor(moving=False)
        other.close()
        return seen, reply

    seen, reply = aio(go())
    assert seen == "free" and reply[3] == 5


# -- a token bridge ----------------------------------------------------------------------------


@pytest.fixture
def serial_fleet(make_fleet):
    return make_fleet(serving=Serving("pty"), odometry_errors=False)


def test_a_token_bridge_refuses_an_unauthenticated_pr_and_obeys_its_st(serial_fleet, aio, tmp_path):
    secret = token_file(tmp_path, "a5" * 32)

    async def go():
        bridge = ScoutBridge(
            serial_fleet.urls[0], port=0, access=AccessRules(secret=hs.read_token_file(secret))
        )
        await bridge.start()
        url = f"socket://127.0.0.1:{bridge.port}"
        try:
            plain = await PlainClient().open(url)
            alone = await plain.request(
                pr(200, 200)
            )  # nobody holds it: still not without the secret
            async with ScoutClient(
                url, access_request=AccessRequest(claim=True, token_file=secret)
            ) as authed:
                await authed.velocity(0.1, 0.0)  # runs until told otherwise
                await plain.until_motor(moving=True)
                nak = await plain.request(pr(200, 200))
                stop = await plain.request(ST)  # anyone may stop it
                at_rest = await authed.wait_stopped(5.0)  # MotionTimeout if still running
            plain.close()
            return alone, nak, stop, at_rest, bridge.refused
        finally:
            await bridge.close()

    alone, nak, stop, at_rest, refused = aio(go())
    assert alone == NAK and nak == NAK and refused == 2
    assert stop[3] == 9 and len(stop) == 48  # st's own state packet
    assert not at_rest.moving


def test_a_wrong_secret_is_refused_and_the_secret_never_goes_on_the_wire(
    serial_fleet, aio, tmp_path, monkeypatch, caplog
):
    right = token_file(tmp_path, "right-secret-" + "7" * 20)
    wrong = token_file(tmp_path, "wrong-secret-" + "7" * 20, "wrong.token")
    sent: list[bytes] = []
    real_send = ScoutClient._send_line

    def recording(self, data: bytes) -> None:
        sent.append(data)
        real_send(self, data)

    monkeypatch.setattr(ScoutClient, "_send_line", recording)
    caplog.set_level(logging.WARNING, logger="micad.access")

    async def go():
        bridge = ScoutBridge(
            serial_fleet.urls[1], port=0, access=AccessRules(secret=hs.read_token_file(right))
        )
        await bridge.start()
        url = f"socket://127.0.0.1:{bridge.port}"
        try:
            before = serial_fleet.ground_truth()
            with pytest.raises(SecretRefused) as refused:
                await ScoutClient(
                    url, access_request=AccessRequest(claim=True, token_file=wrong)
                ).connect()
            async with ScoutClient(
                url, access_request=AccessRequest(claim=True, token_file=right)
            ) as authed:
                await authed.drive(0.05)
                await authed.wait_stopped(5.0)
            return str(refused.value), before, serial_fleet.ground_truth()
        finally:
            await bridge.close()

    message, before, after = aio(go())
    assert "refused the claim: the secret was not proved" in message and "wrong.token" in message
    assert moved_m(before, after, 1) == pytest.approx(0.05, abs=0.005)  # the right secret drives
    wire = b"".join(sent)
    assert wire.count(b"CLAIM") == 2
    for f in (right, wrong):
        assert hs.read_token_file(f) not in wire
    assert any("refused a claim" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize("through", ["simulated Scout", "scout-bridge"])
def test_a_plain_client_drives_without_token_outside_a_reservation(
    make_fleet, serial_fleet, aio, through
):
    async def go():
        bridge = None
        if through == "scout-bridge":
            fleet = serial_fleet
            bridge = ScoutBridge(fleet.urls[2], port=0)
            await bridge.start()
            url = f"socket://127.0.0.1:{bridge.port}"
        else:
            fleet = make_fleet(odometry_errors=False)
            url = fleet.urls[2]
        try:
            c = await PlainClient().open(url)
            state = await c.request(GS)
            before = fleet.ground_truth()
            moved = await c.request(pr(100, 100))
            done = await c.request(ws(10))
            after = fleet.ground_truth()
            turning = await c.request(VM_100_M50)
            await c.until_motor(moving=True)
            stop = await c.request(ST)
            await c.until_motor(moving=False)
            c.close()
            return state, moved, done, turning, stop, moved_m(before, after, 2)
        finally:
            if bridge is not None:
                await bridge.close()

    state, moved, done, turning, stop, distance = aio(go())
    assert len(state) == 48 and state[1:4] == bytes([0x2C, 0x00, 0x07])
    assert [moved[3], done[3], turning[3], stop[3]] == [3, 31, 5, 9]
    assert distance == pytest.approx(0.254, abs=0.005)  # pr(100, 100): 10 in per wheel


def test_a_documented_stream_is_never_taken_for_a_handshake(make_fleet, aio):
    fleet = make_fleet(odometry_errors=False)
    # conf_sn carries 17 payload bytes: let its first 15 spell the handshake's magic.
    order = hs.MAGIC + bytes([255, 255])
    conf_sn = ndirect(15, order)

    async def go():
        c = await PlainClient().open(fleet.urls[0])
        reply = await c.request(conf_sn)  # the very first bytes of the connection
        junk_then_gs = await c.request(b"MICAD-" + GS)  # mid-stream: garbage, then a frame
        c.close()
        return reply, junk_then_gs

    reply, gs = aio(go())
    assert reply[3] == 15 and len(reply) == 48 and gs[3] == 7
    assert hs.MAGIC[0] != 0x01 and 0x01 not in hs.line("CLAIM", "a" * 64, "-")


# -- the operator's commands during a run -------------------------------------------------------


def test_scout_state_answers_during_a_run_and_jog_is_refused_in_one_line(make_fleet, aio):
    fleet = make_fleet(odometry_errors=False)
    url = fleet.urls[0]

    async def cli(*args: str):
        proc = await asyncio.create_subprocess_exec(
            sys.executable,
            "-m",
            "runtime.cli",
            "scout",
            *args,
            cwd=ROOT,
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.PIPE,
        )
        out, err = await proc.communicate()
        return proc.returncode, out.decode(), err.decode()

    async def go():
        async with ScoutClient(
            url, access_request=AccessRequest(claim=True)
        ) as run:  # holds the robot, as a run does
            await run.set_watchdog(5.0)
            before = fleet.ground_truth()
            state = await cli("state", url)
            jog = await cli("jog", url, "--forward", "0.2")
            await run.state()  # the run's link is untouched
            return state, jog, moved_m(before, fleet.ground_truth(), 0)

    (s_code, s_out, s_err), (j_code, j_out, j_err), moved = aio(go(), 60.0)
    assert s_code == 0 and s_err == "" and s_out.startswith("pose      x ")
    assert j_code == 2 and j_out == "" and len(j_err.strip().splitlines()) == 1
    assert j_err.startswith(f"micad: error: {url}: busy: the robot is held by another controller")
    assert "jog does not move a robot another controller holds" in j_err
    assert moved < 1e-6


# -- token files and the fleet file --------------------------------------------------------------


def test_a_token_file_open_to_others_or_too_short_is_refused_by_name(tmp_path):
    loose = tmp_path / "loose.token"
    loose.write_text("x" * 40)
    loose.chmod(0o644)
    with pytest.raises(SettingsError, match="loose.token: .*chmod 600"):
        hs.read_token_file(loose)
    short = token_file(tmp_path, "short", "short.token")
    with pytest.raises(SettingsError, match="short.token: .*at least 16"):
        hs.read_token_file(short)
    with pytest.raises(SettingsError, match="not a regular file"):
        hs.read_token_file(tmp_path)
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(SettingsError, match="not a regular file"):
        hs.read_token_file(tmp_path / "fifo")


def test_the_fleet_names_a_token_file_per_robot_or_in_defaults_relative_to_itself(tmp_path):
    source = str(tmp_path / "lab" / "fleet.yaml")
    robots = [{"id": f"scout-{i}", "url": f"socket://10.0.0.{i}:65001"} for i in (1, 2, 3)]
    robots[2]["token_file"] = "/etc/micad/scout-3.token"
    data = {"format": "micad-fleet/1", "robots": robots, "defaults": {"token_file": "keys/t"}}
    fleet = fleet_from_dict(data, source)
    assert [r.token_file for r in fleet.robots] == [
        tmp_path / "lab" / "keys" / "t",
        tmp_path / "lab" / "keys" / "t",
        Path("/etc/micad/scout-3.token"),
    ]
    recorded = fleet_to_dict(fleet)["robots"][2]
    assert recorded["token_file"] == "/etc/micad/scout-3.token"  # the path, never the secret
    serial = {
        "format": "micad-fleet/1",
        "robots": [dict(robots[0], url="/dev/ttyUSB0"), *robots[1:]],
    }
    serial["robots"][0]["token_file"] = "t"
    with pytest.raises(FleetError, match=r"robots\[0\]\.token_file: applies to socket://"):
        fleet_from_dict(serial, source)


# -- readers cannot crowd out the holder -----------------------------------------------------------


def test_a_silent_holder_is_stopped_by_the_bridge_though_a_reader_keeps_polling(serial_fleet, aio):
    async def go():
        bridge = ScoutBridge(serial_fleet.urls[0], port=0)
        await bridge.start()
        url = f"socket://127.0.0.1:{bridge.port}"
        try:
            holder = ScoutClient(url, access_request=AccessRequest(claim=True))
            await holder.connect()
            await holder.set_watchdog(1.0)
            await holder.velocity(0.1, 0.0)  # then silence, the link kept open
            reader = await PlainClient().open(url)
            await reader.until_motor(moving=True)
            await reader.until_motor(moving=False)  # the reader's gs alone would feed the base
            reader.close()
            await holder.close()
        finally:
            await bridge.close()

    aio(go())
    assert serial_fleet.scouts[0].watchdog_fired == 0  # the bridge stopped it, not the base


def test_a_flooding_reader_is_closed_and_the_holder_is_still_answered(make_fleet, aio):
    fleet = make_fleet(odometry_errors=False)
    url = fleet.urls[1]

    async def go():
        async with ScoutClient(url, access_request=AccessRequest(claim=True)) as holder:
            u = urlsplit(url)
            reader, writer = await asyncio.open_connection(u.hostname, u.port)
            writer.write(GS * 500)  # pipelined, never read: more than a reader may have waiting
            await writer.drain()
            data = b""
            async with asyncio.timeout(10.0):
                while chunk := await reader.read(65536):
                    data += chunk
            writer.close()
            return len(data) // 48, await holder.state()

    answered, st = aio(go())
    assert answered < 500 and st.reply_type == 7


def test_a_readers_polls_do_not_feed_a_simulated_scouts_watchdog(make_fleet, aio):
    fleet = make_fleet(odometry_errors=False)

    async def go():
        async with ScoutClient(fleet.urls[2], access_request=AccessRequest(claim=True)) as holder:
            await holder.set_watchdog(1.0)
            await holder.velocity(0.1, 0.0)  # then silence, the link kept open
            reader = await PlainClient().open(fleet.urls[2])
            await reader.until_motor(moving=True)
            await reader.until_motor(moving=False)
            reader.close()

    aio(go())
    assert fleet.scouts[2].watchdog_fired == 1


def test_simulated_scouts_with_a_token_file_move_only_for_the_secret(make_fleet, aio, tmp_path):
    secret = token_file(tmp_path, "sim-secret-" + "3" * 20)
    fleet = make_fleet(
        odometry_errors=False,
        serving=Serving(access=AccessRules(secret=hs.read_token_file(secret))),
    )
    url = fleet.urls[0]

    async def go():
        plain = await PlainClient().open(url)
        nak = await plain.request(pr(100, 100))
        with pytest.raises(SecretRefused):
            await ScoutClient(
                url, access_request=AccessRequest(claim=True)
            ).connect()  # claiming without the secret
        before = fleet.ground_truth()
        async with ScoutClient(
            url, access_request=AccessRequest(claim=True, token_file=secret)
        ) as authed:
            await authed.drive(0.05)
            await authed.wait_stopped(5.0)
        stop = await plain.request(ST)
        plain.close()
        return nak, stop, moved_m(before, fleet.ground_truth(), 0)

    nak, stop, moved = aio(go())
    assert nak == NAK and stop[3] == 9 and moved == pytest.approx(0.05, abs=0.005)


@pytest.mark.parametrize("command", ["scout-bridge", "sim"])
def test_a_bad_token_file_on_the_command_line_is_one_line_and_exit_2(command, tmp_path, capsys):
    from runtime.cli import main

    loose = tmp_path / "loose.token"
    loose.write_text("x" * 40)
    loose.chmod(0o644)
    first = ["--serial", "/dev/null"] if command == "scout-bridge" else ["plans/scenes/lab.yaml"]
    assert main([command, *first, "--token-file", str(loose)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "loose.token" in err and "chmod 600" in err
