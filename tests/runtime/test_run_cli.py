"""`micad run` as a process: Ctrl-C / SIGTERM stop every robot at once and leave a complete recording;
SIGKILL at any moment then `--resume` does every step exactly once; bad input exits 2 untouched."""

from __future__ import annotations

import json
import math
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_executive import IDS, push_plan, rows_of

from runtime.cli import main
from runtime.records.journal import read_journal
from runtime.records.review import read_rows, review_recording

ROOT = Path(__file__).resolve().parents[2]
#: Braking from the default 0.3 m/s at 0.3 m/s^2 (fleet defaults) covers v^2 / 2a = 0.15 m.
BRAKING_M = 0.15


def start_run(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "runtime.cli", "run", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for_steps(runs: Path, n: int, proc: subprocess.Popen, timeout_s: float = 120.0) -> Path:
    """The run folder once its journal holds `n` completed steps."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        for journal in runs.glob("*/journal.jsonl"):
            if journal.read_bytes().count(b'"kind":"step"') >= n:
                return journal.parent
        time.sleep(0.002)
    raise AssertionError(f"no {n} steps within {timeout_s} s")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_signal_stops_every_robot_and_flushes_the_recording(tmp_path, sig):
    plan = push_plan(tmp_path / "push.yaml", dx_m=1.2, n_push=8)
    runs = tmp_path / "runs"
    proc = start_run(
        str(plan.source), "--speed", "20", "--runs-dir", str(runs), "--json", "--no-guarantee"
    )
    run_dir = wait_for_steps(runs, 3, proc)
    time.sleep(0.03)  # into the next step's motion
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + sig, err
    summary = json.loads(out)
    assert summary["state"] == "canceled" and summary["steps_done"] < summary["steps"]

    rv = review_recording(summary["rrd"])
    assert not rv.truncated  # closed properly: footer written
    assert rv.state == "canceled"
    assert ("SIGINT" if sig == signal.SIGINT else "SIGTERM") in rv.state_changes[-1]["reason"]
    assert rv.final["stop_latency_s"] is not None  # measured (benchmarks/faults.py: its size)
    rows = read_rows(summary["rrd"])[0]
    canceled_at = rv.state_changes[-1]["time_s"]
    for rid in IDS:
        truth = rows_of(rows, f"sim/robots/{rid}")
        before = [r for r in truth if r.time_s <= canceled_at][-1].values
        final = truth[-1].values
        assert (
            math.hypot(final["x_m"] - before["x_m"], final["y_m"] - before["y_m"])
            <= BRAKING_M + 0.02
        )
        # at rest at the end: the last ground-truth samples agree
        prev = truth[-2].values
        assert math.hypot(final["x_m"] - prev["x_m"], final["y_m"] - prev["y_m"]) < 1e-3
        assert [r.values["TextLog:text"] for r in rows_of(rows, f"robots/{rid}/commands")][
            -1
        ].startswith("st()")
    contents = read_journal(run_dir)
    assert [s.step for s in contents.steps] == list(range(summary["steps_done"]))


# kill -9 at a step's boundary and inside a step's motion (fixed delays after the third step
# is journalled, so a failure reproduces)
@pytest.mark.parametrize("kill_delay_s", [0.0, 0.045], ids=["at-a-boundary", "mid-step"])
def test_sigkill_at_any_moment_then_resume_does_every_step_exactly_once(tmp_path, kill_delay_s):
    plan = push_plan(tmp_path / "push.yaml", dx_m=1.2, n_push=8)
    n = len(plan.steps)
    runs = tmp_path / "runs"
    proc = start_run(
        str(plan.source), "--speed", "20", "--runs-dir", str(runs), "--json", "--no-guarantee"
    )
    run_dir = wait_for_steps(runs, 3, proc)
    time.sleep(kill_delay_s)
    proc.kill()
    proc.communicate(timeout=10)
    before = read_journal(run_dir)
    done_before = len(before.steps)
    assert 3 <= done_before < n

    resumed = subprocess.run(
        [
            sys.executable,
            "-m",
            "runtime.cli",
            "run",
            str(plan.source),
            "--resume",
            str(run_dir),
            "--speed",
            "max",
            "--json",
            "--no-guarantee",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert resumed.returncode == 0, resumed.stderr
    summary = json.loads(resumed.stdout)
    assert set(summary) == {
        "state",
        "steps_done",
        "steps",
        "step_kinds",
        "duration_s",
        "run_dir",
        "rrd",
        "max_disc_radius_m",
        "closed_loop",
        "rig",
        "guarantee_held",
        "fixes",
        "smallest_slack_margin_m",
        "no_guarantee",
        "uncertified_steps",
        "sim",
        "plan",
    }
    # micad run closes the loop by default: the simulated open scene has a shipped rig
    assert summary["closed_loop"] is True and Path(summary["rig"]).name == "open.yaml"
    assert summary["state"] == "completed" and summary["steps_done"] == n == summary["steps"]
    assert summary["guarantee_held"] is False and summary["no_guarantee"] is True
    assert Path(summary["rrd"]).name == "recording-2.rrd"

    after = read_journal(run_dir)
    assert [s.step for s in after.steps] == list(range(n))  # none skipped, none twice
    assert after.resumes == 1
    assert (
        after.steps[:done_before] == before.steps
    )  # the first session's records kept as they were
    rows = read_rows(summary["rrd"])[0]
    begun = [r.step for r in rows_of(rows, "events") if r.values.get("kind") == "step"]
    assert begun == list(
        range(done_before, n)
    )  # the second session began right after the last completed step
    saved = before.steps[-1]
    for rid in IDS:  # the fresh simulated robots were placed at the saved beliefs
        first = rows_of(rows, f"sim/robots/{rid}")[0].values
        b = saved.belief(rid)
        assert math.hypot(first["x_m"] - b.x_m, first["y_m"] - b.y_m) < 1e-3
        assert first["heading_rad"] == pytest.approx(b.heading_rad, abs=1e-3)
    rv = review_recording(run_dir)  # both recordings; the first was cut short by the kill
    assert rv.truncated and rv.state == "completed" and rv.steps_done == n


def listeners(n: int) -> list[socket.socket]:
    socks = []
    for _ in range(n):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        s.listen()
        s.setblocking(False)
        socks.append(s)
    return socks


def test_bad_plan_exits_2_in_one_line_and_no_robot_is_connected(tmp_path, capsys):
    plan = push_plan(tmp_path / "push.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text(Path(plan.source).read_text().replace("kind: grasp", "kind: grab"))
    socks = listeners(3)
    fleet = tmp_path / "fleet.yaml"
    fleet.write_text(
        "format: micad-fleet/1\nrobots:\n"
        + "".join(
            f"  - {{id: r{i}, url: 'socket://127.0.0.1:{s.getsockname()[1]}'}}\n"
            for i, s in enumerate(socks)
        )
    )
    runs = tmp_path / "runs"
    code = main(["run", str(bad), "--fleet", str(fleet), "--runs-dir", str(runs)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith(f"micad: error: {bad}: steps[") and "kind" in err
    for s in socks:
        with pytest.raises(BlockingIOError):
            s.accept()  # nobody ever connected
        s.close()
    assert not runs.exists()


def test_bad_arguments_and_a_foreign_journal_exit_2(tmp_path, capsys):
    plan = push_plan(tmp_path / "push.yaml")
    assert (
        main(["run", str(plan.source), "--speed", "fast", "--runs-dir", str(tmp_path / "r")]) == 2
    )
    assert "--speed 'fast'" in capsys.readouterr().err
    other = tmp_path / "other"
    other.mkdir()
    (other / "journal.jsonl").write_text(
        '{"kind":"run","format":"micad-journal/1","plan_name":"x","plan_hash":"'
        + "0" * 64
        + '","robots":["scout-1","scout-2","scout-3"],"created":"2026"}\n'
    )
    assert main(["run", str(plan.source), "--resume", str(other)]) == 2
    assert "not for this plan" in capsys.readouterr().err
