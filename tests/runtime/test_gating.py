"""The gating rule: ask past the budget, believe only fixes inside the disc, pause past the cap."""

from __future__ import annotations

import asyncio
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from runtime.gating import (
    ACCEPTED,
    HELD,
    KINDS,
    NONE,
    NOT_NEEDED,
    PAUSE,
    REJECTED,
    Gate,
    decide,
    needs_fix,
)
from runtime.localizer import Fix, Localizer, NullLocalizer
from runtime.uncertainty import Belief, OdometryErrorModel, initial_belief

BUDGET, CAP = 0.01, 0.05
MODEL = OdometryErrorModel(growth_per_m=0.02, growth_per_rad=0.005, growth_per_step_m=0.001)


class ScriptedLocalizer:
    """Answers each request with the next scripted item (a Fix, None, or "hang" = never answers)
    and remembers what it was asked."""

    def __init__(self, *answers):
        self.answers = list(answers)
        self.asked: list[tuple[str, float]] = []

    async def fix(self, robot_id: str, since_s: float) -> Fix | None:
        self.asked.append((robot_id, since_s))
        answer = self.answers.pop(0)
        if answer == "hang":
            await asyncio.Event().wait()
        return answer


def belief(radius_m: float, x: float = 1.0, y: float = 2.0, rid: str = "scout-1") -> Belief:
    return Belief(rid, x, y, 0.3, radius_m)


def fix_at(
    x: float, y: float, *, bound: float = 0.002, t: float = 10.0, rid: str = "scout-1"
) -> Fix:
    return Fix(rid, x, y, 0.25, bound, t, leds_used=5, cameras_used=("cam-1",))


def check(gate: Gate, b: Belief, step: int, since_s: float = 5.0):
    return asyncio.run(gate.check(b, step=step, budget_m=BUDGET, since_s=since_s))


def test_null_localizer_is_a_localizer_and_never_has_a_fix():
    assert isinstance(NullLocalizer(), Localizer)
    assert asyncio.run(NullLocalizer().fix("scout-1", 0.0)) is None


def test_disc_grows_by_the_error_model_after_a_motion():
    b = initial_belief("scout-1", 0.0, 0.0, 0.0, OdometryErrorModel(initial_m=0.003))
    after = b.moved(0.5, 0.0, 0.2, distance_m=0.5, angle_rad=-0.2, model=MODEL)
    assert after.radius_m == pytest.approx(0.003 + 0.02 * 0.5 + 0.005 * 0.2 + 0.001)
    assert (after.x_m, after.y_m, after.heading_rad) == (0.5, 0.0, 0.2)


def test_within_budget_the_localizer_is_not_asked():
    loc = ScriptedLocalizer()
    d = check(Gate(loc, hard_cap_m=CAP), belief(0.01), step=3)
    assert d.kind == NOT_NEEDED and not d.asked and loc.asked == []
    assert d.belief == belief(0.01)


def test_fix_inside_the_disc_is_accepted_centre_moves_radius_becomes_bound():
    loc = ScriptedLocalizer(fix_at(1.01, 2.01, bound=0.003))
    d = check(Gate(loc, hard_cap_m=CAP), belief(0.02), step=4, since_s=7.5)
    assert d.kind == ACCEPTED and d.fix_status == ACCEPTED
    assert (d.belief.x_m, d.belief.y_m, d.belief.heading_rad, d.belief.radius_m) == (
        1.01,
        2.01,
        0.25,
        0.003,
    )
    assert loc.asked == [("scout-1", 7.5)]  # asked for a fix newer than the end of the motion
    assert d.radius_before_m == 0.02 and "inside the disc" in d.reason


def test_fix_outside_the_disc_is_rejected_and_belief_kept():
    loc = ScriptedLocalizer(fix_at(1.05, 2.0))
    d = check(Gate(loc, hard_cap_m=CAP), belief(0.02), step=4)
    assert d.kind == REJECTED and d.belief == belief(0.02)
    assert "outside the disc" in d.reason and "one more step" in d.reason
    assert d.fix == fix_at(1.05, 2.0)  # kept for the log


def test_no_fix_keeps_going_on_odometry():
    d = check(Gate(NullLocalizer(), hard_cap_m=CAP), belief(0.02), step=4)
    assert d.kind == NONE and d.belief == belief(0.02) and d.asked
    assert "no fix" in d.reason


@pytest.mark.parametrize(
    "bad,why",
    [
        (fix_at(1.0, 2.0, rid="scout-2"), "is for robot 'scout-2'"),
        (fix_at(1.0, 2.0, t=4.0), "stale"),
        (fix_at(1.0, float("nan")), "malformed"),
        (fix_at(1.0, 2.0, bound=-0.001), "malformed"),
    ],
)
def test_fix_of_another_robot_stale_or_malformed_is_rejected_even_inside(bad, why):
    d = check(Gate(ScriptedLocalizer(bad), hard_cap_m=CAP), belief(0.02), step=1, since_s=5.0)
    assert d.kind == REJECTED and why in d.reason and d.belief == belief(0.02)


def test_rejected_then_next_step_asks_again_and_accepts():
    loc = ScriptedLocalizer(fix_at(1.5, 2.0), fix_at(1.0, 2.02, bound=0.001))
    gate = Gate(loc, hard_cap_m=CAP)
    b = belief(0.02)
    d1 = check(gate, b, step=5, since_s=5.0)
    assert d1.kind == REJECTED and gate.rejected_at("scout-1") == 5
    b = d1.belief.moved(1.0, 2.01, 0.3, distance_m=0.1, angle_rad=0.0, model=MODEL)  # one more step
    d2 = check(gate, b, step=6, since_s=6.0)
    assert d2.kind == ACCEPTED and d2.belief.radius_m == 0.001
    assert loc.asked == [("scout-1", 5.0), ("scout-1", 6.0)]
    assert gate.rejected_at("scout-1") is None


def test_after_a_rejection_no_second_request_before_one_more_step():
    loc = ScriptedLocalizer(fix_at(1.5, 2.0))  # a second request would fail: nothing scripted
    gate = Gate(loc, hard_cap_m=CAP)
    assert check(gate, belief(0.02), step=5).kind == REJECTED
    again = check(gate, belief(0.02), step=5)
    assert again.kind == HELD and not again.asked and "one more step" in again.reason
    assert len(loc.asked) == 1


def test_rejection_of_one_robot_does_not_hold_another():
    loc = ScriptedLocalizer(fix_at(1.5, 2.0), None)
    gate = Gate(loc, hard_cap_m=CAP)
    assert check(gate, belief(0.02), step=2).kind == REJECTED
    assert check(gate, belief(0.02, rid="scout-2"), step=2).kind == NONE
    assert [a[0] for a in loc.asked] == ["scout-1", "scout-2"]


def test_repeated_none_grows_the_disc_until_the_hard_cap_pauses():
    gate = Gate(NullLocalizer(), hard_cap_m=CAP)
    b = belief(0.0)
    kinds = []
    for step in range(1, 100):
        b = b.moved(b.x_m + 0.2, b.y_m, 0.3, distance_m=0.2, angle_rad=0.1, model=MODEL)
        d = check(gate, b, step=step)
        kinds.append(d.kind)
        if d.pause:
            break
    growth = MODEL.growth_m(0.2, 0.1)
    first_over_budget = math.floor(BUDGET / growth) + 1
    first_over_cap = math.floor(CAP / growth) + 1
    assert kinds[: first_over_budget - 1] == [NOT_NEEDED] * (first_over_budget - 1)
    assert kinds[first_over_budget - 1 : first_over_cap - 1] == [NONE] * (
        first_over_cap - first_over_budget
    )
    assert kinds[-1] == PAUSE and len(kinds) == first_over_cap
    assert d.fix_status == NONE and "past the hard cap" in d.reason and "scout-1" in d.reason


def test_rejected_fix_past_the_cap_pauses_and_keeps_the_rejection():
    d = check(Gate(ScriptedLocalizer(fix_at(2.0, 2.0)), hard_cap_m=CAP), belief(0.06), step=9)
    assert d.kind == PAUSE and d.fix_status == REJECTED and "rejected" in d.reason


def test_accepted_fix_past_the_cap_resumes_below_it():
    d = check(
        Gate(ScriptedLocalizer(fix_at(1.03, 2.0, bound=0.002)), hard_cap_m=CAP),
        belief(0.06),
        step=9,
    )
    assert d.kind == ACCEPTED and d.belief.radius_m == 0.002


def test_localizer_that_hangs_counts_as_no_fix_after_the_timeout():
    gate = Gate(ScriptedLocalizer("hang"), hard_cap_m=CAP, fix_timeout_s=0.05)
    d = check(gate, belief(0.02), step=1)
    assert d.kind == NONE and "within 0.05 s" in d.reason


def test_three_robots_checked_at_once_each_get_their_own_answer():
    class PerRobot:
        async def fix(self, robot_id, since_s):
            await asyncio.sleep(0)  # let the three requests interleave
            return {"a": fix_at(1.0, 2.0, rid="a"), "b": fix_at(3.0, 2.0, rid="b")}.get(robot_id)

    async def run():
        gate = Gate(PerRobot(), hard_cap_m=CAP)
        return await asyncio.gather(
            *(gate.check(belief(0.02, rid=r), step=1, budget_m=BUDGET, since_s=5.0) for r in "abc")
        )

    assert [d.kind for d in asyncio.run(run())] == [ACCEPTED, REJECTED, NONE]


def test_decision_to_dict_is_plain_values():
    d = check(Gate(ScriptedLocalizer(fix_at(1.0, 2.0)), hard_cap_m=CAP), belief(0.02), step=1)
    out = d.to_dict()
    assert (
        out["kind"] == ACCEPTED
        and out["fix"]["cameras_used"] == ["cam-1"]
        and out["radius_m"] == 0.002
    )


# -- properties of the pure rule ---------------------------------------------------------------
coord = st.floats(-10, 10, allow_nan=False)
radius = st.floats(0, 0.2, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(
    r=radius,
    budget=st.floats(0.001, 0.1),
    cap=st.floats(0.001, 0.3),
    fx=coord,
    fy=coord,
    bound=st.floats(0, 0.05),
    has_fix=st.booleans(),
)
def test_rule_properties(r, budget, cap, fx, fy, bound, has_fix):
    b = Belief("r", 1.0, 2.0, 0.0, r)
    fix = Fix("r", fx, fy, 0.1, bound, 10.0) if has_fix else None
    d = decide(b, fix, step=3, budget_m=budget, hard_cap_m=cap, since_s=5.0)
    assert d.kind in KINDS and d.reason
    # the localizer's answer matters only past the budget
    assert (d.fix_status is None) == (not needs_fix(b, budget))
    # a belief changes only by accepting a fix that lies inside the disc
    if d.fix_status == ACCEPTED:
        assert (
            b.contains(fx, fy)
            and d.belief.radius_m == bound
            and (d.belief.x_m, d.belief.y_m) == (fx, fy)
        )
    else:
        assert d.belief == b
    if has_fix and needs_fix(b, budget):
        assert d.fix_status == (ACCEPTED if b.contains(fx, fy) else REJECTED)
    # pause exactly when the radius to go on with is past the cap
    assert d.pause == (d.belief.radius_m > cap)


@settings(max_examples=100, deadline=None)
@given(
    script=st.lists(st.sampled_from(["inside", "outside", "none"]), min_size=1, max_size=30),
    step_m=st.floats(0.01, 0.3),
)
def test_sequences_never_go_past_the_cap_unpaused_and_ask_at_most_once_per_step(script, step_m):
    """Drive a robot step by step with a scripted localizer: every step over the budget asks once;
    the gate never lets a radius past the cap go on without pausing."""
    answers = []
    for s in script:
        answers.append({"inside": "in", "outside": "out", "none": None}[s])

    class Scripted:
        def __init__(self):
            self.asked_steps: list[int] = []
            self.step = 0
            self.belief = None

        async def fix(self, robot_id, since_s):
            self.asked_steps.append(self.step)
            a = (
                answers[len(self.asked_steps) - 1]
                if len(self.asked_steps) <= len(answers)
                else None
            )
            b = self.belief
            if a == "in":
                return Fix(robot_id, b.x_m + 0.5 * b.radius_m, b.y_m, 0.0, 0.001, since_s)
            if a == "out":
                return Fix(robot_id, b.x_m + 2 * b.radius_m + 0.01, b.y_m, 0.0, 0.001, since_s)
            return None

    loc = Scripted()
    gate = Gate(loc, hard_cap_m=CAP)
    b = Belief("r", 0.0, 0.0, 0.0, 0.0)
    for step in range(1, 40):
        b = b.moved(b.x_m + step_m, 0.0, 0.0, distance_m=step_m, angle_rad=0.0, model=MODEL)
        loc.step, loc.belief = step, b
        d = asyncio.run(gate.check(b, step=step, budget_m=BUDGET, since_s=float(step)))
        assert d.asked == (b.radius_m > BUDGET)
        assert (d.kind == PAUSE) == (d.belief.radius_m > CAP)
        if d.pause:
            break
        b = d.belief
        assert b.radius_m <= CAP
    assert len(loc.asked_steps) == len(set(loc.asked_steps))
