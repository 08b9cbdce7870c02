"""`micad sim`, `micad scout ping|state` as an operator uses them."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from drivers.scout.client import ScoutClient
from drivers.sim.fleet import Serving
from runtime.cli import main

pytestmark = pytest.mark.timeout(60)
ROOT = Path(__file__).resolve().parents[2]


def test_scout_state_json_reports_the_simulated_robots_odometry(make_fleet, capsys):
    fleet = make_fleet()
    assert main(["scout", "state", fleet.urls[1], "--json"]) == 0
    state = json.loads(capsys.readouterr().out)
    assert state["x_m"] == 0.0 and state["moving"] is False
    assert len(state["sonar_m"]) == 16
    assert state["battery_v"] == pytest.approx(12.09, abs=0.01)


def test_scout_state_text_and_ping_talk_to_one_robot(make_fleet, capsys):
    fleet = make_fleet(serving=Serving("pty"))
    assert main(["scout", "state", fleet.urls[0]]) == 0
    out = capsys.readouterr().out
    assert "heading" in out and "battery" in out
    assert main(["scout", "ping", fleet.urls[0], "--count", "3"]) == 0
    assert "3 replies" in capsys.readouterr().out


def test_scout_state_on_a_dead_address_is_one_line_and_exit_3(capsys):
    assert main(["scout", "state", "socket://127.0.0.1:1", "--timeout", "0.5"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("micad: error: socket://127.0.0.1:1: cannot open")


def test_sim_with_a_missing_scene_is_a_user_error(tmp_path, capsys):
    assert main(["sim", str(tmp_path / "nope.yaml")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_sim_rejects_a_bad_speed(capsys):
    assert main(["sim", str(ROOT / "plans/scenes/lab.yaml"), "--speed", "fast"]) == 2
    assert "--speed" in capsys.readouterr().err


def test_micad_sim_serves_three_robots_until_ctrl_c(aio):
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "runtime.cli",
            "sim",
            str(ROOT / "plans/scenes/lab.yaml"),
            "--base-port",
            "0",
            "--speed",
            "max",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        lines = [proc.stdout.readline() for _ in range(4)]
        urls = [line.split()[1] for line in lines[:3]]
        assert all(u.startswith("socket://127.0.0.1:") for u in urls), lines
        assert "(0.600, 0.600)" in lines[0]  # the scene's robots_start

        async def ask():
            async with ScoutClient(urls[2]) as scout:
                await scout.drive(0.2)
                return await scout.wait_stopped(5.0)

        st = aio(ask())
        assert st.x_m == pytest.approx(0.2, abs=0.02)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
