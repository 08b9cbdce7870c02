"""Gating: the caging guarantee checked before every step, fixes to restore it, and the pause.

The guarantee (plans/slack.py says what each point of a step must be in, and how far inside it
lies: its slack). Before robot i takes step k, with r its uncertainty-disc radius and g the
growth the fleet's error model predicts for this very step (its in-place turn toward the target
and its straight drive, `OdometryErrorModel.growth_m`):

    r <= start slack (at the believed position)   and   r + g <= target slack.

Slack is concave along the segment and the disc grows along the drive, so the two ends bound
every point in between (plans/slack.py). A step is *certified* when this holds for the three
robots; the fleet's `hard_cap_m` is an extra, lower limit on r and r + g (the only one on
approach steps, which make no caging claim).

Before a step, for each robot (`Gate.before_step`):

1. certified and r <= the fleet's budget: go on odometry (no fix asked).
2. otherwise (and unless open loop: no localizer, nothing to ask) ask the localizer for a fix taken after `since_s` (the robot stands still), bounded
   by `fix_timeout_s` (a slower answer counts as "none"). The paper's rule: a fix inside the
   disc (grown by the fix's own bound, which the paper took as 0) is accepted (centre := fix, heading := fix, r := the fix's bound); a fix outside it, for
   another robot, stale or malformed is ignored and logged ("rejected"). An early request
   (certified, but past the budget) is made once per step: after a rejection the robot goes one
   more step on odometry before the next request (the paper's rule). An uncertified robot asks
   up to `fix_attempts` times: it cannot take the step on odometry.
3. still not certified: if the step would be certified but for its turn (r + drive growth would
   fit after a fix), the robot turns in place first ("turn-first": a disc-shaped robot turning
   about its centre does not move its footprint) and `Gate.after_turn` asks for a fix before the
   drive: the fix's heading removes the turn's heading error, so only the drive's growth is left.
4. else PAUSE before moving, naming robot, step, radius, predicted growth and slack.
   `no_guarantee` (micad run --no-guarantee) turns that pause into OVERRIDDEN: the step is taken
   without the guarantee, and the run records that it did not hold. The hard cap still pauses.

`certify` is the pure rule, `judge_fix` the acceptance test; `Gate` adds the localizer calls.
"""

from __future__ import annotations

import asyncio
import enum
import inspect
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from plans.slack import PlanSlack
from runtime.execution.motion_thresholds import (
    ARRIVED_M,
    HEADING_RESOLUTION_RAD,
    POSITION_RESOLUTION_M,
)
from runtime.execution.uncertainty import Belief, OdometryErrorModel
from runtime.localization.localizer import Fix, Localizer, NullLocalizer

if TYPE_CHECKING:
    from runtime.config import Fleet
    from runtime.execution.run_terms import ExecutiveOptions

#: What writing an accepted fix into the robot's odometry (dp: 1/10 inch, 1/10 degree) can lose.
POSE_ROUNDING_M = math.sqrt(2.0) * POSITION_RESOLUTION_M / 2.0
HEADING_ROUNDING_RAD = HEADING_RESOLUTION_RAD / 2.0


class Decision(enum.StrEnum):
    """What the gate decided for one robot before a step (`GateDecision.kind`)."""

    GO = "go"
    TURN_FIRST = "turn-first"
    PAUSE = "pause"
    OVERRIDDEN = "overridden"


class FixStatus(enum.StrEnum):
    """What became of one localizer request (`FixAttempt.status`)."""

    ACCEPTED = "accepted"
    REJECTED = "rejected"
    NONE = "none"


class FixPhase(enum.StrEnum):
    """When a fix was asked: before the step, between the turn and the drive, or during the
    final grasp's settle (runtime/execution/grasp_settle.py)."""

    BEFORE_STEP = "before-step"
    AFTER_TURN = "after-turn"
    SETTLE = "settle"


@dataclass(frozen=True)
class Check:
    """The guarantee for one robot before one step, at one belief (metres).

    `start_slack_m` / `target_slack_m` are None without a caging claim (approach steps).
    `turn_growth_m` / `drive_growth_m`: the model's prediction split into the part that comes
    from the in-place turn's heading error and the rest (drive and per-step terms).
    """

    robot_id: str
    step: int
    claim: str
    radius_m: float
    start_slack_m: float | None
    target_slack_m: float | None
    turn_growth_m: float
    drive_growth_m: float
    hard_cap_m: float
    turn_rad: float = 0.0
    drive_m: float = 0.0
    # the drive's growth after a fix between turn and drive that leaves the heading bound as it
    # is before the turn (what turn-first counts on)
    drive_growth_refixed_m: float = math.nan
    x_m: float = math.nan  # the believed position the check was made at (m)
    y_m: float = math.nan

    @property
    def growth_m(self) -> float:
        return self.turn_growth_m + self.drive_growth_m

    @property
    def start_ok(self) -> bool:
        ok = self.radius_m <= self.hard_cap_m
        return ok and (self.start_slack_m is None or self.radius_m <= self.start_slack_m)

    def end_ok(self, growth_m: float | None = None) -> bool:
        end = self.radius_m + (self.growth_m if growth_m is None else growth_m)
        return end <= self.hard_cap_m and (
            self.target_slack_m is None or end <= self.target_slack_m
        )

    @property
    def within_cap(self) -> bool:
        """The hard cap alone holds (r and r + growth): `no_guarantee` never goes past it."""
        return self.radius_m + max(self.growth_m, 0.0) <= self.hard_cap_m

    @property
    def held(self) -> bool:
        """Certified: the start fits its slack and the grown disc fits the target's."""
        return self.start_ok and self.end_ok()

    @property
    def margin_m(self) -> float:
        """How much room is left (m; < 0: not certified): the smaller of start slack - r and
        target slack - (r + growth), with the hard cap as the slack when there is no claim."""
        start = (
            self.hard_cap_m
            if self.start_slack_m is None
            else min(self.start_slack_m, self.hard_cap_m)
        )
        end = (
            self.hard_cap_m
            if self.target_slack_m is None
            else min(self.target_slack_m, self.hard_cap_m)
        )
        return min(start - self.radius_m, end - self.radius_m - self.growth_m)

    def describe(self) -> str:
        def s(v: float | None) -> str:
            return "none (no caging claim)" if v is None else f"{v:.4f} m"

        return (
            f"radius {self.radius_m:.4f} m, predicted growth {self.growth_m:.4f} m (turn "
            f"{math.degrees(self.turn_rad):.0f} deg: {self.turn_growth_m:.4f} m, drive "
            f"{self.drive_m:.3f} m: {self.drive_growth_m:.4f} m), start slack "
            f"{s(self.start_slack_m)}, target slack {s(self.target_slack_m)}, hard cap "
            f"{self.hard_cap_m:.4f} m"
        )

    def failure(self) -> str:
        """Why it is not certified (empty when it is)."""
        if not self.start_ok:
            return f"radius {self.radius_m:.4f} m exceeds the start slack / hard cap"
        if not self.end_ok():
            return (
                f"radius + predicted growth {self.radius_m + self.growth_m:.4f} m exceeds the "
                "target slack / hard cap"
            )
        return ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "robot_id": self.robot_id,
            "step": self.step,
            "claim": self.claim,
            "radius_m": self.radius_m,
            "start_slack_m": self.start_slack_m,
            "target_slack_m": self.target_slack_m,
            "turn_growth_m": self.turn_growth_m,
            "drive_growth_m": self.drive_growth_m,
            "growth_m": self.growth_m,
            "hard_cap_m": self.hard_cap_m,
            "margin_m": self.margin_m,
            "held": self.held,
            "x_m": self.x_m,
            "y_m": self.y_m,
        }


@dataclass(frozen=True)
class FixAttempt:
    """One localizer request: when (`phase`), what came back, what became of it and why."""

    robot_id: str
    step: int
    phase: FixPhase
    status: FixStatus
    reason: str
    radius_before_m: float
    radius_after_m: float
    fix: Fix | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "robot_id": self.robot_id,
            "step": self.step,
            "phase": self.phase,
            "status": self.status,
            "reason": self.reason,
            "radius_before_m": self.radius_before_m,
            "radius_after_m": self.radius_after_m,
        }
        if self.fix is not None:
            out["fix"] = {
                "robot_id": self.fix.robot_id,
                "x_m": self.fix.x_m,
                "y_m": self.fix.y_m,
                "heading_rad": self.fix.heading_rad,
                "bound_m": self.fix.bound_m,
                "time_s": self.fix.time_s,
                "leds_used": self.fix.leds_used,
                "cameras_used": list(self.fix.cameras_used),
            }
        return out


@dataclass(frozen=True)
class GateDecision:
    """What the gate decided for one robot before (part of) one step, and why.

    `belief` is the belief to go on with (moved to an accepted fix); `check` the guarantee at
    it; `attempts` every localizer request made for this decision, in order.
    """

    robot_id: str
    step: int
    kind: Decision
    reason: str
    belief: Belief
    check: Check
    attempts: tuple[FixAttempt, ...] = field(default=())

    @property
    def pause(self) -> bool:
        return self.kind == Decision.PAUSE

    @property
    def moves_uncertified(self) -> bool:
        return self.kind == Decision.OVERRIDDEN

    @property
    def accepted(self) -> FixAttempt | None:
        """The last accepted fix of this decision, if any."""
        for a in reversed(self.attempts):
            if a.status == FixStatus.ACCEPTED:
                return a
        return None

    def to_dict(self) -> dict[str, Any]:
        return {
            "robot_id": self.robot_id,
            "step": self.step,
            "kind": self.kind,
            "reason": self.reason,
            "radius_m": self.belief.radius_m,
            "check": self.check.to_dict(),
            "attempts": [a.to_dict() for a in self.attempts],
        }


def predicted_motion(belief: Belief, target) -> tuple[float, float]:
    """(turn_rad, drive_m) the link will do from `belief` to `target` (turn toward it, drive)."""
    dx, dy = float(target[0]) - belief.x_m, float(target[1]) - belief.y_m
    drive = math.hypot(dx, dy)
    if drive < ARRIVED_M:  # the link does not move for less
        return 0.0, 0.0
    return abs(math.remainder(math.atan2(dy, dx) - belief.heading_rad, 2 * math.pi)), drive


def certify(
    belief: Belief,
    target,
    *,
    step: int,
    robot: int,
    slack: PlanSlack,
    model: OdometryErrorModel,
    hard_cap_m: float,
) -> Check:
    """The guarantee of `belief` for step `step` of robot index `robot` toward `target`."""
    rs = slack.at(step, robot)
    turn, drive = predicted_motion(belief, target)
    if drive == 0.0:
        turn_g, drive_g = 0.0, 0.0  # nothing moves: the disc stays as it is
    else:
        # the drive's sideways drift depends on the heading bound the turn leaves
        turn_g, heading_after_turn = model.step_growth(belief.heading_bound_rad, 0.0, turn)
        turn_g -= model.growth_per_step_m
        drive_g = model.step_growth(heading_after_turn, drive, 0.0)[0]
    refixed_g = 0.0 if drive == 0.0 else model.step_growth(belief.heading_bound_rad, drive, 0.0)[0]
    return Check(
        robot_id=belief.robot_id,
        step=step,
        claim=rs.claim,
        radius_m=belief.radius_m,
        start_slack_m=slack.start_slack_at(step, robot, (belief.x_m, belief.y_m)),
        target_slack_m=rs.target_slack_m,
        turn_growth_m=turn_g,
        drive_growth_m=drive_g,
        hard_cap_m=hard_cap_m,
        turn_rad=turn,
        drive_m=drive,
        drive_growth_refixed_m=refixed_g,
        x_m=belief.x_m,
        y_m=belief.y_m,
    )


def judge_fix(belief: Belief, fix: Fix, since_s: float) -> tuple[bool, str]:
    """(accepted, reason): a fix is believed only when it is this robot's, valid, no older than
    `since_s`, and inside the disc."""
    if fix.robot_id != belief.robot_id:
        return False, f"fix is for robot {fix.robot_id!r}, not {belief.robot_id!r}"
    if not fix.is_valid():
        return False, f"fix is malformed ({fix})"
    if fix.time_s < since_s:
        return False, (
            f"fix is stale: taken at {fix.time_s:.3f} s, before {since_s:.3f} s when the robot "
            "stood still"
        )
    offset = belief.distance_to(fix.x_m, fix.y_m)
    where = f"fix ({fix.x_m:.4f}, {fix.y_m:.4f}) m is {offset:.4f} m from the believed position"
    # the fix is itself only known within its bound: it agrees with the disc when the two
    # discs meet (with a fix bound of 0 this is the paper's "inside the disc")
    reach = belief.radius_m + fix.bound_m
    disc = f"the disc of radius {belief.radius_m:.4f} m (+ the fix's bound {fix.bound_m:.4f} m)"
    if offset <= reach:
        return True, f"{where}, inside {disc}"
    return False, f"{where}, outside {disc}: ignored"


@dataclass(frozen=True)
class GateOptions:
    """The gate's rules for one run: `budget_m` ask for a fix early past this radius (m);
    `hard_cap_m` the extra limit on every radius (m); `fix_timeout_s` how long a fix may take;
    `fix_attempts` requests per uncertified robot and step; `no_guarantee` go on uncertified
    instead of pausing (recorded as OVERRIDDEN)."""

    budget_m: float
    hard_cap_m: float
    fix_timeout_s: float = 1.0
    fix_attempts: int = 2
    no_guarantee: bool = False

    def __post_init__(self) -> None:
        if not self.hard_cap_m > 0 or not self.fix_timeout_s > 0 or self.fix_attempts < 1:
            raise ValueError("hard_cap_m and fix_timeout_s must be > 0, fix_attempts >= 1")

    @classmethod
    def for_fleet(cls, fleet: Fleet, budget_m: float, run: ExecutiveOptions) -> GateOptions:
        """The rules of a run of `fleet` (its gating section) driven with `run`'s options."""
        return cls(
            budget_m=budget_m,
            hard_cap_m=fleet.gating.hard_cap_m,
            fix_timeout_s=fleet.gating.fix_timeout_s,
            fix_attempts=run.fix_attempts,
            no_guarantee=run.no_guarantee,
        )


class Gate:
    """The guarantee with its localizer: one per run, shared by the robots.

    `plan_slack`: the plan's slacks; `models[i]`: robot i's error model; `options`: the rules
    (`GateOptions`); `clock`: the time fixes are judged by (seconds, monotonic).
    """

    def __init__(
        self,
        localizer: Localizer | None,
        *,
        plan_slack: PlanSlack,
        models,
        options: GateOptions,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.localizer = localizer if localizer is not None else NullLocalizer()
        self.slack = plan_slack
        self.models = tuple(models)
        self.budget_m = float(options.budget_m)
        self.hard_cap_m = float(options.hard_cap_m)
        self.fix_timeout_s = float(options.fix_timeout_s)
        self.fix_attempts = int(options.fix_attempts)
        self.no_guarantee = bool(options.no_guarantee)
        self.clock = clock

    @property
    def open_loop(self) -> bool:
        return isinstance(self.localizer, NullLocalizer)

    def certify(self, belief: Belief, target, *, step: int, robot: int) -> Check:
        return certify(
            belief,
            target,
            step=step,
            robot=robot,
            slack=self.slack,
            model=self.models[robot],
            hard_cap_m=self.hard_cap_m,
        )

    async def before_step(
        self, belief: Belief, target, *, step: int, robot: int, since_s: float | None = None
    ) -> GateDecision:
        """The decision for robot index `robot` before step `step` toward `target`.

        Safe to run for the three robots at once (asyncio.gather)."""
        rid = belief.robot_id
        check = self.certify(belief, target, step=step, robot=robot)
        early = belief.radius_m > self.budget_m
        if check.held and not early:
            return GateDecision(
                rid, step, Decision.GO, "certified: " + check.describe(), belief, check
            )
        attempts: list[FixAttempt] = []
        # past the budget only: one early request (a rejected one is sat out on odometry: the
        # next request comes before the next step, the paper's one-more-step rule); not
        # certified: up to `fix_attempts` requests
        asks = 0 if self.open_loop else 1 if check.held else self.fix_attempts
        for _ in range(asks):
            belief, attempt = await self.ask(belief, step, FixPhase.BEFORE_STEP, since_s)
            attempts.append(attempt)
            since_s = None  # a second request wants a newer measurement
            check = self.certify(belief, target, step=step, robot=robot)
            if check.held:
                break
        if check.held:
            return GateDecision(
                rid,
                step,
                Decision.GO,
                "certified: " + check.describe(),
                belief,
                check,
                tuple(attempts),
            )
        if self._turn_first_helps(check):
            return GateDecision(
                rid,
                step,
                Decision.TURN_FIRST,
                f"not certified with the turn's growth ({check.describe()}); turning in place "
                "first, then a fix before the drive",
                belief,
                check,
                tuple(attempts),
            )
        return self._refuse(belief, check, attempts, "before moving")

    async def after_turn(
        self, belief: Belief, target, *, step: int, robot: int, since_s: float | None = None
    ) -> GateDecision:
        """After a TURN_FIRST robot has turned (its disc grown by the turn): a fix, then the
        drive's guarantee. PAUSE (or OVERRIDDEN) when no accepted fix certifies the drive."""
        rid = belief.robot_id
        check = self.certify(belief, target, step=step, robot=robot)
        attempts: list[FixAttempt] = []
        for _ in range(0 if self.open_loop else self.fix_attempts):
            if check.held:
                break
            belief, attempt = await self.ask(belief, step, FixPhase.AFTER_TURN, since_s)
            attempts.append(attempt)
            since_s = None
            check = self.certify(belief, target, step=step, robot=robot)
        if check.held:
            return GateDecision(
                rid,
                step,
                Decision.GO,
                "certified after the turn: " + check.describe(),
                belief,
                check,
                tuple(attempts),
            )
        return self._refuse(belief, check, attempts, "after the turn, before the drive")

    def _turn_first_helps(self, check: Check) -> bool:
        """A fix after the turn could certify the drive: the start fits with the turn's growth
        (the robot turns where it stands), the turn has a share of the growth, and the drive
        alone fits from a fix as good as the radius and heading bound now."""
        turn_fits = (
            check.start_slack_m is None
            or check.radius_m + check.turn_growth_m <= check.start_slack_m
        )
        return (
            not self.open_loop
            and check.start_ok
            and turn_fits
            and check.turn_growth_m > 0
            and check.end_ok(check.drive_growth_refixed_m)
        )

    def _refuse(
        self, belief: Belief, check: Check, attempts: list[FixAttempt], when: str
    ) -> GateDecision:
        asked = (
            "; fixes: " + "; ".join(f"{a.status} ({a.reason})" for a in attempts)
            if attempts
            else "; no localizer (open loop)"
            if self.open_loop
            else ""
        )
        what = (
            f"{belief.robot_id} cannot be certified for step {check.step}: {check.failure()} "
            f"({check.describe()}){asked}"
        )
        if self.no_guarantee and check.within_cap:
            return GateDecision(
                belief.robot_id,
                check.step,
                Decision.OVERRIDDEN,
                f"{what}; moving anyway (--no-guarantee): the guarantee does not hold",
                belief,
                check,
                tuple(attempts),
            )
        return GateDecision(
            belief.robot_id,
            check.step,
            Decision.PAUSE,
            f"pause {when}: {what}",
            belief,
            check,
            tuple(attempts),
        )

    async def ask(
        self, belief: Belief, step: int, phase: FixPhase, since_s: float | None
    ) -> tuple[Belief, FixAttempt]:
        """One fix request for a robot standing still since `since_s` (None: now), judged by the
        paper's rule (`judge_fix`): the belief after it (moved to an accepted fix, else as it
        was) and the attempt's record."""
        since = self.clock() if since_s is None else float(since_s)
        rid = belief.robot_id
        fix, timed_out = await self._request(rid, since)
        if fix is None:
            why = (
                f"the localizer gave no fix within {self.fix_timeout_s:g} s"
                if timed_out
                else "the localizer had no fix"
            )
            return belief, FixAttempt(
                rid, step, phase, FixStatus.NONE, why, belief.radius_m, belief.radius_m
            )
        ok, why = judge_fix(belief, fix, since)
        if not ok:
            return belief, FixAttempt(
                rid, step, phase, FixStatus.REJECTED, why, belief.radius_m, belief.radius_m, fix
            )
        after = belief.fixed(fix, rounding_m=POSE_ROUNDING_M, rounding_rad=HEADING_ROUNDING_RAD)
        return after, FixAttempt(
            rid,
            step,
            phase,
            FixStatus.ACCEPTED,
            f"{why}; radius now {after.radius_m:.4f} m",
            belief.radius_m,
            after.radius_m,
            fix,
        )

    async def _request(self, robot_id: str, since_s: float) -> tuple[Fix | None, bool]:
        try:
            answer = self.localizer.fix(robot_id, since_s)
            if inspect.isawaitable(answer):  # a plain (synchronous) localizer is accepted too
                answer = await asyncio.wait_for(answer, self.fix_timeout_s)
            return answer, False
        except TimeoutError:
            return None, True
