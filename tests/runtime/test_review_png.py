"""`micad review RUN --png`: a real simulated run that pauses (open loop, its discs used up) and is
resumed with fixes to the end; its picture drawn at a known scale shows each robot's believed
track where the robot went, the simulator's true tracks, where it paused; the review joins the
two sessions with timelines that only go forward and names the plan."""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from plans.fields import parse_yaml
from plans.plan import load_plan
from plans.step_counts import plan_step_counts
from runtime.cli import main
from runtime.config import DEFAULT_FLEET_YAML, fleet_from_dict
from runtime.localization.localizer import Fix
from runtime.records.drawing import MAX_SIDE_PX, ROBOT_COLORS, TRUTH_COLOR
from runtime.records.drawing import PROBLEM_COLOR as STOP_COLOR
from runtime.records.recorder import Recorder
from runtime.records.review import read_rows, review_recording
from runtime.records.review_picture import LEFT_PX, TOP_PX
from runtime.session import RunHooks, RunRequest, SimSettings, run_plan

ROOT = Path(__file__).resolve().parents[2]
PLAN_PATH = ROOT / "plans" / "examples" / "open.yaml"
PLAN = load_plan(PLAN_PATH)
IDS = ("scout-1", "scout-2", "scout-3")
SCALE = 100.0  # px per metre of the pictures drawn here
WORKSPACE = PLAN.scene.workspace


def open_loop_fleet():
    """The built-in fleet with a gentle turn term: a few steps on odometry, then a pause."""
    data = parse_yaml(DEFAULT_FLEET_YAML, "<test>", ValueError)
    data["odometry"] = {**(data.get("odometry") or {}), "growth_per_rad": 0.0005}
    return fleet_from_dict(data, "<test fleet>")


class TruthLocalizer:
    """Fixes from the simulator's ground truth, 1 mm bound (a perfect camera system)."""

    def __init__(self, plan=None, fleet=None, sim=None):
        self.sim = sim

    async def fix(self, robot_id, since_s):
        x, y, th = self.sim.ground_truth().robot_poses[IDS.index(robot_id)]
        return Fix(robot_id, x, y, th, 0.001, time.monotonic(), 6, ("sim",), 0.001)


@pytest.fixture(scope="module")
def resumed_run(tmp_path_factory):
    runs = tmp_path_factory.mktemp("review-png") / "runs"
    first = run_plan(
        RunRequest(PLAN_PATH, runs_dir=runs, fleet=open_loop_fleet(), sim=SimSettings(speed=None))
    )
    assert first.result.state == "paused"
    second = run_plan(
        RunRequest(
            PLAN_PATH,
            runs_dir=runs,
            fleet=open_loop_fleet(),
            resume=first.run_dir,
            sim=SimSettings(speed=None),
            hooks=RunHooks(localizer=TruthLocalizer),
        )
    )
    assert second.result.state == "completed"
    return first, second


@pytest.fixture(scope="module")
def picture(resumed_run, tmp_path_factory):
    _, second = resumed_run
    out = tmp_path_factory.mktemp("png") / "run.png"
    assert main(["review", str(second.run_dir), "--png", str(out), "--px-per-m", str(SCALE)]) == 0
    img = cv2.imread(str(out), cv2.IMREAD_COLOR)
    assert img is not None
    return img, out


def to_px(x_m: float, y_m: float) -> tuple[int, int]:
    """(row, column) of a world point in the pictures drawn here."""
    xmin, _, _, ymax = WORKSPACE
    return (
        int(round(TOP_PX + (ymax - y_m) * SCALE)),
        int(round(LEFT_PX + (x_m - xmin) * SCALE)),
    )


def near(img, x_m, y_m, color, tol=30, reach_px=2) -> bool:
    """Some pixel within `reach_px` of the point has `color` (each channel within `tol`)."""
    r, c = to_px(x_m, y_m)
    patch = img[r - reach_px : r + reach_px + 1, c - reach_px : c + reach_px + 1].astype(int)
    return bool(np.any(np.all(np.abs(patch - np.array(color)) <= tol, axis=2)))


def positions(rows, entity):
    return [(r.values["x_m"], r.values["y_m"]) for r in rows if r.entity == entity]


def spread(points, apart_m=0.02):
    """The points at least `apart_m` from the one kept before (a robot standing still counts once)."""
    kept = []
    for p in points:
        if not kept or math.dist(p, kept[-1]) >= apart_m:
            kept.append(p)
    return kept


def test_each_robots_believed_track_is_drawn_where_it_went_and_nowhere_else(resumed_run, picture):
    img, _ = picture
    rows = read_rows(resumed_run[1].run_dir)[0]
    for i, rid in enumerate(IDS):
        track = positions(rows, f"world/robots/{rid}/believed")
        where = spread(track)
        assert len(where) > 20
        hits = [near(img, x, y, ROBOT_COLORS[i]) for x, y in where]
        assert sum(hits) >= 0.9 * len(hits), rid
        # away from its track the robot's colour is (nearly) absent: the track is not everywhere
        pts = np.array(track)
        xmin, ymin, xmax, ymax = WORKSPACE
        far = [
            (x, y)
            for x in np.arange(xmin + 0.2, xmax, 0.25)
            for y in np.arange(ymin + 0.2, ymax, 0.25)
            if np.min(np.hypot(pts[:, 0] - x, pts[:, 1] - y)) > 0.4
        ]
        stray = sum(near(img, x, y, ROBOT_COLORS[i], tol=20) for x, y in far)
        assert len(far) > 100 and stray <= 0.03 * len(far), rid


def test_the_simulators_true_tracks_are_drawn_dashed_along_the_robots(resumed_run, picture):
    img, _ = picture
    rows = read_rows(resumed_run[1].run_dir)[0]
    for rid in IDS:
        truth = positions(rows, f"sim/robots/{rid}")
        moving = [p for p, q in zip(truth, truth[1:]) if math.dist(p, q) > 1e-3]
        assert len(moving) > 5
        hits = [near(img, x, y, TRUTH_COLOR, tol=40, reach_px=4) for x, y in moving]
        assert sum(hits) >= 0.5 * len(hits), rid  # dashes: some gaps


def test_where_the_run_paused_is_marked_on_every_robot(resumed_run, picture):
    img, _ = picture
    rows = read_rows(resumed_run[0].rrd)[0]  # the first session, which paused
    (pause,) = [r for r in rows if r.entity == "events" and r.values.get("to_state") == "paused"]
    for rid in IDS:
        before = [
            r for r in rows if r.entity == f"world/robots/{rid}/believed" and r.order < pause.order
        ]
        x, y = before[-1].values["x_m"], before[-1].values["y_m"]
        assert near(img, x, y, STOP_COLOR, tol=10, reach_px=1), rid


def test_the_picture_has_a_title_a_legend_nothing_at_its_edge_and_a_sane_size(picture):
    img, _ = picture
    ink = np.any(img < 200, axis=2)
    h, w = ink.shape
    assert ink[5 : TOP_PX - 8, :].any()  # the title, in the top band above the drawing
    assert not ink[:4, :].any() and not ink[-4:, :].any()  # nothing runs off the edges
    assert not ink[:, :4].any() and not ink[:, -4:].any()
    xmin, _, xmax, _ = WORKSPACE
    legend_col = LEFT_PX + int((xmax - xmin) * SCALE) + 12
    assert ink[TOP_PX : TOP_PX + 200, legend_col:].any()  # the legend beside the drawing
    assert max(h, w) <= MAX_SIDE_PX and h >= (WORKSPACE[3] - WORKSPACE[1]) * SCALE


def test_the_picture_is_replaced_atomically_and_a_bad_path_is_one_line(
    resumed_run, tmp_path, capsys
):
    run_dir = resumed_run[1].run_dir
    out = tmp_path / "run.png"
    out.write_bytes(b"old picture")
    assert main(["review", str(run_dir), "--png", str(out)]) == 0
    assert cv2.imread(str(out)) is not None
    assert sorted(os.listdir(tmp_path)) == ["run.png"]  # no temporary left beside it
    capsys.readouterr()
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["review", str(run_dir), "--png", str(blocker / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("micad: error: ") and "\n" not in err


def test_timelines_only_go_forward_across_the_resume(resumed_run):
    first, second = resumed_run
    # one recording per session, read together
    assert {p.name for p in Path(second.run_dir).glob("recording*.rrd")} == {
        "recording.rrd",
        "recording-2.rrd",
    }
    rows = read_rows(second.run_dir)[0]
    first_rows = len(read_rows(first.rrd)[0])
    timed = [r for r in rows if r.time_s is not None and r.step is not None]
    assert all(a.time_s <= b.time_s for a, b in zip(timed, timed[1:]))
    assert all(a.step <= b.step for a, b in zip(timed, timed[1:]))
    # the resume's own records begin no earlier than the first session's last ones
    assert min(r.time_s for r in rows[first_rows:] if r.time_s is not None) >= max(
        r.time_s for r in rows[:first_rows] if r.time_s is not None
    )
    rv = review_recording(second.run_dir)
    assert [c["to"] for c in rv.state_changes] == [
        "queued",
        "underway",
        "paused",
        "queued",
        "underway",
        "completed",
    ]
    paused_at = rv.state_changes[2]["step"]
    assert all(c["step"] >= paused_at for c in rv.state_changes[3:])
    assert rv.sessions == 2


def test_review_names_the_plan_and_says_its_step_counts(resumed_run, capsys):
    run_dir = resumed_run[1].run_dir
    counts = plan_step_counts(PLAN)
    assert main(["review", str(run_dir)]) == 0
    text = capsys.readouterr().out
    assert "plan:      open (scene open, hash " in text
    assert f"steps:     {counts.progress(len(PLAN.steps))}" in text
    assert "sessions:  2 (the first run and 1 resume" in text
    assert main(["review", str(run_dir), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plan_name"] == "open" and out["step_kinds"] == counts.to_json()["step_kinds"]


def test_a_resumed_recorder_logs_what_precedes_its_first_step_at_the_resume_step(tmp_path):
    clock = iter(float(k) for k in range(100))
    with Recorder(
        tmp_path / "r.rrd", run_name="r", robot_ids=IDS, clock=lambda: next(clock), start_step=5
    ) as rec:
        rec.log_state(None, "queued", "resuming after step 4")
    (row,) = [r for r in read_rows(tmp_path / "r.rrd")[0] if r.entity == "events"]
    assert row.step == 5


def test_a_recording_with_nothing_to_draw_is_one_line_exit_2(tmp_path, capsys):
    p = tmp_path / "recording.rrd"
    Recorder(p, run_name="killed-early", robot_ids=IDS).close()  # identity only, no plan
    assert main(["review", str(p), "--png", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("micad: error: ") and "nothing to draw" in err and "\n" not in err
    assert not (tmp_path / "x.png").exists()


def test_a_value_named_step_does_not_shadow_the_step_timeline(tmp_path):
    """An event may carry a value called `step` (the grasp settle's stage does): the row is
    still read at the step it was logged on, and the value is kept as a value."""
    with Recorder(tmp_path / "r.rrd", run_name="r", robot_ids=IDS) as rec:
        rec.set_step(7)
        rec.log_event("settle stage", kind="settle", step=3)
    (row,) = [r for r in read_rows(tmp_path / "r.rrd")[0] if r.entity == "events"]
    assert row.step == 7 and row.values["step"] == 3
