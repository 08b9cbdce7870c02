"""The run session (runtime/session.py): what a `RunRequest` is checked against before anything
moves, and what the run folder keeps of a session's inputs."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from plans.plan import content_hash, load_plan, plan_content, save_plan
from runtime.cli import main

ROOT = Path(__file__).resolve().parents[2]
OPEN_PLAN = ROOT / "plans" / "examples" / "open.yaml"


def uncertified_plan(path: Path):
    """The open plan with robot 0's target of step 5 moved 0.3 m off its disc: not certified."""
    plan = load_plan(OPEN_PLAN)
    k, s = 5, plan.steps[5]
    moved = ((s.robots[0][0] + 0.3, s.robots[0][1]), s.robots[1], s.robots[2])
    steps = plan.steps[:k] + (dataclasses.replace(s, robots=moved),) + plan.steps[k + 1 :]
    return save_plan(dataclasses.replace(plan, steps=steps), path)


def test_a_forged_certificate_beside_the_run_folders_is_not_trusted(tmp_path, capsys):
    plan = uncertified_plan(tmp_path / "bad.yaml")
    runs = tmp_path / "runs"
    forged = runs / ".certificates" / f"{content_hash(plan_content(plan))}.certificate.json"
    forged.parent.mkdir(parents=True)
    # what the certificate cache of earlier versions stored and trusted
    record = {
        "format": "micad-certificate/1",
        "plan_hash": content_hash(plan_content(plan)),
        "certified": True,
        "steps_checked": len(plan.steps),
        "first_failure": None,
        "reason": "",
    }
    forged.write_text(json.dumps(record))
    code = main(["run", str(plan.source), "--runs-dir", str(runs), "--speed", "max"])
    err = capsys.readouterr().err
    assert code == 2
    assert "step 5: not certified" in err
    assert [p.name for p in runs.iterdir()] == [".certificates"]  # no run folder was made


def interrupted_run(tmp_path: Path, fleet_file: Path, after_steps: int = 3):
    """The open plan on the simulated robots of `fleet_file`, closed loop over the shipped
    simulated cameras, as fast as they go, interrupted
    (as by Ctrl-C) once `after_steps` steps are done."""
    import asyncio

    from runtime.session import RunHooks, RunRequest, SimSettings, run_plan

    running = []

    def on_progress(done, steps, first, elapsed_s):
        if done == after_steps:
            asyncio.get_running_loop().call_soon(running[0].interrupt)

    hooks = RunHooks(on_progress=on_progress, on_started=lambda ex, sim: running.append(ex))
    request = RunRequest(
        OPEN_PLAN,
        fleet_path=fleet_file,
        closed_loop=True,
        runs_dir=tmp_path / "runs",
        sim=SimSettings(speed=None),
        hooks=hooks,
    )
    return run_plan(request)


def sim_fleet_file(path: Path, hard_cap_m: float = 0.1) -> Path:
    path.write_text(
        "format: micad-fleet/1\nrobots:\n"
        + "".join(f"  - {{id: scout-{i}, url: sim}}\n" for i in (1, 2, 3))
        + f"gating: {{hard_cap_m: {hard_cap_m}, fix_timeout_s: 5.0}}\n"  # a loaded machine
    )
    return path


def test_resume_alone_continues_with_the_run_s_fleet_and_another_fleet_is_refused(tmp_path, capsys):
    from runtime.records.journal import read_journal
    from runtime.run_output import format_summary

    fleet_file = sim_fleet_file(tmp_path / "fleet.yaml", hard_cap_m=0.09)
    first = interrupted_run(tmp_path, fleet_file)
    assert first.result.state == "canceled"
    resume_line = next(x for x in format_summary(first).splitlines() if x.startswith("resume:"))
    command = resume_line.split(None, 1)[1].split()
    assert command == ["micad", "run", "--resume", str(first.run_dir)]
    inputs = read_journal(first.run_dir).inputs
    assert [(i.session, i.robots, i.fleet_path) for i in inputs] == [
        (1, "in-process", str(fleet_file.resolve()))
    ]
    copy = (first.run_dir / inputs[0].fleet_copy).read_text()
    assert "hard_cap_m: 0.09" in copy
    # another fleet: one line, exit 2, the folder as it was
    before = sorted(p.name for p in first.run_dir.rglob("*"))
    journal_bytes = (first.run_dir / "journal.jsonl").read_bytes()
    other = sim_fleet_file(tmp_path / "other.yaml")
    code = main(["run", "--resume", str(first.run_dir), "--fleet", str(other), "--speed", "max"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "not " + str(other) in err[0]
    assert sorted(p.name for p in first.run_dir.rglob("*")) == before
    assert (first.run_dir / "journal.jsonl").read_bytes() == journal_bytes
    # the printed line, verbatim (plus the simulator's speed): the same fleet
    assert main(command[1:] + ["--speed", "max", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["state"] == "completed" and summary["steps_done"] == summary["steps"]
    inputs = read_journal(first.run_dir).inputs
    assert [(i.session, i.fleet_path) for i in inputs] == [
        (1, str(fleet_file.resolve())),
        (2, str(fleet_file.resolve())),
    ]
    assert main(["review", str(first.run_dir)]) == 0
    review = capsys.readouterr().out
    assert f"session 2: fleet {fleet_file.resolve()} (robots simulated in-process)" in review


def test_review_of_a_run_still_going_says_so_not_killed(tmp_path):
    from runtime.records.journal import Journal
    from runtime.records.recorder import Recorder
    from runtime.records.review import format_review, review_recording

    plan = load_plan(OPEN_PLAN)
    ids = ("scout-1", "scout-2", "scout-3")
    journal = Journal.create(
        OPEN_PLAN, plan_name="open", plan_hash=plan.hash, robot_ids=ids, root=tmp_path
    )
    recorder = Recorder(journal.recording_path, run_name=journal.run_dir.name, robot_ids=ids)
    try:
        recorder.log_plan(plan, plan_name="open")
        recorder.log_progress(1, len(plan.steps))
        going = review_recording(journal.run_dir)
        assert going.running and "still going" in format_review(going)
    finally:
        recorder.close()
        journal.close()
    done = review_recording(journal.run_dir)
    assert not done.running and "still going" not in format_review(done)


def test_a_rig_of_another_scene_is_refused_before_anything_starts(tmp_path, capsys):
    from calibration.rig import load_rig, save_rig

    rig = load_rig(ROOT / "plans" / "rigs" / "open.yaml")
    other = save_rig(dataclasses.replace(rig, scene="lab"), tmp_path / "rig" / "open.yaml")
    runs = tmp_path / "runs"
    code = main(["run", str(OPEN_PLAN), "--rig", str(other), "--runs-dir", str(runs)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "the rig serves scene 'lab'" in err[0] and "for scene 'open'" in err[0]
    assert not runs.exists()
