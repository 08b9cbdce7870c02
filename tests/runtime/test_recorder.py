"""The recorder writes a real .rrd: read back with rerun's RrdReader, entities and values check out."""

from __future__ import annotations

import math
import threading
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from plans.geometry import to_world
from plans.micad import Micads
from plans.plan import Plan, Step
from plans.scene import load_scene
from runtime.records.recorder import Recorder
from runtime.records.review import read_rows

ROOT = Path(__file__).resolve().parents[2]
IDS = ("scout-1", "scout-2", "scout-3")


def make_plan(n_steps: int = 6, scene: str = "lab") -> Plan:
    """A plan on a real scene: the object slides along x, turning a little each step."""
    sc = load_scene(ROOT / "plans" / "scenes" / f"{scene}.yaml")
    micads = Micads(
        edges=(0, 1, 2),
        radius_m=0.08,
        centers=((0.0, -0.55), (0.45, 0.3), (-0.45, 0.3)),
        contacts=((0.0, -0.49), (0.42, 0.24), (-0.42, 0.24)),
        normal_point=(0.0, 0.0),
        method="double-contact",
    )
    poses = [(sc.start[0] + 0.12 * k, sc.start[1], 0.05 * k) for k in range(n_steps)]
    steps = tuple(
        Step(
            t=k / (n_steps - 1),
            object=p,
            kind="push" if k else "approach",
            robots=tuple(tuple(float(v) for v in c) for c in to_world(p, micads.centers)),
        )
        for k, p in enumerate(poses)
    )
    return Plan(
        scene=sc,
        micads=micads,
        margin_m=0.01,
        path=tuple(poses),
        steps=steps,
        planner={"version": "test"},
        hash="f" * 64,
    )


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


@pytest.fixture(autouse=True)
def strict_rerun():
    """Make rerun raise on bad log calls instead of printing a warning."""
    before = rr.strict_mode()
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(before)


def rows_of(rows, entity):
    return [r for r in rows if r.entity == entity]


def test_static_world_matches_the_plan(tmp_path):
    plan = make_plan()
    path = tmp_path / "run.rrd"
    with Recorder(path, run_name="r", robot_ids=IDS) as rec:
        rec.log_plan(plan, plan_name="lab-test")
    rows, props, truncated = read_rows(path)
    assert not truncated
    assert props["micad"]["plan_name"] == "lab-test" and props["micad"]["plan_hash"] == plan.hash
    assert props["micad"]["steps"] == len(plan.steps) and props["micad"]["robots"] == list(IDS)
    ws = rows_of(rows, "world/workspace")[0]
    assert ws.step is None  # static
    assert np.allclose(
        ws.values["LineStrips2D:strips"][0], [[0, 0], [14, 0], [14, 8], [0, 8], [0, 0]]
    )
    obstacles = rows_of(rows, "world/obstacles")[0].values
    assert obstacles["LineStrips2D:labels"] == [o.name for o in plan.scene.obstacles]
    for strip, o in zip(obstacles["LineStrips2D:strips"], plan.scene.obstacles):
        assert np.allclose(strip[:-1], o.vertices, atol=1e-6) and np.allclose(strip[-1], strip[0])
    path_xy = rows_of(rows, "world/plan/path")[0].values["LineStrips2D:strips"][0]
    assert np.allclose(path_xy, [p[:2] for p in plan.path], atol=1e-6)
    micads = rows_of(rows, "world/plan/micads")[0].values
    expected = np.vstack([to_world(s.object, plan.micads.centers) for s in plan.steps])
    assert np.allclose(micads["Ellipses2D:centers"], expected, atol=1e-5)  # rerun stores float32
    assert np.allclose(micads["Ellipses2D:half_sizes"], 0.08)
    assert RrdReader(path).blueprints(), "the viewer layout is in the file"


def test_step_values_land_on_both_timelines_with_full_precision(tmp_path):
    plan = make_plan()
    path = tmp_path / "run.rrd"
    clock = Clock()
    with Recorder(path, run_name="r", robot_ids=IDS, clock=clock) as rec:
        rec.log_plan(plan, plan_name="p")
        rec.log_state(None, "queued", "plan loaded")
        rec.log_state("queued", "underway", "robots connected")
        for k, s in enumerate(plan.steps):
            clock.t = 100.0 + 2.5 * k
            rec.log_step(
                k, object_pose=s.object, targets=s.robots, kind=s.kind, steps=len(plan.steps)
            )
            for i, rid in enumerate(IDS):
                rec.log_belief(rid, (s.robots[i][0] + 1e-7 * k, s.robots[i][1], 0.1 * k), 0.001 * k)
            rec.log_command("scout-1", "drive(0.1200 m)", raw=b"\x01\x00\x05")
            rec.log_reply(
                "scout-1", "state", fields={"x_m": 0.5 * k, "bumpers": 0, "moving": False}
            )
            rec.log_progress(k + 1, len(plan.steps))
    rows, _, _ = read_rows(path)
    believed = rows_of(rows, "world/robots/scout-2/believed")
    assert [r.step for r in believed] == list(range(len(plan.steps)))
    assert [r.time_s for r in believed] == pytest.approx([2.5 * k for k in range(len(plan.steps))])
    for k, r in enumerate(believed):
        # AnyValues keep float64: 1e-7 m steps survive (float32 positions would not)
        assert r.values["x_m"] == plan.steps[k].robots[1][0] + 1e-7 * k
        assert r.values["heading_rad"] == 0.1 * k and r.values["radius_m"] == 0.001 * k
        arrow = r.values["Arrows2D:vectors"][0]
        assert math.atan2(arrow[1], arrow[0]) == pytest.approx(0.1 * k, abs=1e-6)
    radii = [r.values["Scalars:scalars"] for r in rows_of(rows, "plots/disc_radius/scout-3")]
    assert radii == pytest.approx([0.001 * k for k in range(len(plan.steps))])
    nominal = rows_of(rows, "world/object/nominal")
    assert [(r.values["x_m"], r.values["y_m"], r.values["theta_rad"]) for r in nominal] == [
        s.object for s in plan.steps
    ]
    outline = np.asarray(nominal[-1].values["LineStrips2D:strips"][0])[:-1]
    assert np.allclose(
        outline, to_world(plan.steps[-1].object, plan.scene.object.vertices), atol=1e-5
    )
    targets = rows_of(rows, "world/robots/scout-3/target")
    assert [(r.values["x_m"], r.values["y_m"]) for r in targets] == [
        s.robots[2] for s in plan.steps
    ]
    progress = rows_of(rows, "plots/progress")
    assert [r.values["steps_done"] for r in progress] == list(range(1, len(plan.steps) + 1))
    assert progress[-1].values["Scalars:scalars"] == 1.0
    commands = rows_of(rows, "robots/scout-1/commands")
    assert commands[0].values["TextLog:text"] == "drive(0.1200 m)  [01 00 05]"
    replies = rows_of(rows, "robots/scout-1/replies")
    assert [r.values["x_m"] for r in replies] == [0.5 * k for k in range(len(plan.steps))]
    assert replies[0].values["moving"] is False
    states = [r.values["StateChange:state"] for r in rows_of(rows, "state")]
    assert states == ["queued", "underway"]
    events = rows_of(rows, "events")
    kinds = [e.values["kind"] for e in events]
    assert kinds[:2] == ["state", "state"] and kinds.count("step") == len(plan.steps)
    assert (
        events[1].values["from_state"] == "queued"
        and events[1].values["reason"] == "robots connected"
    )


def test_fix_outcomes_are_logged_as_events_with_levels(tmp_path):
    path = tmp_path / "run.rrd"
    with Recorder(path, run_name="r", robot_ids=IDS) as rec:
        rec.log_plan(make_plan(), plan_name="p")
        rec.log_fix(
            "scout-2", "rejected", "0.05 m outside the disc", fix_xy=(3.0, 2.0), bound_m=0.004
        )
        rec.log_fix("scout-1", "none", "no camera sees it")
        rec.log_event("battery low", level="WARN", robot_id="scout-3", volts=11.2)
        with pytest.raises(ValueError):
            rec.log_event("x", level="LOUD")
    rows, _, _ = read_rows(path)
    events = rows_of(rows, "events")
    rej = [e for e in events if e.values["kind"] == "fix-rejected"][0]
    assert rej.values["TextLog:level"] == "WARN" and rej.values["robot_id"] == "scout-2"
    assert rej.values["fix_x_m"] == 3.0 and "outside the disc" in rej.values["TextLog:text"]
    assert [e.values["TextLog:level"] for e in events if e.values["kind"] == "fix-none"] == [
        "DEBUG"
    ]
    warn = [e for e in events if e.values["kind"] == "event"][0]
    assert warn.values["volts"] == 11.2 and warn.values["TextLog:level"] == "WARN"
    fix = rows_of(rows, "world/robots/scout-2/fix")[0].values
    assert fix["bound_m"] == 0.004 and fix["status"] == "rejected"


def test_ground_truth_logged_from_another_thread_keeps_each_threads_timeline(tmp_path):
    """rerun's current time is per thread: the sim thread's explicit times must not leak into the
    executive's rows, and its rows land on the step the executive set."""
    plan = make_plan()
    path = tmp_path / "run.rrd"
    clock = Clock()
    rec = Recorder(path, run_name="r", robot_ids=IDS, clock=clock)
    rec.log_plan(plan, plan_name="p")
    go, done = threading.Event(), threading.Event()
    logged = []

    def ground_truth():
        for k in range(4):
            go.wait(timeout=10)
            go.clear()
            for n in range(5):
                t = 1000.0 + 5 * k + n
                rec.log_sim_robot("scout-1", (1.0 + t, 2.0, 0.5), time_s=t)
                logged.append((rec.step, t))
            done.set()

    worker = threading.Thread(target=ground_truth)
    worker.start()
    for k in range(4):
        clock.t = 100.0 + k
        rec.set_step(k)
        rec.log_belief("scout-1", (0.0, 0.0, 0.0), 0.01 * k)
        go.set()
        assert done.wait(timeout=10)  # the sim thread's five logs at this step
        done.clear()
    worker.join(timeout=10)
    rec.close()
    rows, _, _ = read_rows(path)
    believed = rows_of(rows, "world/robots/scout-1/believed")
    assert [(r.step, r.time_s) for r in believed] == [
        (k, pytest.approx(float(k))) for k in range(4)
    ]
    sim = rows_of(rows, "sim/robots/scout-1")
    assert len(sim) == len(logged) == 20
    by_time = {round(r.time_s, 6): r for r in sim}
    for step, t in logged:
        r = by_time[round(t, 6)]
        assert r.step == step == int(t - 1000.0) // 5 and r.values["x_m"] == 1.0 + t


def test_summary_is_static_and_flattened(tmp_path):
    path = tmp_path / "run.rrd"
    with Recorder(path, run_name="r", robot_ids=IDS) as rec:
        rec.log_plan(make_plan(), plan_name="p")
        rec.log_summary(
            {"state": "completed", "steps_done": 6, "sim": {"object_final_error_m": 0.031}}
        )
    rows, _, _ = read_rows(path)
    summary = rows_of(rows, "summary")[0]
    assert summary.step is None
    assert summary.values == {
        "state": "completed",
        "steps_done": 6,
        "sim.object_final_error_m": 0.031,
    }


def test_close_flushes_is_idempotent_and_later_logs_are_dropped(tmp_path):
    path = tmp_path / "run.rrd"
    rec = Recorder(path, run_name="r", robot_ids=IDS)
    rec.log_plan(make_plan(), plan_name="p")
    rec.log_belief("scout-1", (1.0, 2.0, 0.0), 0.02)
    rec.close()
    size = path.stat().st_size
    rec.close()
    rec.log_belief("scout-1", (9.0, 9.0, 0.0), 0.5)
    rec.flush()
    assert path.stat().st_size == size
    RrdReader(path).store()  # the footer was written: the file is complete
    rows, _, _ = read_rows(path)
    assert [r.values["x_m"] for r in rows_of(rows, "world/robots/scout-1/believed")] == [1.0]


def test_wrong_number_of_targets_is_a_bug_not_a_silent_drop(tmp_path):
    with Recorder(tmp_path / "run.rrd", run_name="r", robot_ids=IDS) as rec:
        rec.log_plan(make_plan(), plan_name="p")
        with pytest.raises(ValueError, match="2 targets for 3 robots"):
            rec.log_step(0, object_pose=(1, 1, 0), targets=[(0, 0), (1, 1)])


def test_fix_requests_and_radius_vs_slack_land_under_fixes_guarantee_and_plots(tmp_path):
    from runtime.execution.gating import Check, FixAttempt
    from runtime.localization.localizer import Fix

    path = tmp_path / "run.rrd"
    fix = Fix("scout-3", 1.5, 2.5, 0.2, 0.0012, 7.0, 6, ("cam-1",))
    attempt = FixAttempt(
        "scout-2", 4, "after-turn", "rejected", "for robot 'scout-3'", 0.011, 0.011, fix
    )
    check = Check("scout-2", 4, "cage", 0.004, 0.012, 0.01, 0.001, 0.002, 0.1, x_m=1.0, y_m=2.0)
    with Recorder(path, run_name="r", robot_ids=IDS) as rec:
        rec.log_plan(make_plan(), plan_name="p")
        rec.set_step(4)
        rec.log_fix_attempt(attempt.to_dict())
        rec.log_guarantee("scout-2", check.to_dict(), kind="go")
    rows, _, _ = read_rows(path)
    f = rows_of(rows, "fixes/scout-2")[0]
    assert (
        f.step == 4 == f.values["plan_step"]  # on the step timeline, not shadowed by a value
        and f.values["status"] == "rejected"
        and f.values["phase"] == "after-turn"
    )
    assert f.values["fix_robot_id"] == "scout-3" and f.values["fix_bound_m"] == 0.0012
    assert "for robot 'scout-3'" in f.values["TextLog:text"]
    g = rows_of(rows, "guarantee/scout-2")[0].values
    assert g["margin_m"] == pytest.approx(min(0.012 - 0.004, 0.01 - 0.004 - 0.003))
    assert g["held"] is True or g["held"] == 1
    plots = {
        r.entity: r.values["Scalars:scalars"]
        for r in rows
        if r.entity.startswith("plots/guarantee")
    }
    assert plots == {
        "plots/guarantee/scout-2/radius": pytest.approx(0.004),
        "plots/guarantee/scout-2/radius_plus_growth": pytest.approx(0.007),
        "plots/guarantee/scout-2/start_slack": pytest.approx(0.012),
        "plots/guarantee/scout-2/target_slack": pytest.approx(0.01),
    }


def _rerun_stream_threads() -> int:
    """Native threads rerun runs for its recording streams (one per live stream)."""
    tasks = Path("/proc/self/task")
    return sum(1 for t in tasks.iterdir() if (t / "comm").read_text().strip() == "RecordingStream")


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_recordings_opened_and_closed_leave_no_rerun_stream_running(tmp_path):
    """Each run's layout goes into the file, and no stream (the layout's own included) outlives
    its recorder: a process that runs many sessions keeps its threads and memory."""
    before = _rerun_stream_threads()
    for k in range(3):
        rec = Recorder(tmp_path / f"run{k}.rrd", run_name="r", robot_ids=IDS, camera_ids=["cam-1"])
        rec.log_plan(make_plan(), plan_name="p")
        empty = np.zeros((0, 2))
        rec.log_camera_view(  # a camera the layout did not show: the layout is sent again
            "cam-2",
            jpeg=b"",
            blobs_px=empty,
            rejected_px=empty,
            leds_px=empty,
            led_labels=[],
            time_s=1.0,
            step=1,
        )
        rec.close()
        assert RrdReader(tmp_path / f"run{k}.rrd").blueprints(), "the layout is in the file"
    assert _rerun_stream_threads() <= before
