"""A run's terms: how the executive is asked to drive (`ExecutiveOptions`) and how a session of
the run ended (`RunResult`, what `Executive.run` returns and the summary is made of)."""

from __future__ import annotations

from dataclasses import dataclass, field

from runtime.execution.task_state import TaskState
from runtime.execution.uncertainty import Belief


@dataclass(frozen=True)
class RunResult:
    """How a run (this session of it) ended.

    `steps_done`: completed steps in all (a resumed run counts the earlier sessions' steps);
    `first_step`: where this session began; `duration_s`: time since the run began (the recording's
    `time` line, continued across resumes); `session_s`: wall time of this session;
    `max_disc_radius_m`: largest uncertainty disc of any robot; `stop_latency_s`: signal to
    every robot's `st` acknowledged (Ctrl-C / SIGTERM only); `signal`: the signal number that
    canceled the run, `signal_received_perf_s` when its handler ran (`time.perf_counter()`);
    `step_overhead_s`: per step of this session, wall time not spent waiting for the robots'
    motions (the executive's own work: gating, journal, recording).
    `guarantee_held`: every step this session executed was certified before it moved (every
    radius within its slack, runtime/execution/gating.py); `uncertified_steps` the ones taken without
    (only with `no_guarantee`); `fixes`: localizer requests {asked, accepted, rejected, none};
    `smallest_slack_margin_m`: the least room left by any certified robot-step with a claim.
    """

    state: TaskState
    reason: str
    steps_done: int
    steps: int
    first_step: int
    duration_s: float
    session_s: float
    max_disc_radius_m: float
    beliefs: tuple[Belief, ...]
    stop_latency_s: float | None = None
    signal: int | None = None
    signal_received_perf_s: float | None = None
    step_overhead_s: tuple[float, ...] = field(default=(), repr=False)
    guarantee_held: bool = True
    fixes: dict[str, int] = field(default_factory=dict)
    smallest_slack_margin_m: float | None = None
    uncertified_steps: tuple[int, ...] = ()


@dataclass(frozen=True)
class ExecutiveOptions:
    """How the executive drives a plan; the defaults are those of `micad run` on real robots.

    `plan_name`: what the run calls the plan (default the scene's name); `wait_reconnect_s`: on a
    lost robot, pause and try to reconnect this long instead of failing (None or 0: fail);
    `poll_s`: state poll period during motions (wall s; default the fleet's heartbeat);
    `time_scale`: wall seconds per second of robot time for motion deadlines (> 1 for a
    simulator slower than real time); `handle_signals`: stop on SIGINT / SIGTERM (only when
    `run` is on the main thread); `no_guarantee`, `fix_attempts`, `contact_slack_m`: the
    guarantee (runtime/execution/gating.py, plans/slack.py).
    """

    plan_name: str | None = None
    wait_reconnect_s: float | None = None
    poll_s: float | None = None
    time_scale: float = 1.0
    handle_signals: bool = True
    no_guarantee: bool = False
    fix_attempts: int = 2
    contact_slack_m: float | None = None
