"""Grounded sessions, as an operator meets them: three simulated Scouts on TCP and the rig's
cameras as MJPEG over HTTP (`micad sim --cameras --write-rig`, tests/tools/wire_sim.py), driven by
`micad run` in its own process. A misplaced robot is refused before anything moves; a run cut
short (Ctrl-C mid-push, or `micad fleet stop` from another terminal) resumes with the command it
printed, verbatim, on the same robots, and completes with the guarantee held."""

from __future__ import annotations

import json
import math
import shlex
import signal
import subprocess
from pathlib import Path

import pytest

from runtime.records.journal import read_journal
from tests.tools.wire_sim import ROOT, WireLab, cli, micad_command

PLAN = ROOT / "plans" / "examples" / "open.yaml"
#: The simulator's speed factor: the robots drive twice as fast as real time (the cameras too).
SPEED = 2.0

pytestmark = pytest.mark.timeout(400)


def start_run(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [*micad_command(), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def wait_for_step(proc: subprocess.Popen, at_least: int) -> str:
    """Read the run's progress lines until one says `at_least` steps are done."""
    for line in proc.stderr:
        if line.startswith("step ") and int(line.split()[1].split("/")[0]) >= at_least:
            return line
    raise AssertionError(f"the run ended before step {at_least}: {proc.wait()}")


def resume_line(stdout: str) -> list[str]:
    """The printed `resume:` command, as argv for `micad` (its first word)."""
    line = next(x for x in stdout.splitlines() if x.startswith("resume:"))
    words = shlex.split(line.split(":", 1)[1])
    assert words[0] == "micad"
    return words[1:]


def robots_at(lab: WireLab) -> dict[str, tuple[float, float]]:
    truth = lab.fresh_truth()
    return {rid: truth[rid][:2] for rid in ("scout-1", "scout-2", "scout-3")}


def assert_completed_on_the_wire(lab: WireLab, done: subprocess.CompletedProcess, run_dir: Path):
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads(done.stdout)
    assert summary["state"] == "completed" and summary["steps_done"] == summary["steps"]
    assert summary["guarantee_held"] is True
    assert "sim" not in summary  # robots on the wire: no simulator in the run's process
    inputs = read_journal(run_dir).inputs
    assert {i.robots for i in inputs} == {"wire"}
    assert {i.fleet_path for i in inputs} == {str(lab.fleet.resolve())}
    assert {i.rig_path for i in inputs} == {str(lab.rig.resolve())}


def test_a_misplaced_robot_is_refused_before_anything_moves_and_the_jog_lines_place_it(tmp_path):
    with WireLab(tmp_path / "lab", speed=SPEED) as lab:
        assert lab.jog("scout-2", forward_m=0.35).returncode == 0
        before = robots_at(lab)
        runs = tmp_path / "runs"
        refused = cli(lab.run_args(PLAN, runs))
        assert refused.returncode == 2, refused.stderr
        text = refused.stderr
        assert "scout-2 stands at" in text and "placement tolerance 0.050 m" in text
        assert "scout-1 stands" not in text and "scout-3 stands" not in text
        jogs = [x.strip() for x in text.splitlines() if x.strip().startswith("micad scout jog")]
        assert jogs and all(lab.urls["scout-2"] in j for j in jogs)
        assert not runs.exists() or not any(runs.iterdir())  # no run folder
        png = tmp_path / "place.png"
        check = cli(
            ["fleet", "check", str(lab.fleet), str(PLAN), "--rig", str(lab.rig)]
            + ["--png", str(png)]
        )
        assert check.returncode == 2 and "scout-2 stands at" in check.stdout
        assert png.stat().st_size > 10_000
        after = robots_at(lab)
        for rid in before:  # nothing moved
            assert math.dist(before[rid], after[rid]) < 0.002, (rid, before[rid], after[rid])
        for j in jogs:  # the printed lines, verbatim
            assert cli(shlex.split(j)[1:]).returncode == 0
        placed = cli(["fleet", "check", str(lab.fleet), str(PLAN), "--rig", str(lab.rig)])
        lines = placed.stdout.split("placement (measured by the cameras):")[1].splitlines()
        stands = [x.strip() for x in lines if "stands at" in x]
        assert len(stands) == 3 and all(x.startswith("ok: ") for x in stands), placed.stdout


def test_ctrl_c_mid_push_then_the_printed_resume_line_completes_on_the_same_wire_robots(
    tmp_path,
):
    with WireLab(tmp_path / "lab", speed=SPEED) as lab:
        runs = tmp_path / "runs"
        proc = start_run(lab.run_args(PLAN, runs))
        wait_for_step(proc, 4)
        proc.send_signal(signal.SIGINT)  # while step 5 or so is under way (a push step)
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 130, err[-2000:]
        (run_dir,) = runs.iterdir()
        first = read_journal(run_dir)
        resume = resume_line(out)
        assert resume == ["run", "--resume", str(run_dir)]
        if first.stopped is not None:  # cut short mid-step: the poses where the robots stopped
            assert first.in_progress == first.last.step + 1
        done = cli([*resume, "--json"])  # verbatim (--json only changes what is printed)
        assert_completed_on_the_wire(lab, done, run_dir)


def test_fleet_stop_pauses_the_run_another_fleet_is_refused_and_the_resume_completes(tmp_path):
    with WireLab(tmp_path / "lab", speed=SPEED) as lab:
        runs = tmp_path / "runs"
        proc = start_run(lab.run_args(PLAN, runs))
        wait_for_step(proc, 3)
        # one press: mid-motion it cuts the motion short, between motions the robots'
        # listeners refuse the next one (drivers/scout/access.py, "A stop holds")
        assert lab.fleet_stop().returncode == 0
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 1, err[-2000:]
        state = next(x for x in out.splitlines() if x.startswith("state:"))
        (run_dir,) = runs.iterdir()
        assert "was stopped from outside at step" in state and len(state) <= 300, state
        contents = read_journal(run_dir)
        assert contents.in_progress is not None and contents.stopped is not None
        # another fleet: one line, exit 2, the run folder as it was
        other = tmp_path / "other.yaml"
        other.write_text(lab.fleet.read_text())
        journal = (run_dir / "journal.jsonl").read_bytes()
        refused = cli(["run", "--resume", str(run_dir), "--fleet", str(other)])
        assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1
        assert (run_dir / "journal.jsonl").read_bytes() == journal
        done = cli([*resume_line(out), "--json"])
        assert_completed_on_the_wire(lab, done, run_dir)
