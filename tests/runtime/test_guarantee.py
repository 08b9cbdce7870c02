"""The caging guarantee on simulated runs (real driver, physics): a step is driven only when every
uncertainty disc fits the plan's slack; otherwise fixes, or a pause before moving. Checked from
the journal and the recording against slacks computed here from the plan's own numbers."""

from __future__ import annotations

import asyncio
import math
import time
from pathlib import Path

import pytest

from plans.fields import parse_yaml
from plans.plan import load_plan
from runtime.cli import run_status
from runtime.config import DEFAULT_FLEET_YAML, fleet_from_dict
from runtime.localization.localizer import Fix
from runtime.records.journal import read_journal
from runtime.records.review import read_rows, review_recording
from runtime.session import RunHooks, RunRequest, SimSettings, run_plan

ROOT = Path(__file__).resolve().parents[2]
PLAN_PATH = ROOT / "plans" / "examples" / "open.yaml"
PLAN = load_plan(PLAN_PATH)
IDS = ("scout-1", "scout-2", "scout-3")


def fleet(**sections):
    data = parse_yaml(DEFAULT_FLEET_YAML, "<test>", ValueError)
    for key, values in sections.items():
        data[key] = {**(data.get(key) or {}), **values}
    return fleet_from_dict(data, "<test fleet>")


#: Open loop with a gentler turn term than the default (0.005 m/rad, which already refuses the
#: first step's 130 degree turn): the run goes a few steps on odometry before its discs are used up.
OPEN_LOOP = dict(odometry={"growth_per_rad": 0.0005})


# -- slack written out here from the plan's numbers (independent of plans/slack.py) ------------
def _world(pose, p):
    x, y, th = pose
    return (
        x + math.cos(th) * p[0] - math.sin(th) * p[1],
        y + math.sin(th) * p[0] + math.cos(th) * p[1],
    )


def start_slack(k: int, i: int, q) -> float:
    """How far q lies inside robot i's disc at step k's from-pose; at the first push the start is
    the contact g_i(0): within margin of it counts (plans/slack.py's contact rule)."""
    prev = PLAN.steps[k - 1]
    r = PLAN.micads.radius_m
    inside = r - math.dist(q, _world(prev.object, PLAN.micads.centers[i]))
    if prev.kind == "approach":
        g = _world(prev.object, PLAN.micads.contacts[i])
        inside = max(inside, PLAN.margin_m - math.dist(q, g))
    return inside


def target_slack(k: int, i: int) -> float:
    if PLAN.steps[k].kind == "grasp":
        return PLAN.margin_m
    r, q = PLAN.micads.radius_m, PLAN.steps[k].robots[i]
    return min(
        r - math.dist(q, _world(s.object, PLAN.micads.centers[i]))
        for s in PLAN.steps[k - 1 : k + 1]
    )


def assert_every_executed_step_was_certified(run_dir: Path) -> int:
    """From the journal: each completed step's check (taken at the believed position the robot
    stood at, after any fix) had radius <= start slack and radius + growth <= target slack."""
    contents = read_journal(run_dir)
    n = 0
    for rec in contents.steps:
        if rec.step == 0 or PLAN.steps[rec.step].kind == "approach":
            continue
        for i, rid in enumerate(IDS):
            c = rec.extra["check"][rid]
            q = (c["x_m"], c["y_m"])
            assert c["radius_m"] <= start_slack(rec.step, i, q) + 1e-6, (rec.step, rid, c)
            assert c["radius_m"] + c["growth_m"] <= target_slack(rec.step, i) + 1e-6, (rec.step, c)
            n += 1
    return n


# -- test localizers (the real IR-LED localizer is tested end to end elsewhere) ---------------
class TruthLocalizer:
    """Answers with the simulator's ground truth and a 1 mm bound (a perfect camera system)."""

    def __init__(self, plan=None, fleet_=None, sim=None, bound_m=0.001):
        self.sim, self.bound_m, self.asked = sim, bound_m, []

    def pose(self, robot_id):
        return self.sim.ground_truth().robot_poses[IDS.index(robot_id)]

    async def fix(self, robot_id, since_s):
        self.asked.append(robot_id)
        x, y, th = self.pose(robot_id)
        return Fix(robot_id, x, y, th, self.bound_m, time.monotonic(), 6, ("sim",), 0.001)


class OutsideLocalizer(TruthLocalizer):
    """A reflection 5 cm off the robot, reported with a small bound: outside every disc."""

    async def fix(self, robot_id, since_s):
        x, y, th = self.pose(robot_id)
        return Fix(robot_id, x + 0.05, y, th, 0.001, time.monotonic(), 4, ("sim",))


class WrongRobotLocalizer(TruthLocalizer):
    """Answers every request with the (true) fix of the next robot."""

    async def fix(self, robot_id, since_s):
        other = IDS[(IDS.index(robot_id) + 1) % 3]
        x, y, th = self.pose(other)
        return Fix(other, x, y, th, 0.001, time.monotonic(), 6, ("sim",))


class SlowLocalizer(TruthLocalizer):
    """Never answers within the fleet's fix_timeout_s (waits for an event nobody sets)."""

    async def fix(self, robot_id, since_s):
        self.asked.append(robot_id)
        await asyncio.Event().wait()


def run(tmp_path, localizer=None, **kw):
    """The open plan as fast as the simulator goes, `localizer` (a factory) closing the loop."""
    kw.setdefault("runs_dir", tmp_path / "runs")
    hooks = RunHooks(localizer=localizer)
    return run_plan(RunRequest(PLAN_PATH, sim=SimSettings(speed=None), hooks=hooks, **kw))


def fix_rows(rrd):
    """Every fix request of the recording, with the robot it was asked for (`asked_for`)."""
    return [
        {**r.values, "asked_for": r.entity.split("/")[1]}
        for r in read_rows(rrd)[0]
        if r.entity.startswith("fixes/")
    ]


def truth_rows(rrd):
    rows = read_rows(rrd)[0]
    return {rid: [r.values for r in rows if r.entity == f"sim/robots/{rid}"] for rid in IDS}


# -- the tests ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paused_open_loop(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("open-loop")
    return tmp, run(tmp, fleet=fleet(**OPEN_LOOP))


def test_open_loop_pauses_before_the_first_step_it_cannot_certify(paused_open_loop):
    _, out = paused_open_loop
    r = out.result
    assert r.state == "paused" and run_status(out.result) == 1
    assert out.summary["guarantee_held"] is True
    assert out.summary["fixes"] == {"asked": 0, "accepted": 0, "rejected": 0, "none": 0}
    contents = read_journal(out.run_dir)
    k = len(contents.steps)  # the refused step: never started, nothing of it driven
    assert 2 <= k < len(PLAN.steps) and contents.in_progress is None
    assert f"step {k}" in r.reason and "pause before moving" in r.reason
    assert "radius" in r.reason and "predicted growth" in r.reason and "slack" in r.reason
    assert out.summary["reason"] == r.reason
    assert assert_every_executed_step_was_certified(out.run_dir) >= 3
    # the refused step really could not be certified: some robot's disc, grown by the model
    # for that step, passes the slack computed here
    last = contents.steps[-1]
    m = fleet(**OPEN_LOOP).robots[0].odometry

    def growth(b, target):  # the model's bound, written out: along, turn, sideways drift
        d = math.dist((b.x_m, b.y_m), target)
        turn = abs(
            math.remainder(
                math.atan2(target[1] - b.y_m, target[0] - b.x_m) - b.heading_rad, 2 * math.pi
            )
        )
        heading = b.heading_bound_rad + m.heading_per_rad * turn
        sideways = d * (heading + m.heading_per_m * d / 2)
        return m.growth_per_m * d + m.growth_per_rad * turn + sideways

    worst = min(
        target_slack(k, i) - b.radius_m - growth(b, PLAN.steps[k].robots[i])
        for i, b in enumerate(last.beliefs)
    )
    assert worst < 0
    rows = read_rows(out.rrd)[0]
    plots = {r.entity for r in rows if r.entity.startswith("plots/guarantee/")}
    assert {
        f"plots/guarantee/{rid}/{s}" for rid in IDS for s in ("radius", "target_slack")
    } <= plots
    rv = review_recording(out.rrd)
    assert rv.guarantee_held is True and rv.smallest_slack_margin_m >= 0.0


def test_resuming_a_paused_run_that_still_cannot_certify_does_not_move(paused_open_loop):
    tmp, first = paused_open_loop
    before = read_journal(first.run_dir)
    out = run(tmp, fleet=fleet(**OPEN_LOOP), resume=first.run_dir)
    assert out.result.state == "paused" and out.summary["steps_done"] == len(before.steps)
    after = read_journal(first.run_dir)
    assert after.steps == before.steps and after.in_progress is None
    truth = truth_rows(out.rrd)
    for rid in IDS:  # the resumed simulated robots stand where they were put, to the micrometre
        poses = [(v["x_m"], v["y_m"]) for v in truth[rid]]
        assert len(poses) >= 2
        assert max(math.dist(poses[0], p) for p in poses) < 1e-5
    moves = [
        r
        for r in read_rows(out.rrd)[0]
        if r.entity.endswith("/commands") and r.values["TextLog:text"].startswith(("pr(", "vm("))
    ]
    assert moves == []  # not a single motion command went out


def test_no_guarantee_is_the_only_way_past_and_it_is_recorded(paused_open_loop, tmp_path):
    _, first = paused_open_loop
    # a copy of the paused run, so the other tests' run folder stays as it was
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(first.run_dir, copy)
    done = len(read_journal(copy).steps)
    # the hard cap (2 cm here) still holds without the guarantee: the run stops there
    capped = fleet(**OPEN_LOOP, gating={"hard_cap_m": 0.02})
    out = run(tmp_path, fleet=capped, resume=copy, no_guarantee=True)
    assert out.summary["steps_done"] > done and out.result.state == "paused"
    assert "hard cap 0.0200 m" in out.result.reason
    assert out.summary["guarantee_held"] is False and out.summary["no_guarantee"] is True
    assert done in out.summary["uncertified_steps"]
    rows = read_rows(out.rrd)[0]
    kinds = {r.values.get("kind") for r in rows if r.entity == "events"}
    assert {"no-guarantee", "uncertified"} <= kinds
    decisions = {r.values.get("decision") for r in rows if r.entity.startswith("guarantee/")}
    assert "overridden" in decisions
    assert review_recording(out.rrd).guarantee_held is False


def test_cli_no_guarantee_is_printed_on_stderr_and_in_the_json(tmp_path, capsys):
    import json

    from runtime.cli import main

    fleet_file = tmp_path / "fleet.yaml"
    fleet_file.write_text(
        "format: micad-fleet/1\nrobots:\n"
        + "".join(f"  - {{id: {rid}, url: sim}}\n" for rid in IDS)
        + "gating: {hard_cap_m: 0.05}\n"
    )
    args = ["run", str(PLAN_PATH), "--fleet", str(fleet_file), "--speed", "max", "--open-loop"]
    code = main([*args, "--runs-dir", str(tmp_path), "--no-guarantee", "--json"])
    out, err = capsys.readouterr()
    assert "--no-guarantee" in err.splitlines()[0]
    summary = json.loads(out)
    assert code == 1 and summary["state"] == "paused" and "hard cap" in summary["reason"]
    assert summary["no_guarantee"] is True and summary["guarantee_held"] is False
    assert set(summary["fixes"]) == {"asked", "accepted", "rejected", "none"}


def test_closed_loop_completes_with_the_guarantee_held_at_every_step(tmp_path):
    out = run(tmp_path, localizer=TruthLocalizer)
    assert out.result.state == "completed", out.result.reason
    assert out.summary["guarantee_held"] is True
    f = out.summary["fixes"]
    assert f["accepted"] > 0 and f["asked"] == f["accepted"] + f["rejected"] + f["none"]
    assert assert_every_executed_step_was_certified(out.run_dir) == 3 * (len(PLAN.steps) - 1)
    rows = fix_rows(out.rrd)
    assert {v["phase"] for v in rows} >= {"before-step"}
    assert any(v["phase"] == "after-turn" and v["status"] == "accepted" for v in rows)
    rv = review_recording(out.rrd)
    assert rv.fixes == f and rv.guarantee_held is True
    assert rv.smallest_slack_margin_m == pytest.approx(
        out.summary["smallest_slack_margin_m"], abs=1e-6
    )
    assert 0 <= rv.smallest_slack_margin_m < PLAN.margin_m
    assert out.summary["sim"]["object_final_error_m"] < 0.03


def test_a_fix_outside_the_disc_is_rejected_and_logged_never_accepted(tmp_path):
    out = run(tmp_path, localizer=OutsideLocalizer)
    assert out.result.state == "paused" and out.summary["guarantee_held"] is True
    rows = fix_rows(out.rrd)
    assert rows and all(v["status"] == "rejected" for v in rows)
    assert out.summary["fixes"]["accepted"] == 0 and out.summary["fixes"]["rejected"] == len(rows)
    assert all(v["fix_bound_m"] == 0.001 for v in rows)
    assert "outside the disc" in out.result.reason
    assert_every_executed_step_was_certified(out.run_dir)


def test_a_fix_for_the_wrong_robot_is_rejected(tmp_path):
    out = run(tmp_path, localizer=WrongRobotLocalizer)
    rows = fix_rows(out.rrd)
    assert rows and all(v["status"] == "rejected" for v in rows)
    assert all(v["fix_robot_id"] != v["asked_for"] for v in rows)
    assert "not 'scout-" in out.result.reason and out.result.state == "paused"


def test_a_localizer_slower_than_fix_timeout_counts_as_none(tmp_path):
    t0 = time.monotonic()
    # a heading term so large that step 1's turn must be followed by a fix before its drive
    slow = fleet(gating={"fix_timeout_s": 0.2}, odometry={"heading_per_rad": 0.2})
    out = run(tmp_path, localizer=SlowLocalizer, fleet=slow)
    rows = fix_rows(out.rrd)
    assert rows and all(v["status"] == "none" for v in rows)
    assert out.summary["fixes"]["none"] == len(rows) and out.result.state == "paused"
    assert "within 0.2 s" in out.result.reason
    assert time.monotonic() - t0 < 30
    # a step 1 turn was taken in place (it moves no footprint) waiting for a fix that
    # never came: the pause is before the drive, and the journal keeps the turned heading and
    # the disc grown by the turn, so that a resume starts from where the robot really stands
    assert "after the turn, before the drive" in out.result.reason
    raw = (out.run_dir / "journal.jsonl").read_text()
    assert '"kind":"beliefs"' in raw
    last = read_journal(out.run_dir).steps[-1]
    turned = [b for b in last.beliefs if abs(b.heading_rad) > 0.3]  # all started facing +x
    m = slow.robots[0].odometry  # the disc and heading bound before any motion, then the turn's
    assert turned and all(
        b.radius_m == pytest.approx(m.initial_m + m.growth_per_rad * abs(b.heading_rad))
        and b.heading_bound_rad
        == pytest.approx(m.initial_heading_rad + m.heading_per_rad * abs(b.heading_rad))
        for b in turned
    )
