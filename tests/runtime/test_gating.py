"""The gate: a step is taken only when every radius fits its slack; fixes inside the disc restore
it, anything else is refused and logged; otherwise pause before moving."""

from __future__ import annotations

import asyncio
import math
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plans.plan import load_plan
from plans.slack import plan_slack
from runtime.execution.gating import (
    POSE_ROUNDING_M,
    Decision,
    FixPhase,
    FixStatus,
    Gate,
    GateOptions,
    certify,
    judge_fix,
)
from runtime.execution.uncertainty import Belief, OdometryErrorModel, initial_belief
from runtime.localization.localizer import Fix, Localizer, NullLocalizer

ROOT = Path(__file__).resolve().parents[2]
PLAN = load_plan(ROOT / "plans" / "examples" / "open.yaml")
SLACK = plan_slack(PLAN)
MODEL = OdometryErrorModel(growth_per_m=0.015, growth_per_rad=0.002)
CAP = 0.1
#: A push step in the middle of the plan and the robot looked at.
K, I = 10, 0
RID = "scout-1"


class ScriptedLocalizer:
    """Answers each request with the next scripted item (a Fix, None, or "hang" = never answers)
    and remembers what it was asked."""

    def __init__(self, *answers):
        self.answers = list(answers)
        self.asked: list[tuple[str, float]] = []

    async def fix(self, robot_id: str, since_s: float) -> Fix | None:
        self.asked.append((robot_id, since_s))
        answer = self.answers.pop(0) if self.answers else None
        if answer == "hang":
            await asyncio.Event().wait()
        return answer


def start_belief(
    radius_m: float, k: int = K, i: int = I, *, heading: float | None = None
) -> Belief:
    """Robot i standing at step k's start (the previous target), heading along its last drive."""
    x, y = PLAN.steps[k - 1].robots[i]
    if heading is None:
        px, py = PLAN.steps[k - 2].robots[i]
        heading = math.atan2(y - py, x - px)
    return Belief(f"scout-{i + 1}", x, y, heading, radius_m)


def fix_at(x, y, *, bound=0.001, t=10.0, rid=RID) -> Fix:
    return Fix(
        rid, x, y, 0.1, bound, t, leds_used=5, cameras_used=("cam-1",), heading_bound_rad=0.001
    )


def gate(localizer=None, **rules) -> Gate:
    """A gate with the test's rules (`GateOptions` fields) overridden by `rules`."""
    options = GateOptions(**{"budget_m": 0.01, "hard_cap_m": CAP, "fix_timeout_s": 0.5, **rules})
    return Gate(localizer, plan_slack=SLACK, models=[MODEL] * 3, options=options, clock=lambda: 5.0)


def before(g: Gate, b: Belief, k: int = K, i: int = I, since: float = 5.0):
    return asyncio.run(g.before_step(b, PLAN.steps[k].robots[i], step=k, robot=i, since_s=since))


def test_null_localizer_is_a_localizer_and_never_has_a_fix():
    assert isinstance(NullLocalizer(), Localizer)
    assert asyncio.run(NullLocalizer().fix("scout-1", 0.0)) is None


def test_disc_grows_by_the_error_model_after_a_motion():
    b = initial_belief(
        "scout-1", 0.0, 0.0, 0.0, OdometryErrorModel(initial_m=0.003, initial_heading_rad=0.01)
    )
    m = OdometryErrorModel(
        growth_per_m=0.02,
        growth_per_rad=0.005,
        growth_per_step_m=0.001,
        heading_per_rad=0.02,
        heading_per_m=0.03,
    )
    after = b.moved(0.5, 0.0, 0.2, distance_m=0.5, angle_rad=-0.2, model=m)
    heading_after_turn = 0.01 + 0.02 * 0.2
    sideways = 0.5 * (heading_after_turn + 0.5 * 0.03 * 0.5)
    assert after.radius_m == pytest.approx(0.003 + 0.02 * 0.5 + 0.005 * 0.2 + 0.001 + sideways)
    assert after.heading_bound_rad == pytest.approx(heading_after_turn + 0.03 * 0.5)


def test_a_long_drive_after_a_large_turn_grows_the_disc_by_the_heading_error_it_drives_on():
    m = OdometryErrorModel()
    b = initial_belief("scout-1", 0.0, 0.0, 0.0, m)
    turned_then_driven = b.moved(2.5, 0.0, 0.0, distance_m=2.5, angle_rad=2.0, model=m)
    only_turned = b.moved(0.0, 0.0, 0.0, distance_m=0.0, angle_rad=2.0, model=m)
    only_driven = b.moved(2.5, 0.0, 0.0, distance_m=2.5, angle_rad=0.0, model=m)
    grow = [x.radius_m - b.radius_m for x in (turned_then_driven, only_turned, only_driven)]
    # 2 rad of turn leaves 0.04 rad of heading error: 10 cm sideways over 2.5 m
    assert grow[0] > grow[1] + grow[2] + 0.09


def test_a_fix_resets_the_heading_bound_only_when_it_vouches_for_the_heading():
    m = OdometryErrorModel()
    b = initial_belief("scout-1", 0.0, 0.0, 0.3, m).moved(
        1.0, 0.0, 0.3, distance_m=1.0, angle_rad=1.5, model=m
    )
    with_heading = Fix("scout-1", 1.001, 0.0, 0.31, 0.001, 5.0, heading_bound_rad=0.002)
    without = Fix("scout-1", 1.001, 0.0, 0.31, 0.001, 5.0)
    a, c = b.fixed(with_heading), b.fixed(without)
    assert (a.heading_rad, a.heading_bound_rad, a.radius_m) == (0.31, 0.002, 0.001)
    assert (c.heading_rad, c.heading_bound_rad) == (b.heading_rad, b.heading_bound_rad)
    assert b.fixed(with_heading, rounding_m=0.0018).radius_m == pytest.approx(0.0028)


def test_prediction_is_the_models_growth_for_this_steps_turn_and_drive():
    b = start_belief(0.002, heading=0.4)
    tx, ty = PLAN.steps[K].robots[I]
    c = certify(b, (tx, ty), step=K, robot=I, slack=SLACK, model=MODEL, hard_cap_m=CAP)
    d = math.hypot(tx - b.x_m, ty - b.y_m)
    turn = abs(math.remainder(math.atan2(ty - b.y_m, tx - b.x_m) - 0.4, 2 * math.pi))
    assert c.growth_m == pytest.approx(MODEL.growth_m(d, turn))
    assert c.start_slack_m == pytest.approx(SLACK.at(K, I).start_slack_m)
    assert c.target_slack_m == pytest.approx(SLACK.at(K, I).target_slack_m)
    assert c.held == (0.002 <= c.start_slack_m and 0.002 + c.growth_m <= c.target_slack_m)


def test_a_certified_robot_within_the_budget_is_not_asked():
    loc = ScriptedLocalizer()
    d = before(gate(loc), start_belief(0.001))
    assert d.kind == Decision.GO and d.check.held and loc.asked == [] and not d.attempts


def test_disc_past_its_slack_asks_and_a_fix_inside_it_restores_the_guarantee():
    b = start_belief(0.012)
    loc = ScriptedLocalizer(fix_at(b.x_m + 0.008, b.y_m, bound=0.001))
    d = before(gate(loc), b)
    assert loc.asked == [(RID, 5.0)]
    assert d.kind == Decision.GO and d.attempts[0].status == FixStatus.ACCEPTED
    assert (d.belief.x_m, d.belief.y_m) == (b.x_m + 0.008, b.y_m)
    assert d.belief.radius_m == pytest.approx(0.001 + POSE_ROUNDING_M)  # + the dp rounding
    assert d.check.held and d.check.radius_m == d.belief.radius_m


def test_fix_outside_the_disc_is_rejected_and_the_robot_pauses_before_moving():
    b = start_belief(0.012)
    far = fix_at(b.x_m + 0.05, b.y_m)
    d = before(gate(ScriptedLocalizer(far, far)), b)
    assert [a.status for a in d.attempts] == [FixStatus.REJECTED, FixStatus.REJECTED]
    assert d.kind == Decision.PAUSE and d.belief == b  # never accepted: the disc is unchanged
    assert "outside the disc" in d.attempts[0].reason
    for part in (
        RID,
        f"step {K}",
        "radius 0.0120 m",
        "predicted growth",
        "start slack",
        "target slack",
    ):
        assert part in d.reason


@pytest.mark.parametrize(
    "bad, why",
    [
        (replace(fix_at(0, 0), robot_id="scout-2"), "for robot 'scout-2'"),
        (replace(fix_at(0, 0), time_s=4.0), "stale"),
        (replace(fix_at(0, 0), bound_m=math.nan), "malformed"),
    ],
)
def test_fix_of_another_robot_stale_or_malformed_is_rejected_even_inside(bad, why):
    b = start_belief(0.012)
    bad = replace(bad, x_m=b.x_m, y_m=b.y_m)
    d = before(gate(ScriptedLocalizer(bad, bad)), b)
    assert (
        d.attempts[0].status == FixStatus.REJECTED
        and why in d.attempts[0].reason
        and d.kind == Decision.PAUSE
    )


def test_localizer_slower_than_the_timeout_counts_as_no_fix():
    d = before(gate(ScriptedLocalizer("hang", "hang"), fix_timeout_s=0.05), start_belief(0.012))
    assert [a.status for a in d.attempts] == [FixStatus.NONE, FixStatus.NONE]
    assert "within 0.05 s" in d.attempts[0].reason and d.kind == Decision.PAUSE


def test_open_loop_asks_nobody_and_pauses_before_the_step_it_cannot_certify():
    d = before(gate(None), start_belief(0.012))
    assert d.kind == Decision.PAUSE and not d.attempts and "open loop" in d.reason


def test_a_second_request_follows_a_first_one_that_failed():
    b = start_belief(0.012)
    loc = ScriptedLocalizer(None, fix_at(b.x_m, b.y_m + 0.004))
    d = before(gate(loc), b)
    assert [a.status for a in d.attempts] == [
        FixStatus.NONE,
        FixStatus.ACCEPTED,
    ] and d.kind == Decision.GO
    assert loc.asked[1][1] >= loc.asked[0][1]


def test_past_the_budget_but_certified_asks_once_and_goes_on_after_a_rejection():
    b = start_belief(0.003)
    loc = ScriptedLocalizer(fix_at(b.x_m + 1.0, b.y_m))
    d = before(gate(loc, budget_m=0.002), b)
    assert (
        [a.status for a in d.attempts] == [FixStatus.REJECTED]
        and d.kind == Decision.GO
        and d.check.held
    )


def test_a_large_turn_is_turned_first_and_the_drive_certified_by_a_fix_after_it():
    b = start_belief(0.0005)
    tx, ty = PLAN.steps[K].robots[I]
    away = math.atan2(ty - b.y_m, tx - b.x_m) + math.radians(160)  # a 160 degree turn ahead
    b = replace(b, heading_rad=away)
    loc = ScriptedLocalizer(None, None)
    g = gate(loc)
    d = before(g, b)
    # the turn leaves 0.056 rad of heading error: driven on, too much sideways drift
    assert (
        d.kind == Decision.TURN_FIRST
        and not d.check.held
        and d.check.drive_growth_refixed_m < 0.005
    )
    turned = b.moved(  # what the disc and heading bound are after the turn in place
        b.x_m,
        b.y_m,
        away - math.radians(160),
        distance_m=0.0,
        angle_rad=math.radians(160),
        model=MODEL,
    )
    assert turned.radius_m == pytest.approx(b.radius_m + d.check.turn_growth_m)
    good = fix_at(turned.x_m + 0.001, turned.y_m, bound=0.001)
    after = asyncio.run(
        gate(ScriptedLocalizer(good)).after_turn(turned, (tx, ty), step=K, robot=I, since_s=5.0)
    )
    assert (
        after.kind == Decision.GO
        and after.attempts[0].phase == FixPhase.AFTER_TURN
        and after.check.held
    )
    lost = asyncio.run(
        gate(ScriptedLocalizer(None, None)).after_turn(turned, (tx, ty), step=K, robot=I)
    )
    assert lost.kind == Decision.PAUSE and "after the turn" in lost.reason


def test_open_loop_never_turns_first():
    b = start_belief(0.0005)
    tx, ty = PLAN.steps[K].robots[I]
    b = replace(b, heading_rad=math.atan2(ty - b.y_m, tx - b.x_m) + math.radians(160))
    assert before(gate(None), b).kind == Decision.PAUSE


def test_no_guarantee_takes_the_step_uncertified_but_never_past_the_hard_cap():
    d = before(gate(None, no_guarantee=True), start_belief(0.012))
    assert d.kind == Decision.OVERRIDDEN and d.moves_uncertified and "--no-guarantee" in d.reason
    d = before(gate(None, no_guarantee=True, hard_cap_m=0.011), start_belief(0.012))
    assert d.kind == Decision.PAUSE


def test_final_grasp_is_certified_by_the_contact_tolerance_though_its_disc_slack_is_0():
    k = len(PLAN.steps) - 1

    def facing(radius, i):  # already turned toward the contact: only the closing drive is left
        b = start_belief(radius, k=k, i=i)
        tx, ty = PLAN.steps[k].robots[i]
        return replace(b, heading_rad=math.atan2(ty - b.y_m, tx - b.x_m))

    for i in range(3):
        d = before(gate(None), facing(0.002, i), k=k, i=i)
        assert d.check.claim == "contact" and d.check.target_slack_m == pytest.approx(PLAN.margin_m)
        assert d.kind == Decision.GO, (
            d.reason
        )  # 2 mm + the 1 cm closing move fits the 1 cm tolerance
        assert before(gate(None), facing(0.0099, i), k=k, i=i).kind == Decision.PAUSE


def test_judge_fix_accepts_exactly_when_the_fix_and_the_disc_can_agree():
    b = Belief(RID, 1.0, 1.0, 0.0, 0.01)
    assert judge_fix(b, fix_at(1.0105, 1.0, bound=0.001), 0.0)[0]
    assert not judge_fix(b, fix_at(1.0115, 1.0, bound=0.001), 0.0)[0]


@settings(max_examples=150, deadline=None)
@given(
    radius=st.floats(0.0, 0.03),
    dx=st.floats(-0.05, 0.05),
    dy=st.floats(-0.05, 0.05),
    bound=st.floats(0.0, 0.01),
    has_fix=st.booleans(),
    k=st.integers(1, len(PLAN.steps) - 1),
    i=st.integers(0, 2),
)
def test_a_robot_goes_only_certified_and_only_fixes_consistent_with_its_disc_are_taken(
    radius, dx, dy, bound, has_fix, k, i
):
    b = (
        start_belief(radius, k=k, i=i, heading=0.0)
        if k > 1
        else start_belief(radius, k, i, heading=0.0)
    )
    f = fix_at(b.x_m + dx, b.y_m + dy, bound=bound, rid=b.robot_id) if has_fix else None
    d = before(gate(ScriptedLocalizer(f, f)), b, k=k, i=i)
    assert d.kind in (Decision.GO, Decision.TURN_FIRST, Decision.PAUSE)
    if d.kind == Decision.GO:
        assert d.check.held
    for a in d.attempts:
        if a.status == FixStatus.ACCEPTED:
            assert math.hypot(dx, dy) <= radius + bound + 1e-12
            assert d.belief.radius_m == pytest.approx(bound + POSE_ROUNDING_M)


def test_a_pause_without_a_fix_says_why_the_localizer_had_none():
    class MovedCamera(ScriptedLocalizer):
        def why_no_fix(self, robot_id):
            return "cam-2 moved (no fix from it until it is recalibrated)"

    d = before(gate(MovedCamera(None, None)), start_belief(0.012))
    assert d.kind == Decision.PAUSE and [a.status for a in d.attempts] == [FixStatus.NONE] * 2
    assert "the localizer had no fix: cam-2 moved" in d.reason
