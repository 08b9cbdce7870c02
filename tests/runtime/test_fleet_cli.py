"""`micad fleet check|stop` and `micad scout stop|jog` against simulated Scouts over TCP (and a
scout-bridge in front of a simulated serial line): a stop reaches robots a run holds, a jog is
refused while one does, the placement picture is readable."""

from __future__ import annotations

import asyncio
import math
import os
import stat
import subprocess
import sys
import threading
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from drivers.scout.bridge import ScoutBridge
from drivers.scout.client import AccessRequest, ScoutClient
from drivers.sim.fleet import Serving, SimulatedFleet
from plans.plan import load_plan
from runtime.cli import main

pytestmark = pytest.mark.timeout(90)

ROOT = Path(__file__).resolve().parents[2]
PLAN = ROOT / "plans" / "examples" / "lab.yaml"


@pytest.fixture(scope="module")
def plan():
    return load_plan(PLAN)


@pytest.fixture
def sim(plan):
    with SimulatedFleet(plan.scene, [tuple(p) for p in plan.steps[0].robots], speed=None) as f:
        yield f


def write_fleet(tmp_path: Path, urls) -> Path:
    path = tmp_path / "fleet.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "format": "micad-fleet/1",
                "robots": [{"id": f"scout-{i + 1}", "url": u} for i, u in enumerate(urls)],
                "timeouts": {"connect_s": 2.0, "reply_s": 0.5},
            }
        )
    )
    return path


class HeldRobot:
    """A controller on its own thread that holds one robot (it claims it, as a run does), drives
    it and keeps its link."""

    def __init__(self, url: str, v_mps: float = 0.0):
        self.url, self.v_mps = url, v_mps
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.client: ScoutClient | None = None

    def call(self, coro_fn):
        return asyncio.run_coroutine_threadsafe(coro_fn(), self.loop).result(10)

    def __enter__(self):
        self.thread.start()

        async def start():
            self.client = ScoutClient(self.url, access_request=AccessRequest(claim=True))
            await self.client.connect()
            if self.v_mps:
                await self.client.velocity(self.v_mps, 0.0)
            return await self.client.state()

        self.call(start)
        return self

    def state(self):
        return self.call(lambda: self.client.state())

    def __exit__(self, *exc):
        async def finish():
            await self.client.stop()
            await self.client.close()

        self.call(finish)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)
        self.loop.close()


def test_fleet_check_prints_placements_and_draws_them_readably(sim, tmp_path, capsys):
    fleet = write_fleet(tmp_path, sim.urls)
    png = tmp_path / "place.png"
    old = os.umask(0o022)
    try:
        assert main(["fleet", "check", str(fleet), str(PLAN), "--png", str(png)]) == 0
    finally:
        os.umask(old)
    out = capsys.readouterr().out
    assert "scout-1  at x 0.600 m, y 0.600 m, facing +x (heading 0.0 deg)" in out
    assert f"then:  micad run {PLAN} --fleet {fleet}" in out
    assert stat.S_IMODE(png.stat().st_mode) == 0o644  # readable by the rest of the lab
    img = cv2.imread(str(png), cv2.IMREAD_COLOR)
    assert img is not None and img.shape[1] > 1200
    ink = np.any(img < 200, axis=2)
    assert ink[5:50, :].any()  # the title is inside the image, in the top band
    assert not ink[:, -3:].any() and not ink[-3:, :].any()  # nothing runs off the right/bottom
    assert ink[60:300, -280:].any()  # the legend, in the right margin


def test_fleet_check_names_a_busy_robot_in_one_line_and_exits_2(sim, tmp_path, capsys):
    fleet = write_fleet(tmp_path, sim.urls)
    with HeldRobot(sim.urls[1]):
        code = main(["fleet", "check", str(fleet), str(PLAN)])
    captured = capsys.readouterr()
    assert code == 2
    problems = [line for line in captured.out.splitlines() if line.startswith("  scout-2 (")]
    assert len(problems) == 1 and "busy: another controller holds it" in problems[0]
    assert "link lost" not in captured.err  # the driver's own warning is not repeated


def test_fleet_stop_reaches_a_robot_a_controller_holds_and_leaves_its_link_up(sim, tmp_path):
    fleet = write_fleet(tmp_path, sim.urls)
    with HeldRobot(sim.urls[0], v_mps=0.1) as held:
        assert held.state().moving
        proc = subprocess.run(
            [sys.executable, "-m", "runtime.cli", "fleet", "stop", str(fleet)],
            capture_output=True,
            text=True,
            cwd=ROOT,
            timeout=60,
        )
        assert proc.returncode == 0, proc.stderr
        lines = proc.stdout.splitlines()
        assert len(lines) == 3 and all(" stopped (st answered in " in line for line in lines)
        after = held.state()  # the holder's link survived the stop
    assert after.v_mps < 0.1
    assert sim._endpoints[0].stops == 1 and sim._endpoints[0].refused == 0


def test_scout_jog_is_refused_while_another_controller_holds_the_robot(sim, capsys):
    before = sim.ground_truth().robot_poses[2]
    with HeldRobot(sim.urls[2]):
        code = main(["scout", "jog", sim.urls[2], "--forward", "0.2"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"micad: error: {sim.urls[2]}: busy") and "jog does not move" in err
    after = sim.ground_truth().robot_poses[2]
    assert math.hypot(after[0] - before[0], after[1] - before[1]) < 1e-3


def test_scout_jog_moves_a_free_robot_by_the_distance_and_angle_asked(sim, capsys):
    x0, y0, h0 = sim.ground_truth().robot_poses[0]
    assert main(["scout", "jog", sim.urls[0], "--forward", "0.2", "--speed", "0.3"]) == 0
    assert main(["scout", "jog", sim.urls[0], "--turn", "90", "--speed", "0.3"]) == 0
    x1, y1, h1 = sim.ground_truth().robot_poses[0]
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(0.2, abs=0.01)
    assert math.degrees(math.remainder(h1 - h0, 2 * math.pi)) == pytest.approx(90, abs=2)
    out = capsys.readouterr().out
    assert "forward +0.200 m: odometry says moved 0.20" in out


def test_scout_stop_goes_through_scout_bridge_while_a_controller_holds_it(plan, capsys):
    with SimulatedFleet(plan.scene, speed=None, serving=Serving("pty")) as sim:
        loop = asyncio.new_event_loop()
        thread = threading.Thread(target=loop.run_forever, daemon=True)
        thread.start()
        bridge = ScoutBridge(sim.urls[0], port=0)
        asyncio.run_coroutine_threadsafe(bridge.start(), loop).result(10)
        url = f"socket://127.0.0.1:{bridge.port}"
        try:
            with HeldRobot(url, v_mps=0.1) as held:
                assert main(["scout", "stop", url]) == 0
                assert held.state().v_mps < 0.1  # stopped, and the holder still talks to it
        finally:
            asyncio.run_coroutine_threadsafe(bridge.close(), loop).result(10)
            loop.call_soon_threadsafe(loop.stop)
            thread.join(5)
            loop.close()
    assert capsys.readouterr().out.startswith(f"{url}  stopped (st answered in ")


def test_fleet_stop_names_a_robot_it_could_not_tell_and_exits_3(sim, tmp_path, capsys):
    fleet = write_fleet(tmp_path, [sim.urls[0], sim.urls[1], "socket://127.0.0.1:9"])
    assert main(["fleet", "stop", str(fleet)]) == 3
    last = capsys.readouterr().out.splitlines()[-1]
    assert last.startswith("scout-3  socket://127.0.0.1:9  NOT STOPPED: refused")


@pytest.mark.parametrize(
    "args,message",
    [
        (["fleet", "stop", "plans/fleets/lab-example.yaml"], None),
        (["fleet", "check", "plans/fleets/lab-example.yaml", "--png", "x.png"], "give PLAN.yaml"),
    ],
)
def test_fleet_misuse_is_one_line_and_exit_2(args, message, tmp_path):
    if message is None:  # a fleet of simulated robots has nothing to stop from outside
        fleet = tmp_path / "sim.yaml"
        fleet.write_text(
            "format: micad-fleet/1\nrobots: [{id: a, url: sim}, {id: b, url: sim}, {id: c, url: sim}]\n"
        )
        args = ["fleet", "stop", str(fleet)]
        message = "the robots are `sim`"
    proc = subprocess.run(
        [sys.executable, "-m", "runtime.cli", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and message in proc.stderr


def _raw_exchange(url: str, chunks: list[bytes], replies: int, timeout_s: float = 5.0) -> list[int]:
    """Send `chunks` on a fresh TCP connection; the types of the first `replies` frames back."""
    import socket
    from urllib.parse import urlsplit

    from drivers.scout.protocol import FrameParser

    u = urlsplit(url)
    parser, types = FrameParser(), []
    with socket.create_connection((u.hostname, u.port), timeout=timeout_s) as s:
        for c in chunks:
            s.sendall(c)
        while len(types) < replies:
            got = s.recv(4096)
            if not got:
                break
            parser.feed(got)
            while (f := parser.next_frame()) is not None:
                types.append(f.type)
    return types


def test_a_second_connection_is_answered_its_reads_and_st_and_refused_its_motion(sim):
    from drivers.scout.access import ST_FRAME
    from drivers.scout.protocol import GS, NAK, ST, command, frame_bytes

    with HeldRobot(sim.urls[1], v_mps=0.1) as held:
        # st split across two writes is still one st; the gs after it is answered too.
        types = _raw_exchange(sim.urls[1], [ST_FRAME[:3], ST_FRAME[3:], frame_bytes(GS)], 2)
        assert types == [ST, GS]
        # A motion command from a connection that does not hold the robot: NAK, nothing else.
        assert _raw_exchange(sim.urls[1], [command("vm", 300, 300, 0).encode()], 1) == [NAK]
        assert held.state().v_mps < 0.1  # stopped by the first connection's st, not restarted
    assert sim._endpoints[1].stops == 1 and sim._endpoints[1].refused == 1
