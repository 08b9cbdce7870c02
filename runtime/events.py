"""The run's event stream: what the executive (and its robot links) report, as typed events.

The executive never calls the recorder or the journal; it publishes events, and they subscribe:

    events = EventStream(time_s=recorder.time_s)
    journal.follow(events)       # StepMoving, StepCompleted, BeliefsSaved: durable records
    recorder.follow(events)      # everything else, and StepCompleted too: the .rrd file
    views.follow(events)         # runtime/records/camera_views.py: StepStarted, FrameSetLocalized
    events.subscribe(lambda p: print(p.steps_done), Progress)

`publish` is synchronous: every subscriber of the event's type is called, in the order they
subscribed, before it returns, and an exception of one goes to the publisher (a journal that
cannot write stops the run, as it must). So a step is journalled (flushed and fsync'ed) before
the next one starts, and the journal writes a completed step before the recording shows it.
Events are published on the executive's event loop; subscribers must be quick (the camera
views hand their work to a thread of their own).

`time_s()` is the run's clock (seconds since the run began, continued across resumes: the
recorder's); the events that carry a time for the journal take it from there.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from plans.plan import Plan
    from runtime.execution.gating import FixAttempt, GateDecision
    from runtime.execution.task_state import TaskState
    from runtime.execution.uncertainty import Belief
    from runtime.localization.led_localizer import FrameSetResult

Pose = tuple[float, float, float]  # (x_m, y_m, heading_rad)


@dataclass(frozen=True)
class PlanStarted:
    """The run (this session of it) begins with `plan`, called `plan_name`."""

    plan: Plan
    plan_name: str


@dataclass(frozen=True)
class StepStarted:
    """Step `step` of `steps` begins: the object's nominal pose and each robot's target
    (`targets[i]` for the fleet's robot i), before its guarantee is checked."""

    step: int
    object_pose: Sequence[float]
    targets: Sequence[Sequence[float]]
    kind: str
    steps: int


@dataclass(frozen=True)
class StepMoving:
    """Step `step`'s motions are about to be sent, at run time `time_s`: from here the robots
    may be anywhere along it until StepCompleted."""

    step: int
    time_s: float


@dataclass(frozen=True)
class StepCompleted:
    """Step `step` of `steps` is completed (the barrier passed) at run time `time_s`; `beliefs`
    one per robot in the fleet's order, `extra` what else the journal keeps (JSON values)."""

    step: int
    steps: int
    beliefs: tuple[Belief, ...]
    time_s: float
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class BeliefsSaved:
    """The run pauses before a step after fixes or turns changed what it believes since
    completed step `after_step`: the robots now stand at `beliefs` (a resume starts there)."""

    after_step: int
    beliefs: tuple[Belief, ...]
    time_s: float
    reason: str


@dataclass(frozen=True)
class StepStopped:
    """Step `step` was under way when the run stopped (Ctrl-C, SIGTERM, a fault, an outside
    stop): every robot was stopped and its odometry read after it stood still; `beliefs` are
    those poses with the discs grown by the part of the step driven (a resume starts there)."""

    step: int
    beliefs: tuple[Belief, ...]
    time_s: float
    reason: str


@dataclass(frozen=True)
class CommandSent:
    """A command to a robot, as text (`turn(0.5236 rad)`) and, when known, its bytes."""

    robot_id: str
    text: str
    raw: bytes | None = None


@dataclass(frozen=True)
class ReplyReceived:
    """What came back from a robot (or what became of its link), as text; `fields`: decoded
    values (numbers, strings, booleans) kept beside it."""

    robot_id: str
    text: str
    fields: Mapping[str, Any] | None = None
    raw: bytes | None = None


@dataclass(frozen=True)
class BeliefChanged:
    """One robot's believed pose (world frame) and uncertainty-disc radius (m)."""

    robot_id: str
    pose: Pose
    radius_m: float


@dataclass(frozen=True)
class FixAttempted:
    """One localizer request and what became of it (runtime/execution/gating.py)."""

    attempt: FixAttempt


@dataclass(frozen=True)
class GateDecided:
    """The gate's decision for one robot before (part of) a step and the guarantee check it
    rests on (a pause is one of them)."""

    decision: GateDecision


@dataclass(frozen=True)
class FrameSetLocalized:
    """The localizer processed one frame set (`runtime.localization.led_localizer.FrameSetResult`: the
    cameras' views, blobs, matches, fixes and refusals), answering a fix request."""

    result: FrameSetResult


@dataclass(frozen=True)
class CameraStatus:
    """Camera `camera_id` is now `status` ("moved": no fix from it until it is recalibrated),
    and why (runtime/localization/camera_health.py)."""

    camera_id: str
    status: str
    reason: str


@dataclass(frozen=True)
class StateChanged:
    """The task state changed (runtime/execution/task_state.py), and why."""

    from_state: TaskState | None
    to_state: TaskState
    reason: str


@dataclass(frozen=True)
class Progress:
    """`steps_done` of `steps` completed; this session began at step `first`, `elapsed_s` of
    wall time ago."""

    steps_done: int
    steps: int
    first: int
    elapsed_s: float


@dataclass(frozen=True)
class EventMessage:
    """A line of the run's event log: `level` as rerun's text log has them (INFO, WARN, ERROR,
    ...), `kind` what it is about (contact, redo, stopped, ...), `fields` plain values."""

    text: str
    level: str = "INFO"
    kind: str = "event"
    fields: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RunEnded:
    """The executive's run is over: every robot stopped, links closed; what was reported must
    reach its files now."""


Handler = Callable[[Any], None]


class EventStream:
    """A small synchronous publish/subscribe bus for one run (see the module docstring)."""

    def __init__(self, time_s: Callable[[], float] | None = None) -> None:
        self._subscriptions: list[tuple[tuple[type, ...], Handler]] = []
        self._by_type: dict[type, tuple[Handler, ...]] = {}
        self._time_s = time_s

    def subscribe(self, handler: Handler, *types: type) -> None:
        """Call `handler(event)` for every event of one of `types` (of any type when none)."""
        self._subscriptions.append((types, handler))
        self._by_type.clear()

    def publish(self, event: Any) -> None:
        """Hand `event` to its subscribers, in the order they subscribed, and return after."""
        handlers = self._by_type.get(type(event))
        if handlers is None:
            handlers = tuple(
                h for types, h in self._subscriptions if not types or isinstance(event, types)
            )
            self._by_type[type(event)] = handlers
        for handler in handlers:
            handler(event)

    def message(self, text: str, *, level: str = "INFO", kind: str = "event", **fields) -> None:
        """Publish an EventMessage (the signature of `Recorder.log_event`, for call sites that
        report a line)."""
        self.publish(EventMessage(text, level=level, kind=kind, fields=fields))

    def time_s(self) -> float:
        """The run's clock: seconds since the run began (0 without one)."""
        return 0.0 if self._time_s is None else self._time_s()
