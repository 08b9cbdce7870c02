"""The run's task state, after Open-RMF's task states, with the reason for every change.

    queued -> underway -> completed
                 |  ^
                 v  |
               paused          (a hard-cap pause ends the process; a lost robot may come back)

    any non-final state -> failed | canceled

`queued`: the plan is loaded, robots not yet driven. `underway`: steps are being executed.
`paused`: the robots are stopped and the run can go on (with `--resume` after a gating pause, or
in-process when a lost robot reconnects). `completed`: every step done. `failed`: a robot or link
fault the run cannot recover from. `canceled`: stopped by the operator (Ctrl-C, SIGTERM).
Every change is recorded (the recorder's `log_state`) with its reason.

The values are the strings the recording, the journal and `micad run --json` carry.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable
from dataclasses import dataclass


class TaskState(enum.StrEnum):
    QUEUED = "queued"
    UNDERWAY = "underway"
    PAUSED = "paused"
    COMPLETED = "completed"
    FAILED = "failed"
    CANCELED = "canceled"

    @property
    def final(self) -> bool:
        return self in (TaskState.COMPLETED, TaskState.FAILED, TaskState.CANCELED)


_ALLOWED: dict[TaskState | None, tuple[TaskState, ...]] = {
    None: (TaskState.QUEUED,),
    # completed: a resumed run with nothing left
    TaskState.QUEUED: (
        TaskState.UNDERWAY,
        TaskState.COMPLETED,
        TaskState.FAILED,
        TaskState.CANCELED,
    ),
    TaskState.UNDERWAY: (
        TaskState.PAUSED,
        TaskState.COMPLETED,
        TaskState.FAILED,
        TaskState.CANCELED,
    ),
    TaskState.PAUSED: (TaskState.UNDERWAY, TaskState.FAILED, TaskState.CANCELED),
}


@dataclass(frozen=True)
class StateChange:
    from_state: TaskState | None
    to_state: TaskState
    reason: str
    time_s: float


class TaskStateMachine:
    """The current state and its history; `change` checks the transition and records it.

    `on_change(from_state, to_state, reason)` is told of every change (or None).
    """

    def __init__(
        self,
        on_change: Callable[[TaskState | None, TaskState, str], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.state: TaskState | None = None
        self.reason = ""
        self.history: list[StateChange] = []
        self._on_change = on_change
        self._clock = clock

    @property
    def final(self) -> bool:
        return self.state is not None and self.state.final

    def change(self, to_state: TaskState, reason: str) -> None:
        """Move to `to_state` because of `reason`. A change to the current state is ignored; a
        transition the diagram does not have is a bug (ValueError)."""
        to_state = TaskState(to_state)
        if to_state == self.state:
            return
        if to_state not in _ALLOWED.get(self.state, ()):
            raise ValueError(f"task state {self.state} -> {to_state} is not allowed ({reason})")
        self.history.append(StateChange(self.state, to_state, reason, self._clock()))
        previous, self.state, self.reason = self.state, to_state, reason
        if self._on_change is not None:
            self._on_change(previous, to_state, reason)
