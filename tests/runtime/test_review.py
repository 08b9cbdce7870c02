"""`micad review`: a recording written by the recorder is summarised from the file alone."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from test_recorder import IDS, Clock, make_plan

from runtime.cli import main
from runtime.records import review
from runtime.records.recorder import Recorder
from runtime.records.review import ReviewError, display_available, review_recording, viewer_command

ROOT = Path(__file__).resolve().parents[2]


def record_run(
    path: Path,
    *,
    steps_done: int,
    start_t: float = 0.0,
    first_step: int = 0,
    final: bool = True,
    state_from: str | None = None,
) -> None:
    """A run as the executive would record it: states, steps, beliefs, one rejected fix."""
    plan = make_plan(8)
    clock = Clock()
    clock.t = 0.0
    with Recorder(
        path, run_name="20250101T000000Z-lab", robot_ids=IDS, clock=clock, start_s=-start_t
    ) as rec:
        rec.log_plan(plan, plan_name="lab")
        rec.log_state(state_from, "underway", "robots connected")
        for k in range(first_step, first_step + steps_done):
            clock.t = 1.25 * (k - first_step + 1)
            s = plan.steps[k]
            rec.log_step(
                k, object_pose=s.object, targets=s.robots, kind=s.kind, steps=len(plan.steps)
            )
            for i, rid in enumerate(IDS):
                rec.log_belief(rid, (*s.robots[i], 0.0), 0.002 * (k + 1) * (i + 1))
            for i, rid in enumerate(IDS):
                rec.log_guarantee(
                    rid,
                    {
                        "radius_m": 0.002,
                        "growth_m": 0.001,
                        "margin_m": 0.005 - 0.001 * k - 0.0001 * i,
                        "held": True,
                        "claim": "cage" if k else "none",
                        "hard_cap_m": 0.1,
                        "start_slack_m": 0.01,
                        "target_slack_m": 0.01,
                    },
                    kind="go",
                )
            if k == 2:
                rec.log_fix_attempt(
                    {
                        "robot_id": "scout-1",
                        "step": k,
                        "phase": "before-step",
                        "status": "accepted",
                        "reason": "inside",
                        "radius_before_m": 0.011,
                        "radius_after_m": 0.001,
                        "fix": {
                            "robot_id": "scout-1",
                            "x_m": 1.0,
                            "y_m": 1.0,
                            "heading_rad": 0.0,
                            "bound_m": 0.001,
                            "time_s": 1.0,
                        },
                    }
                )
            if k == 3:
                rec.log_fix_attempt(
                    {
                        "robot_id": "scout-2",
                        "step": k,
                        "phase": "before-step",
                        "status": "rejected",
                        "reason": "fix 0.04 m from the believed position, outside the disc",
                        "radius_before_m": 0.011,
                        "radius_after_m": 0.011,
                        "fix": {
                            "robot_id": "scout-2",
                            "x_m": 1.0,
                            "y_m": 1.0,
                            "heading_rad": 0.0,
                            "bound_m": 0.003,
                            "time_s": 1.0,
                        },
                    }
                )
                rec.log_event("scout-3 bumper pressed", level="WARN")
            rec.log_progress(k + 1, len(plan.steps))
        if final:
            rec.log_state("underway", "completed", "all steps done")
            rec.log_summary(
                {
                    "state": "completed",
                    "steps_done": first_step + steps_done,
                    "sim": {"object_final_error_m": 0.0312, "object_final_error_rad": 0.015},
                }
            )


def test_review_reports_plan_steps_duration_states_fixes_and_final_errors(tmp_path):
    p = tmp_path / "run.rrd"
    record_run(p, steps_done=8)
    rv = review_recording(p)
    assert (rv.plan_name, rv.scene, rv.plan_hash, rv.steps, rv.steps_done) == (
        "lab",
        "lab",
        "f" * 64,
        8,
        8,
    )
    assert rv.run_name == "20250101T000000Z-lab" and rv.robots == IDS
    assert rv.duration_s == pytest.approx(10.0)
    assert [(c["from"], c["to"]) for c in rv.state_changes] == [
        (None, "underway"),
        ("underway", "completed"),
    ]
    assert rv.state == "completed"
    assert len(rv.rejected_fixes) == 1 and rv.rejected_fixes[0]["robot_id"] == "scout-2"
    assert rv.rejected_fixes[0]["step"] == 3 and rv.rejected_fixes[0]["time_s"] == pytest.approx(
        5.0
    )
    assert rv.warnings == ("step 3: scout-3 bumper pressed",)
    assert rv.max_disc_radius_m == pytest.approx(
        {"scout-1": 0.016, "scout-2": 0.032, "scout-3": 0.048}
    )
    assert rv.sim_final == {"object_final_error_m": 0.0312, "object_final_error_rad": 0.015}
    assert not rv.truncated
    assert {"world/plan/micads", "world/robots/scout-1/believed", "events"} <= set(rv.entities)
    assert rv.fixes == {"asked": 2, "accepted": 1, "rejected": 1, "none": 0}
    # the least room left by any robot-step with a claim (step 0 has none): step 7, scout-3
    assert rv.smallest_slack_margin_m == pytest.approx(0.005 - 0.007 - 0.0002)
    assert rv.guarantee_held is True
    text = review.format_review(rv)
    assert "fixes:     asked 2, accepted 1, rejected 1, none 0" in text
    assert "smallest slack margin -2.200 mm" in text
    assert (
        "steps:     8 of 8 steps (1 approach, 7 push) done" in text
        and "rejected fixes: 1" in text
        and "object_final_error_m = 0.0312" in text
    )


def test_cli_json_is_machine_readable(tmp_path, capsys):
    p = tmp_path / "run.rrd"
    record_run(p, steps_done=5, final=False)
    assert main(["review", str(p), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["steps_done"] == 5 and out["steps"] == 8 and out["state"] == "underway"
    assert out["step_kinds"] == {"approach": 1, "push": 7, "grasp": 0}
    assert out["fixes"]["asked"] == 2 and out["smallest_slack_margin_m"] == pytest.approx(0.0008)
    assert out["sim_final"] == {} and out["duration_s"] == pytest.approx(6.25)
    assert out["rejected_fixes"][0]["reason"].startswith("scout-2: fix rejected")


def test_cli_text_says_final_errors_are_missing_for_an_unfinished_run(tmp_path, capsys):
    p = tmp_path / "run.rrd"
    record_run(p, steps_done=2, final=False)
    assert main(["review", str(p)]) == 0
    out = capsys.readouterr().out
    assert "steps:     2 of 8 steps (1 approach, 7 push) done" in out
    assert "final errors: not recorded" in out


def test_a_run_folder_reviews_the_first_run_and_its_resume_together(tmp_path):
    record_run(tmp_path / "recording.rrd", steps_done=3, final=False)
    record_run(
        tmp_path / "recording-2.rrd", steps_done=5, first_step=3, start_t=3.75, state_from="paused"
    )
    rv = review_recording(tmp_path)
    assert rv.steps_done == 8 and rv.state == "completed"
    assert rv.duration_s == pytest.approx(3.75 + 6.25)
    assert [c["to"] for c in rv.state_changes] == ["underway", "underway", "completed"]


@pytest.mark.parametrize(
    "make,message",
    [
        (None, r"no such recording"),
        (lambda p: p.write_bytes(b""), r"not a readable rerun recording"),
        (
            lambda p: p.write_bytes(b"garbage, not a recording\n" * 10),
            r"not a readable rerun recording",
        ),
    ],
)
def test_missing_or_corrupt_recording_is_one_line_exit_2(tmp_path, capsys, make, message):
    p = tmp_path / "bad.rrd"
    if make:
        make(p)
    assert main(["review", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("micad: error: ") and str(p) in err and "\n" not in err
    with pytest.raises(ReviewError, match=message):
        review_recording(p)


def test_a_rerun_file_of_something_else_is_refused(tmp_path):
    import rerun as rr

    p = tmp_path / "other.rrd"
    rec = rr.RecordingStream("someone-else")
    rec.save(p)
    rec.log("points", rr.Points2D([[0, 0]]))
    rec.flush()
    rec.disconnect()
    with pytest.raises(ReviewError, match=r"not a micad run recording"):
        review_recording(p)


def test_empty_run_folder_is_refused(tmp_path):
    with pytest.raises(ReviewError, match=r"no recording in this folder"):
        review_recording(tmp_path)


RECORDER_CHILD = textwrap.dedent("""
    import sys
    sys.path[:0] = [sys.argv[1], sys.argv[1] + "/tests/runtime"]
    from runtime.records.recorder import Recorder
    from test_recorder import IDS, make_plan
    plan = make_plan(400)
    rec = Recorder(sys.argv[2], run_name="killed", robot_ids=IDS)
    rec.log_plan(plan, plan_name="lab")
    rec.log_state(None, "underway", "go")
    for k, s in enumerate(plan.steps):
        rec.log_step(k, object_pose=s.object, targets=s.robots, steps=len(plan.steps))
        for i, rid in enumerate(IDS):
            rec.log_belief(rid, (*s.robots[i], 0.0), 0.001 * k)
        rec.log_progress(k + 1, len(plan.steps))  # flushes: step k is in the file
        print(k + 1, flush=True)
""")


def test_recording_of_a_run_killed_with_sigkill_is_salvaged_and_reviewed(tmp_path):
    p = tmp_path / "recording.rrd"
    child = subprocess.Popen(
        [sys.executable, "-c", RECORDER_CHILD, str(ROOT), str(p)], stdout=subprocess.PIPE, text=True
    )
    done = 0
    try:
        for line in child.stdout:
            done = int(line)
            if done >= 12:
                break
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait(timeout=30)
        child.stdout.close()
    rv = review_recording(p)
    assert rv.truncated and rv.plan_name == "lab" and rv.steps == 400
    assert rv.steps_done >= done  # everything flushed before the kill was recovered
    assert rv.state == "underway"
    assert "cut short" in review.format_review(rv)


def test_open_without_a_display_says_why_and_still_reviews(tmp_path, capsys, monkeypatch):
    p = tmp_path / "run.rrd"
    record_run(p, steps_done=1, final=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(review.sys, "platform", "linux")
    started = []
    monkeypatch.setattr(review, "open_viewer", started.append)
    assert main(["review", str(p), "--open"]) == 0
    captured = capsys.readouterr()
    assert "steps:     1 of 8 steps (1 approach, 7 push) done" in captured.out
    assert "cannot open the viewer: no display" in captured.err and started == []
    monkeypatch.setenv("DISPLAY", ":0")
    assert main(["review", str(p), "--open"]) == 0
    assert started == [p]


def test_display_detection():
    assert display_available({}, "linux")[0] is False
    assert display_available({"DISPLAY": ":1"}, "linux") == (True, "")
    assert display_available({"WAYLAND_DISPLAY": "wayland-0"}, "linux") == (True, "")
    assert display_available({}, "darwin") == (True, "")


def test_viewer_command_runs_the_rerun_cli_shipped_with_the_sdk(tmp_path):
    cmd = viewer_command(tmp_path / "x.rrd")
    assert cmd[-1] == str(tmp_path / "x.rrd")
    done = subprocess.run([*cmd[:-1], "--version"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "rerun" in done.stdout.lower()


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_recording_cut_anywhere_in_its_last_quarter_is_reviewed_up_to_the_cut(tmp_path):
    """A file cut at any byte (disk full, power loss), inside a message or between two, is read up
    to the cut and marked cut short, whether this rerun raises on the torn message (older SDKs)
    or stops before it (0.46 and later)."""
    full = tmp_path / "full.rrd"
    record_run(full, steps_done=8)
    data = full.read_bytes()
    cut = tmp_path / "cut.rrd"
    # offsets spread over the last quarter, odd so most land inside a message
    for n in range(len(data) * 3 // 4, len(data) - 1, max(1, len(data) // 40) | 1):
        cut.write_bytes(data[:n])
        rv = review_recording(cut)
        assert rv.truncated and rv.plan_name == "lab", f"cut at byte {n} of {len(data)}"
        assert 0 < rv.steps_done <= 8, f"cut at byte {n} of {len(data)}"


KILLED_RUN_CHILD = textwrap.dedent("""
    import sys
    sys.path.insert(0, sys.argv[1])
    import rerun as rr
    from runtime.records import recorder
    from runtime.cli import main

    def announce(cls, name):  # tell the parent the moment `name` has run, then carry on
        inner = getattr(cls, name)

        def wrapper(self, *args, **kwargs):
            inner(self, *args, **kwargs)
            print("opened", flush=True)

        setattr(cls, name, wrapper)

    if sys.argv[2] == "save":
        announce(rr.RecordingStream, "save")  # the .rrd file has just been created
    else:
        announce(recorder.Recorder, "__init__")  # the recorder is made
    sys.exit(main(["run", sys.argv[1] + "/plans/examples/lab.yaml", "--speed", "max",
                   "--runs-dir", sys.argv[3]]))
""")


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
@pytest.mark.parametrize("moment", ["save", "recorder"])
def test_a_run_killed_right_after_it_started_is_reviewed_with_what_it_saved(
    tmp_path, capsys, moment
):
    """`micad run` SIGKILLed the moment its recording file exists (or its recorder is made):
    review reads it, says it was cut short, names the run and robots once they were written,
    and says how far the run got when its plan had not been logged yet."""
    runs = tmp_path / "runs"
    child = subprocess.Popen(
        [sys.executable, "-c", KILLED_RUN_CHILD, str(ROOT), moment, str(runs)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert child.stdout.readline().strip() == "opened"
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait(timeout=60)
        child.stdout.close()
    (run_dir,) = [p for p in runs.iterdir() if not p.name.startswith(".")]  # not .certificates
    rv = review_recording(run_dir)
    assert rv.truncated and rv.steps_done == 0 and rv.state in (None, "queued", "underway")
    if moment == "recorder":  # the identity is written before the recorder returns
        assert rv.run_name == run_dir.name and rv.robots == IDS and rv.started_utc
    # named from the recording, or (killed before it logged its plan) from the run's journal
    assert rv.plan_name == "lab"
    if rv.steps is None:
        assert rv.note and "killed" in rv.note
    else:
        assert rv.note is None
    assert main(["review", str(run_dir)]) == 0
    out = capsys.readouterr().out
    assert "cut short" in out and (rv.note is None or rv.note in out)
