"""Gating: when to ask the localizer for a fix, whether to believe it, and when to stop.

The rule (DESIGN.md, the paper's Sec. V), checked for each robot after every step's motion:

1. radius <= the step's budget: keep going on odometry ("not-needed").
2. radius > budget: ask the localizer for a fix taken after the motion ended.
   - a fix inside the disc is accepted: centre := fix, radius := the fix's bound ("accepted");
   - a fix outside the disc (or for another robot, stale, or malformed) is ignored and logged
     ("rejected"); the robot goes on one more step on odometry before it may ask again
     (asking again at the same step gives "held");
   - no fix ("none"): go on on odometry, ask again after the next step.
3. Whatever happened above, a radius past `hard_cap_m` means the caging guarantee can no longer
   be trusted: the decision is "pause" (the executive stops the robots and says why);
   `fix_status` keeps what the localizer part said.

`decide` is the pure rule; `Gate` adds the localizer call (with a timeout) and remembers
rejections for the one-more-step rule. The executive logs every `GateDecision`.
"""

from __future__ import annotations

import asyncio
import inspect
from dataclasses import dataclass, replace
from typing import Any

from runtime.localizer import Fix, Localizer
from runtime.uncertainty import Belief

NOT_NEEDED = "not-needed"
ACCEPTED = "accepted"
REJECTED = "rejected"
NONE = "none"
HELD = "held"
PAUSE = "pause"
#: Every decision kind; `GateDecision.kind` is one of these.
KINDS = (NOT_NEEDED, ACCEPTED, REJECTED, NONE, HELD, PAUSE)


@dataclass(frozen=True)
class GateDecision:
    """What the gate decided for one robot after one step, and why.

    `kind` is the overall decision (PAUSE overrides the rest); `fix_status` is what became of the
    localizer part (ACCEPTED, REJECTED, NONE, HELD, or None when no fix was needed). `belief` is
    the belief to go on with (moved to the fix when accepted, unchanged otherwise).
    """

    robot_id: str
    step: int
    kind: str
    reason: str
    belief: Belief
    radius_before_m: float
    budget_m: float
    hard_cap_m: float
    fix: Fix | None = None
    fix_status: str | None = None

    @property
    def pause(self) -> bool:
        return self.kind == PAUSE

    @property
    def asked(self) -> bool:
        """True when the localizer was asked at this step."""
        return self.fix_status in (ACCEPTED, REJECTED, NONE)

    def to_dict(self) -> dict[str, Any]:
        """Plain values for logs and the recording."""
        out: dict[str, Any] = {
            "robot_id": self.robot_id,
            "step": self.step,
            "kind": self.kind,
            "reason": self.reason,
            "fix_status": self.fix_status,
            "radius_before_m": self.radius_before_m,
            "radius_m": self.belief.radius_m,
            "budget_m": self.budget_m,
            "hard_cap_m": self.hard_cap_m,
        }
        if self.fix is not None:
            out["fix"] = {
                "x_m": self.fix.x_m,
                "y_m": self.fix.y_m,
                "heading_rad": self.fix.heading_rad,
                "bound_m": self.fix.bound_m,
                "time_s": self.fix.time_s,
                "leds_used": self.fix.leds_used,
                "cameras_used": list(self.fix.cameras_used),
            }
        return out


def needs_fix(belief: Belief, budget_m: float) -> bool:
    """True when the disc has grown past the step's budget."""
    return belief.radius_m > budget_m


def judge_fix(belief: Belief, fix: Fix, since_s: float) -> tuple[bool, str]:
    """(accepted, reason): a fix is believed only when it is this robot's, valid, no older than
    `since_s`, and inside the disc."""
    if fix.robot_id != belief.robot_id:
        return False, f"fix is for robot {fix.robot_id!r}, not {belief.robot_id!r}"
    if not fix.is_valid():
        return False, f"fix is malformed ({fix})"
    if fix.time_s < since_s:
        return False, (
            f"fix is stale: taken at {fix.time_s:.3f} s, before the motion ended at {since_s:.3f} s"
        )
    offset = belief.distance_to(fix.x_m, fix.y_m)
    where = f"fix ({fix.x_m:.4f}, {fix.y_m:.4f}) m is {offset:.4f} m from the believed position"
    if offset <= belief.radius_m:
        return True, f"{where}, inside the disc of radius {belief.radius_m:.4f} m"
    return False, f"{where}, outside the disc of radius {belief.radius_m:.4f} m"


def decide(
    belief: Belief,
    fix: Fix | None,
    *,
    step: int,
    budget_m: float,
    hard_cap_m: float,
    since_s: float,
    no_fix_reason: str = "the localizer had no fix",
) -> GateDecision:
    """The gating rule for one robot after the motion of `step`.

    `fix` is the localizer's answer when it was asked (None for no fix, explained by
    `no_fix_reason`); it is only looked at when the radius exceeds `budget_m`.
    """
    base = dict(
        robot_id=belief.robot_id,
        step=step,
        radius_before_m=belief.radius_m,
        budget_m=budget_m,
        hard_cap_m=hard_cap_m,
    )
    if not needs_fix(belief, budget_m):
        # capped too: a budget above the cap (a bad configuration) must not skip the pause
        return _capped(
            GateDecision(
                kind=NOT_NEEDED,
                belief=belief,
                fix=None,
                fix_status=None,
                reason=f"radius {belief.radius_m:.4f} m within the budget {budget_m:.4f} m",
                **base,
            )
        )
    over = f"radius {belief.radius_m:.4f} m over the budget {budget_m:.4f} m"
    if fix is None:
        status, after, reason = NONE, belief, f"{over}; {no_fix_reason}; going on on odometry"
    else:
        ok, why = judge_fix(belief, fix, since_s)
        if ok:
            after = belief.fixed(fix)
            status, reason = ACCEPTED, f"{over}; {why}; radius now {after.radius_m:.4f} m"
        else:
            status, after = REJECTED, belief
            reason = f"{over}; fix rejected: {why}; one more step on odometry before asking again"
    return _capped(
        GateDecision(kind=status, belief=after, fix=fix, fix_status=status, reason=reason, **base)
    )


def held(
    belief: Belief, *, step: int, rejected_at_step: int, budget_m: float, hard_cap_m: float
) -> GateDecision:
    """The decision when a fix was rejected at this very step: no new request until one more step
    has been driven on odometry."""
    reason = (
        f"radius {belief.radius_m:.4f} m over the budget {budget_m:.4f} m; a fix was rejected "
        f"at step {rejected_at_step}; one more step on odometry before asking again"
    )
    return _capped(
        GateDecision(
            robot_id=belief.robot_id,
            step=step,
            kind=HELD,
            reason=reason,
            belief=belief,
            radius_before_m=belief.radius_m,
            budget_m=budget_m,
            hard_cap_m=hard_cap_m,
            fix=None,
            fix_status=HELD,
        )
    )


def _capped(d: GateDecision) -> GateDecision:
    if d.belief.radius_m <= d.hard_cap_m:
        return d
    reason = (
        f"uncertainty disc of {d.robot_id} is {d.belief.radius_m:.4f} m, past the hard cap "
        f"{d.hard_cap_m:.4f} m: the object may no longer be caged ({d.reason})"
    )
    return replace(d, kind=PAUSE, reason=reason)


class Gate:
    """The gating rule with its localizer: one per run, shared by the robots.

    State: the step at which each robot last had a fix rejected (the one-more-step rule).
    """

    def __init__(
        self, localizer: Localizer, *, hard_cap_m: float, fix_timeout_s: float = 1.0
    ) -> None:
        if not hard_cap_m > 0 or not fix_timeout_s > 0:
            raise ValueError("hard_cap_m and fix_timeout_s must be > 0")
        self.localizer = localizer
        self.hard_cap_m = float(hard_cap_m)
        self.fix_timeout_s = float(fix_timeout_s)
        self._rejected_at: dict[str, int] = {}

    def rejected_at(self, robot_id: str) -> int | None:
        """The step at which `robot_id` last had a fix rejected, if any."""
        return self._rejected_at.get(robot_id)

    async def check(
        self, belief: Belief, *, step: int, budget_m: float, since_s: float
    ) -> GateDecision:
        """Apply the rule to `belief` after the motion of `step` ended at `since_s` (executive clock).

        Asks the localizer only when the radius is over `budget_m` and no fix was rejected at this
        step; waits at most `fix_timeout_s` for it (a timeout counts as no fix). Safe to run for the
        three robots at once (asyncio.gather).
        """
        rid = belief.robot_id
        if not needs_fix(belief, budget_m):
            return decide(
                belief,
                None,
                step=step,
                budget_m=budget_m,
                hard_cap_m=self.hard_cap_m,
                since_s=since_s,
            )
        last = self._rejected_at.get(rid)
        if last is not None and step <= last:
            return held(
                belief,
                step=step,
                rejected_at_step=last,
                budget_m=budget_m,
                hard_cap_m=self.hard_cap_m,
            )
        fix, timed_out = await self._ask(rid, since_s)
        why_none = (
            f"the localizer gave no fix within {self.fix_timeout_s:g} s"
            if timed_out
            else "the localizer had no fix"
        )
        d = decide(
            belief,
            fix,
            step=step,
            budget_m=budget_m,
            hard_cap_m=self.hard_cap_m,
            since_s=since_s,
            no_fix_reason=why_none,
        )
        if d.fix_status == REJECTED:
            self._rejected_at[rid] = step
        elif d.fix_status == ACCEPTED:
            self._rejected_at.pop(rid, None)
        return d

    async def _ask(self, robot_id: str, since_s: float) -> tuple[Fix | None, bool]:
        try:
            answer = self.localizer.fix(robot_id, since_s)
            if inspect.isawaitable(answer):  # a plain (synchronous) localizer is accepted too
                answer = await asyncio.wait_for(answer, self.fix_timeout_s)
            return answer, False
        except TimeoutError:
            return None, True
