"""Where a session of the executive starts from: the robots' first beliefs and how to say it.

A new run starts at the plan's step 0 positions facing `START_HEADING_RAD` (the robots are
placed facing the world's +x axis), a resume at the beliefs the journal saved; either way, when
the session measured where the robots stand before anything moved (runtime/execution/placement.py), or
where the robots stopped during a step (the journal's `stopped` record, robots on the wire),
those are the beliefs instead (`KnownStart`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from runtime.execution.uncertainty import Belief, initial_belief

#: Heading (rad) every robot's odometry is defined with at the start of a run: robots are placed
#: facing the world's +x axis (simulated robots start that way).
START_HEADING_RAD = 0.0


@dataclass(frozen=True)
class KnownStart:
    """Where the robots are known to stand when a session begins (one belief per robot) and
    how it is known (`how`: "where the cameras saw the robots")."""

    beliefs: tuple[Belief, ...]
    how: str


@dataclass(frozen=True)
class RunStart:
    """The first beliefs (one per robot), `where` the session starts (for the queued state) and
    `origin`, what the odometry is defined at (for the underway state)."""

    beliefs: tuple[Belief, ...]
    where: str
    origin: str


def run_start(
    plan, fleet, last_step: int | None, last_beliefs: Sequence[Belief], known: KnownStart | None
) -> RunStart:
    """The start of a session of `plan` with `fleet` after completed step `last_step` (None: a
    new run) whose journal saved `last_beliefs`, the robots known to stand at `known` (None:
    not known)."""
    after = "starting at step 0" if last_step is None else f"resuming after step {last_step}"
    if known is not None:
        return RunStart(known.beliefs, f"{after} from {known.how}", known.how)
    if last_step is not None:
        return RunStart(tuple(last_beliefs), f"{after} from the saved beliefs", "the saved beliefs")
    beliefs = tuple(
        initial_belief(r.id, *plan.steps[0].robots[i], START_HEADING_RAD, r.odometry)
        for i, r in enumerate(fleet.robots)
    )
    origin = f"the first step's positions, heading {START_HEADING_RAD} rad (facing +x)"
    return RunStart(beliefs, after, origin)
