"""The run session (runtime/session.py): what a `RunRequest` is checked against before anything
moves, and what the run folder keeps of a session's inputs."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from plans.plan import content_hash, load_plan, plan_content, save_plan
from plans.verify import CERTIFICATE_FORMAT, judge_version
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
    record = {
        "format": CERTIFICATE_FORMAT,
        "plan_hash": content_hash(plan_content(plan)),
        "judge": judge_version(),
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
