"""The run's event stream (runtime/events.py): the executive publishes, the journal and the
recorder subscribe, in order, synchronously; what they write is what the direct calls wrote."""

from __future__ import annotations

import dataclasses

import pytest
from test_executive import IDS, Captured, push_plan, run_uncertified
from test_recorder import make_plan

from plans.plan import StepKind
from runtime import events as ev
from runtime.execution.gating import Check, Decision, FixAttempt, FixPhase, FixStatus, GateDecision
from runtime.execution.task_state import TaskState
from runtime.execution.uncertainty import Belief
from runtime.localization.localizer import Fix
from runtime.records.journal import Journal, read_journal
from runtime.records.recorder import Recorder
from runtime.records.review import read_rows
from runtime.session import RunHooks

HASH = "ab" * 32


# --- the bus ---------------------------------------------------------------------------------


def test_subscribers_get_their_events_in_the_order_they_subscribed_before_publish_returns():
    events = ev.EventStream()
    seen: list[tuple[str, object]] = []
    events.subscribe(lambda e: seen.append(("steps", e.step)), ev.StepStarted, ev.StepMoving)
    events.subscribe(lambda e: seen.append(("all", type(e).__name__)))
    events.subscribe(lambda e: seen.append(("moving", e.step)), ev.StepMoving)
    events.publish(ev.StepStarted(3, (0, 0, 0), ((0, 0),) * 3, "push", 9))
    assert seen == [("steps", 3), ("all", "StepStarted")]
    events.publish(ev.StepMoving(3, 1.5))
    assert seen[2:] == [("steps", 3), ("all", "StepMoving"), ("moving", 3)]
    events.message("hello", level="WARN", kind="contact", robot_id="scout-1")
    assert seen[-1] == ("all", "EventMessage") and len(seen) == 6


def test_a_subscriber_that_fails_stops_the_publisher():
    events = ev.EventStream()
    after: list[object] = []

    def broken(event):
        raise OSError("disk full")

    events.subscribe(broken, ev.StepCompleted)
    events.subscribe(after.append, ev.StepCompleted)
    with pytest.raises(OSError, match="disk full"):
        events.publish(ev.StepCompleted(0, 1, (), 0.0))
    assert after == []  # nothing after a failed record


def test_the_streams_clock_is_the_run_clock_it_was_given():
    assert ev.EventStream().time_s() == 0.0
    assert ev.EventStream(time_s=lambda: 12.5).time_s() == 12.5


# --- the journal -------------------------------------------------------------------------------


def _beliefs(x: float, radius_m: float = 0.002) -> tuple[Belief, ...]:
    return tuple(Belief(rid, x, 1.0 + i, 0.0, radius_m) for i, rid in enumerate(IDS))


def test_the_journal_keeps_each_step_durably_before_the_next_subscriber_hears_of_it(tmp_path):
    plan_file = tmp_path / "p.yaml"
    plan_file.write_text("format: micad-plan/1\n", encoding="utf-8")
    journal = Journal.create(plan_file, plan_name="p", plan_hash=HASH, robot_ids=IDS, root=tmp_path)
    events = ev.EventStream()
    journal.follow(events)
    on_disk: list[tuple[int, int | None]] = []

    def after_the_journal(event):  # what a reader of the file sees at that moment
        contents = read_journal(journal.run_dir)
        on_disk.append((len(contents.steps), contents.in_progress))

    events.subscribe(after_the_journal, ev.StepMoving, ev.StepCompleted)
    with journal:
        events.publish(ev.StepMoving(0, 0.5))
        events.publish(ev.StepCompleted(0, 2, _beliefs(1.0), 1.0, extra={"gate": {"x": "go"}}))
        events.publish(ev.StepMoving(1, 1.5))
        events.publish(ev.StepCompleted(1, 2, _beliefs(2.0), 2.0))
        events.publish(ev.BeliefsSaved(1, _beliefs(2.1, 0.001), 2.5, "paused before step 2"))
    assert on_disk == [(0, 0), (1, None), (1, 1), (2, None)]
    contents = read_journal(journal.run_dir)
    assert [s.step for s in contents.steps] == [0, 1]
    assert contents.steps[0].extra == {"gate": {"x": "go"}}
    assert contents.last.beliefs == _beliefs(2.1, 0.001)  # the saved beliefs replace step 1's


# --- the recording: through the stream, exactly what the direct calls wrote --------------------


def _decision(kind: Decision) -> GateDecision:
    check = Check("scout-2", 1, "cage", 0.004, 0.012, 0.01, 0.001, 0.002, 0.1, x_m=1.0, y_m=2.0)
    belief = Belief("scout-2", 1.0, 2.0, 0.0, 0.004)
    return GateDecision("scout-2", 1, kind, f"{kind}: because", belief, check)


FIX = Fix("scout-2", 1.001, 2.0, 0.0, 0.0012, 7.0, 6, ("cam-1",))
ATTEMPT = FixAttempt(
    "scout-2", 1, FixPhase.BEFORE_STEP, FixStatus.ACCEPTED, "inside", 0.011, 0.0012, FIX
)


def _record(path, plan, *, through_events: bool) -> None:
    """One short session's worth of logging, either through the stream or by direct calls."""
    with Recorder(path, run_name="r", robot_ids=IDS, clock=lambda: 5.0) as rec:
        events = ev.EventStream(time_s=rec.time_s)
        rec.follow(events)
        step = plan.steps[1]
        go, pause = _decision(Decision.GO), _decision(Decision.PAUSE)
        completed = ev.StepCompleted(1, len(plan.steps), _beliefs(1.5), 5.0)
        if through_events:
            events.publish(ev.PlanStarted(plan, "p"))
            events.publish(ev.StateChanged(None, TaskState.QUEUED, "plan p"))
            events.publish(ev.StepStarted(1, step.object, step.robots, step.kind, len(plan.steps)))
            events.publish(ev.CommandSent("scout-1", "gs()", raw=b"\x01\x02"))
            events.publish(ev.ReplyReceived("scout-1", "gs: (1, 2) m", fields={"x_m": 1.0}))
            events.publish(ev.BeliefChanged("scout-1", (1.0, 2.0, 0.5), 0.003))
            events.publish(ev.FixAttempted(ATTEMPT))
            events.publish(ev.GateDecided(go))
            events.publish(ev.GateDecided(pause))
            events.message("scout-3: stalled", level="WARN", kind="contact", robot_id="scout-3")
            events.publish(completed)
            events.publish(ev.RunEnded())
        else:  # what the executive called before the stream
            rec.log_plan(plan, plan_name="p")
            rec.log_state(None, "queued", "plan p")
            rec.log_step(
                1,
                object_pose=step.object,
                targets=step.robots,
                kind=step.kind,
                steps=len(plan.steps),
            )
            rec.log_command("scout-1", "gs()", raw=b"\x01\x02")
            rec.log_reply("scout-1", "gs: (1, 2) m", fields={"x_m": 1.0})
            rec.log_belief("scout-1", (1.0, 2.0, 0.5), 0.003)
            rec.log_fix_attempt(ATTEMPT.to_dict())
            rec.log_guarantee("scout-2", go.check.to_dict(), kind="go")
            rec.log_fix("scout-2", "pause", pause.reason)
            rec.log_guarantee("scout-2", pause.check.to_dict(), kind="pause")
            rec.log_event("scout-3: stalled", level="WARN", kind="contact", robot_id="scout-3")
            for b in completed.beliefs:
                rec.log_belief(b.robot_id, (b.x_m, b.y_m, b.heading_rad), b.radius_m)
            rec.log_progress(2, len(plan.steps))
            rec.flush()


def test_the_recording_made_through_the_stream_reads_back_as_the_direct_calls_did(tmp_path):
    plan = make_plan()
    _record(tmp_path / "events.rrd", plan, through_events=True)
    _record(tmp_path / "direct.rrd", plan, through_events=False)

    def rows(name):
        got, props, truncated = read_rows(tmp_path / name)
        props["micad"].pop("started_utc", None)  # when the file was made
        props[""].pop("RecordingInfo:start_time", None)
        return [(r.entity, r.step, r.time_s, dict(r.values)) for r in got], props, truncated

    assert rows("events.rrd") == rows("direct.rrd")


# --- a whole run ---------------------------------------------------------------------------------


class Spy:
    """Follows a run's stream after the journal and the recorder: the order of the step events,
    and, whenever a step starts, how many steps the journal on disk holds by then."""

    def __init__(self):
        self.order: list[tuple[str, int]] = []
        self.journalled_at_start: list[tuple[int, int]] = []
        self.states: list[str] = []
        self.run_dir = None

    def __call__(self, executive, sim):
        self.run_dir = executive.run_dir
        executive.events.subscribe(self.on_event)

    def on_event(self, event):
        if isinstance(event, ev.StepStarted):
            done = len(read_journal(self.run_dir).steps)
            self.journalled_at_start.append((event.step, done))
        if isinstance(event, ev.StepStarted | ev.StepMoving | ev.StepCompleted):
            self.order.append((type(event).__name__, event.step))
        elif isinstance(event, ev.StateChanged):
            self.states.append(str(event.to_state))


def test_a_run_journals_each_step_before_the_next_starts_and_records_what_it_published(tmp_path):
    plan = push_plan(tmp_path / "push.yaml")
    spy = Spy()
    outcome = run_uncertified(
        plan, tmp_path / "runs", hooks=RunHooks(on_started=Captured(then=spy))
    )
    n = len(plan.steps)
    assert outcome.result.state == "completed", outcome.result.reason
    expected = [
        (name, k) for k in range(n) for name in ("StepStarted", "StepMoving", "StepCompleted")
    ]
    assert spy.order == expected
    assert spy.journalled_at_start == [(k, k) for k in range(n)]  # step k-1 on disk when k starts
    contents = read_journal(outcome.run_dir)
    assert [s.step for s in contents.steps] == list(range(n)) and contents.in_progress is None
    rows, _, _ = read_rows(outcome.rrd)
    recorded = [r.values for r in rows if r.entity == "events"]
    assert [v["to_state"] for v in recorded if v.get("kind") == "state"] == spy.states
    assert spy.states == ["queued", "underway", "completed"]
    assert [v["step_kind"] for v in recorded if v.get("kind") == "step"] == [
        str(s.kind) for s in plan.steps
    ]
    progress = [r.values["steps_done"] for r in rows if r.entity == "plots/progress"]
    assert progress == list(range(1, n + 1))


def test_step_kinds_are_enum_members_that_keep_the_plan_files_strings(tmp_path):
    plan = push_plan(tmp_path / "push.yaml")  # saved, then loaded back
    assert all(isinstance(s.kind, StepKind) for s in plan.steps)
    text = (tmp_path / "push.yaml").read_text(encoding="utf-8")
    assert "kind: approach" in text and "kind: grasp" in text and "StepKind" not in text
    assert dataclasses.replace(plan.steps[0], kind="push").kind is StepKind.PUSH
