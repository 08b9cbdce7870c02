"""Placement: before anything moves, where every robot really stands (a fix), and whether that
is where the plan needs it.

    report = asyncio.run(measure_placement(localizer, fleet, plan, needs))
    if not report.ok: raise PlacementError(report.refusal())   # exit 2, nothing moved
    beliefs = report.beliefs(fleet)                             # the executive starts from them

A session with a rig (runtime/session.py) asks the localizer for one fix of every robot before
it connects to any, and compares each with where the plan needs it (`PlacementNeeds`): the
start of step 0 for a new run, or for a resume the pose the journal recorded at the stop. At an
approach step a robot may stand up to the fleet's `gating.placement_tolerance_m` away (it drives
its approach from where it really stands); at any other step its disc (the fix's bound) must fit
the step's start slack where it stands (plans/slack.py), as the gate will check. Headings need
no tolerance: the fix gives them. A robot that is not where it must be, or that no camera sees,
is refused: one line per robot naming where it stands, where it must stand and how far that is,
followed by the `micad scout jog` calls that would take it there.

The beliefs a session starts from are the fixes (with their bounds and what writing the pose
into the Scout's odometry loses), not the plan's assumed poses.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from runtime.config import Fleet, FleetError
from runtime.execution.gating import HEADING_ROUNDING_RAD, POSE_ROUNDING_M
from runtime.execution.uncertainty import Belief, initial_belief

if TYPE_CHECKING:
    from plans.plan import Plan
    from runtime.localization.localizer import Fix, Localizer

#: `micad scout jog` drives at most this far per call (runtime/commands/scout.py MAX_JOG_M).
JOG_MAX_M = 1.0
#: Fix requests per robot before it counts as unseen.
FIX_ATTEMPTS = 3


class PlacementError(FleetError):
    """A robot does not stand where the plan needs it (or cannot be seen): nothing moved."""


@dataclass(frozen=True)
class PlacementNeeds:
    """Where the session's first step `step` needs each robot (`beliefs`: the plan's start of
    step 0, or the journal's poses at the stop) and how that is judged (see the module
    docstring): `approach` steps by distance, others by the start slack (`start_slack`, the
    plan's `PlanSlack.start_slack_at`)."""

    step: int
    approach: bool
    beliefs: tuple[Belief, ...]
    start_slack: Callable[[int, int, tuple[float, float]], float | None]
    resumed: bool = False


@dataclass(frozen=True)
class RobotPlacement:
    """One robot: where it must stand (`needed`), the fix (None: not seen, `why`), and the
    verdict's figures."""

    robot_id: str
    url: str
    needed: Belief
    fix: Fix | None
    tolerance_m: float | None  # approach steps: the fleet's placement tolerance
    slack_m: float | None = None  # other steps: the start slack where the fix stands
    why: str = ""

    @property
    def off_m(self) -> float | None:
        if self.fix is None:
            return None
        return math.hypot(self.fix.x_m - self.needed.x_m, self.fix.y_m - self.needed.y_m)

    @property
    def radius_m(self) -> float:
        """The disc the robot starts with: the fix's bound and the odometry's rounding."""
        return (self.fix.bound_m if self.fix is not None else 0.0) + POSE_ROUNDING_M

    @property
    def ok(self) -> bool:
        if self.fix is None:
            return False
        if self.tolerance_m is not None:
            return self.off_m <= self.tolerance_m
        return self.slack_m is None or self.radius_m <= self.slack_m

    def line(self, step: int, where: str) -> str:
        """The verdict in one line for a person."""
        need = f"({self.needed.x_m:.3f}, {self.needed.y_m:.3f}) m"
        if self.fix is None:
            return f"{self.robot_id}: not seen by the cameras ({self.why}); it must stand at {need}"
        at = f"({self.fix.x_m:.3f}, {self.fix.y_m:.3f}) m"
        base = f"{self.robot_id} stands at {at}, {self.off_m:.3f} m from {need} where {where}"
        if self.tolerance_m is not None:
            return f"{base} (placement tolerance {self.tolerance_m:.3f} m)"
        slack = "no claim" if self.slack_m is None else f"{self.slack_m:.4f} m"
        return (
            f"{base}: its disc {self.radius_m:.4f} m against the start slack {slack} of step "
            f"{step} there"
        )

    def jog_lines(self) -> list[str]:
        """The `micad scout jog` calls that take the robot from its fix to where it must stand
        (a turn toward it, then straight runs of at most JOG_MAX_M)."""
        if self.fix is None or self.off_m is None or self.off_m < 1e-3:
            return []
        dx, dy = self.needed.x_m - self.fix.x_m, self.needed.y_m - self.fix.y_m
        turn = math.remainder(math.atan2(dy, dx) - self.fix.heading_rad, 2 * math.pi)
        sign = 1.0
        if abs(turn) > math.pi / 2:  # backing up turns less
            turn, sign = math.remainder(turn + math.pi, 2 * math.pi), -1.0
        lines = []
        if abs(math.degrees(turn)) >= 0.5:
            lines.append(f"micad scout jog {self.url} --turn {math.degrees(turn):.1f}")
        left = self.off_m
        while left > 1e-3:
            run = min(left, JOG_MAX_M)
            lines.append(f"micad scout jog {self.url} --forward {sign * run:.3f}")
            left -= run
        return lines


@dataclass(frozen=True)
class PlacementReport:
    """Every robot's placement for the session's first step."""

    needs: PlacementNeeds
    robots: tuple[RobotPlacement, ...]

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.robots)

    @property
    def where(self) -> str:
        n = self.needs
        if n.resumed:
            return f"the run stopped (before step {n.step})"
        return "step 0 starts"

    def lines(self) -> list[str]:
        """One line per robot, each misplaced one followed by its jog calls (indented)."""
        out = []
        for r in self.robots:
            out.append(("ok: " if r.ok else "") + r.line(self.needs.step, self.where))
            if not r.ok:
                out += [f"  {j}" for j in r.jog_lines()]
        return out

    def refusal(self) -> str:
        """The message of a refused session: the misplaced robots, then how to place them."""
        bad = [r for r in self.robots if not r.ok]
        head = (
            f"placement: {len(bad)} of {len(self.robots)} robots not where {self.where}; "
            "nothing moved. Place them, then run again:"
        )
        lines = [head]
        for r in bad:
            lines.append(r.line(self.needs.step, self.where))
            lines += [f"  {j}" for j in r.jog_lines()]
        return "\n".join(lines)

    def beliefs(self) -> list[Belief]:
        """What the executive starts from: each needed belief moved to its robot's fix."""
        return [
            r.needed.fixed(r.fix, rounding_m=POSE_ROUNDING_M, rounding_rad=HEADING_ROUNDING_RAD)
            for r in self.robots
            if r.fix is not None
        ]

    def to_dict(self) -> dict[str, Any]:
        return {
            "step": self.needs.step,
            "ok": self.ok,
            "robots": [
                {
                    "id": r.robot_id,
                    "ok": r.ok,
                    "needed": [r.needed.x_m, r.needed.y_m],
                    "fix": None if r.fix is None else [r.fix.x_m, r.fix.y_m, r.fix.heading_rad],
                    "off_m": r.off_m,
                    "tolerance_m": r.tolerance_m,
                    "slack_m": r.slack_m,
                    "jog": r.jog_lines(),
                }
                for r in self.robots
            ],
        }


def placement_needs(plan: Plan, fleet: Fleet, last_beliefs=None, step: int = 0, **slack_kw):
    """Where the session's first step needs the robots: the plan's step 0 starts (facing +x,
    the odometry's start heading) or, resuming at `step`, `last_beliefs` (the journal's)."""
    from plans.plan import StepKind
    from plans.slack import plan_slack
    from runtime.execution.run_start import START_HEADING_RAD

    if last_beliefs is None:
        beliefs = tuple(
            initial_belief(r.id, *plan.steps[0].robots[i], START_HEADING_RAD, r.odometry)
            for i, r in enumerate(fleet.robots)
        )
    else:
        beliefs = tuple(last_beliefs)
    slack = plan_slack(plan, **slack_kw)
    return PlacementNeeds(
        step=step,
        approach=plan.steps[step].kind == StepKind.APPROACH,
        beliefs=beliefs,
        start_slack=slack.start_slack_at,
        resumed=last_beliefs is not None,
    )


async def measure_placement(
    localizer: Localizer,
    fleet: Fleet,
    needs: PlacementNeeds,
    clock: Callable[[], float] = time.monotonic,
) -> PlacementReport:
    """A fix of every robot (frames taken from now on, the robots standing still) and the
    verdict of each against `needs`."""
    since = clock()
    fixes = await asyncio.gather(
        *(_fix(localizer, r.id, since, fleet.gating.fix_timeout_s) for r in fleet.robots)
    )
    robots = []
    for i, (robot, (fix, why)) in enumerate(zip(fleet.robots, fixes)):
        tolerance = fleet.gating.placement_tolerance_m if needs.approach else None
        slack = None
        if fix is not None and tolerance is None:
            slack = needs.start_slack(needs.step, i, (fix.x_m, fix.y_m))
        robots.append(
            RobotPlacement(robot.id, robot.url, needs.beliefs[i], fix, tolerance, slack, why)
        )
    return PlacementReport(needs, tuple(robots))


async def _fix(localizer: Localizer, robot_id: str, since: float, timeout_s: float):
    """(fix, "") or (None, why) after FIX_ATTEMPTS requests."""
    why = "no answer"
    for _ in range(FIX_ATTEMPTS):
        try:
            fix = await asyncio.wait_for(localizer.fix(robot_id, since), timeout_s)
        except TimeoutError:
            why = f"no fix within {timeout_s:g} s"
            continue
        if fix is not None and fix.robot_id == robot_id and fix.is_valid():
            return fix, ""
        why = "the localizer had no fix"
    return None, why


def require_placed(report: PlacementReport) -> None:
    """PlacementError (exit 2) unless every robot stands where it must."""
    if not report.ok:
        raise PlacementError(report.refusal())
