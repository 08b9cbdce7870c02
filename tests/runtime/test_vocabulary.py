"""One vocabulary: every command says a plan's step count the same way ("108 steps (7 approach,
100 push, 1 grasp)", JSON "steps" + "step_kinds"), robots are called by their fleet ids, and
progress written into a log is whole lines."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

from plans.plan import Step, load_plan, save_plan
from plans.step_counts import StepCounts, count_steps, plan_step_counts
from runtime.cli import main
from runtime.commands.sim import _format_truth
from runtime.robot_names import fleet_robot_ids, name_robots

ROOT = Path(__file__).resolve().parents[2]
LAB = ROOT / "plans" / "examples" / "lab.yaml"
OPEN_SCENE = ROOT / "plans" / "scenes" / "open.yaml"
DEFAULT_IDS = ("scout-1", "scout-2", "scout-3")


def test_the_lab_plan_is_phrased_with_every_kind_in_plan_order():
    counts = plan_step_counts(load_plan(LAB))
    assert counts.phrase() == "108 steps (7 approach, 100 push, 1 grasp)"
    assert counts.to_json() == {
        "steps": 108,
        "step_kinds": {"approach": 7, "push": 100, "grasp": 1},
    }
    assert counts.progress(12) == "12 of 108 steps (7 approach, 100 push, 1 grasp) done"
    assert StepCounts.from_json(json.loads(json.dumps(counts.to_json()))) == counts
    assert StepCounts.from_json({"steps": 108}).phrase() == "108 steps"  # an older summary


def test_kinds_with_no_step_are_left_out_of_the_phrase_but_kept_as_json_keys():
    counts = count_steps(["grasp", "approach"])  # any order in, plan order out
    assert counts.phrase() == "2 steps (1 approach, 1 grasp)"
    assert counts.to_json()["step_kinds"] == {"approach": 1, "push": 0, "grasp": 1}
    assert count_steps(["push"]).phrase() == "1 step (1 push)"
    assert count_steps([]).phrase() == "0 steps"
    # a kind this code does not know is still counted, after the known ones
    assert count_steps(["push", "wait"]).phrase() == "2 steps (1 push, 1 wait)"


def test_plan_verify_and_show_say_the_same_step_count_for_the_same_plan(tmp_path, capsys):
    out = tmp_path / "open.yaml"
    assert main(["plan", str(OPEN_SCENE), "-o", str(out)]) == 0
    planned = capsys.readouterr().out
    phrase = plan_step_counts(load_plan(out)).phrase()
    assert phrase.startswith(f"{len(load_plan(out).steps)} steps (1 approach, ")
    assert f"wrote {out}: {phrase} over " in planned
    assert main(["verify", str(out), "--jobs", "1"]) == 0
    assert f"certified: {phrase};" in capsys.readouterr().out
    assert main(["show", str(out), "--png", str(tmp_path / "open.png"), "--px-per-m", "40"]) == 0
    assert f"): {phrase}, the object drawn at" in capsys.readouterr().out


def test_plan_and_verify_json_report_steps_and_step_kinds_alike(tmp_path, capsys):
    out = tmp_path / "open.yaml"
    assert main(["plan", str(OPEN_SCENE), "-o", str(out), "--json"]) == 0
    planned = json.loads(capsys.readouterr().out)
    assert main(["verify", str(out), "--json", "--jobs", "1"]) == 0
    verified = json.loads(capsys.readouterr().out)
    expected = plan_step_counts(load_plan(out)).to_json()
    for report in (planned, verified):
        assert {k: report[k] for k in ("steps", "step_kinds")} == expected
    # the keys scripts already read keep their meaning: the moves the judge checked
    assert verified["steps_checked"] == expected["steps"] - 1


def test_the_margin_table_and_attempts_count_push_steps_by_that_name(tmp_path, capsys):
    out = tmp_path / "open.yaml"
    assert main(["plan", str(OPEN_SCENE), "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    pushes = report["step_kinds"]["push"]
    assert report["attempts"][-1].endswith(f"planned, {pushes} push steps")
    assert main(["plan", str(OPEN_SCENE), "-o", str(out)]) == 0
    assert "margin (mm)" not in capsys.readouterr().out  # the table is asked for
    assert main(["plan", str(OPEN_SCENE), "-o", str(out), "--margins"]) == 0
    assert "margin (mm)   push steps   m/push step" in capsys.readouterr().out


def test_robots_are_named_by_the_fleet_ids_and_by_the_built_in_fleet_without_one(tmp_path):
    assert fleet_robot_ids() == DEFAULT_IDS
    fleet = tmp_path / "fleet.yaml"
    fleet.write_text(
        yaml.safe_dump(
            {"format": "micad-fleet/1", "robots": [{"id": i, "url": "sim"} for i in "abc"]}
        )
    )
    assert fleet_robot_ids(fleet) == ("a", "b", "c")
    text = "robot 0 starts 1e-3 m outside its disc; robot 2's target; discs of robot 1; robot 7"
    assert name_robots(text, DEFAULT_IDS) == (
        "scout-1 starts 1e-3 m outside its disc; scout-3's target; discs of scout-2; robot 7"
    )


def _broken_copy(tmp_path: Path) -> Path:
    """The lab plan with robot 1's target of the first push moved 5 cm out of its disc."""
    plan = load_plan(LAB)
    k = next(i for i, s in enumerate(plan.steps) if s.kind == "push")
    s = plan.steps[k]
    robots = list(s.robots)
    robots[1] = (robots[1][0] + 0.05, robots[1][1])
    steps = list(plan.steps)
    steps[k] = Step(s.t, s.object, tuple(robots), s.kind)
    from dataclasses import replace

    out = tmp_path / "broken.yaml"
    save_plan(replace(plan, steps=tuple(steps), hash=""), out)
    return out


def test_verify_names_the_failing_robot_by_its_fleet_id(tmp_path, capsys):
    broken = _broken_copy(tmp_path)
    assert main(["verify", str(broken), "--jobs", "1"]) == 1
    out = capsys.readouterr().out
    assert "NOT certified (108 steps (7 approach, 100 push, 1 grasp)): step 7 (push): " in out
    assert "scout-2's target is" in out and "robot 1" not in out
    fleet = tmp_path / "fleet.yaml"
    fleet.write_text(
        yaml.safe_dump(
            {"format": "micad-fleet/1", "robots": [{"id": i, "url": "sim"} for i in "abc"]}
        )
    )
    assert main(["verify", str(broken), "--jobs", "1", "--json", "--fleet", str(fleet)]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["first_failure"] == 7 and report["reason"].startswith("b's target is")


def test_sim_prints_the_ground_truth_under_the_fleet_ids():
    truth = SimpleNamespace(
        sim_time_s=1.5,
        object_pose=(1.0, 2.0, 0.0),
        robot_poses=((0.1, 0.2, 0.0), (0.3, 0.4, 0.0), (0.5, 0.6, 0.0)),
    )
    line = _format_truth(truth, DEFAULT_IDS)
    assert "scout-1 0.100 0.200 0.0  scout-2 0.300 0.400 0.0  scout-3 0.500 0.600" in line
    assert " r0 " not in line


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", str(OPEN_SCENE), "-o", "{tmp}/p.yaml"],
        ["verify", str(ROOT / "plans" / "examples" / "open.yaml"), "--jobs", "1"],
    ],
    ids=["plan", "verify"],
)
def test_progress_written_into_a_log_is_whole_lines(tmp_path, argv):
    """stderr is a pipe here, not a terminal: no carriage returns, one report a line."""
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    done = subprocess.run(
        [sys.executable, "-m", "runtime.cli", *argv],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "\r" not in done.stderr
    progress = [
        line for line in done.stderr.splitlines() if line.startswith(("Algorithm 1", "verifying"))
    ]
    one_report = re.compile(
        r"(Algorithm 1: push step \d+, t = [\d.]+|verifying step \d+ of steps 0\.\.\d+)"
    )
    assert progress and all(one_report.fullmatch(line) for line in progress), progress
