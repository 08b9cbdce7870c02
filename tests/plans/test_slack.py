"""Slack per step and robot: what each start and target must be in, and how far inside it lies."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from plans.plan import load_plan
from plans.slack import CAGE, CONTACT, NO_CLAIM, disc_slack_m, plan_slack

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "plans" / "examples"


@pytest.fixture(scope="module", params=["lab", "open"])
def plan_and_raw(request):
    path = EXAMPLES / f"{request.param}.yaml"
    return load_plan(path), yaml.safe_load(path.read_text())


def _world(pose, p):
    """Object frame -> world, written out with plain trigonometry (independent of plans.geometry)."""
    x, y, th = pose
    return (
        x + math.cos(th) * p[0] - math.sin(th) * p[1],
        y + math.sin(th) * p[0] + math.cos(th) * p[1],
    )


def test_slack_of_every_push_start_and_target_matches_an_independent_computation(plan_and_raw):
    plan, raw = plan_and_raw
    slack = plan_slack(plan)
    r = raw["micads"]["radius_m"]
    steps = raw["steps"]
    checked = 0
    for k in range(1, len(steps)):
        if steps[k]["kind"] != "push" or steps[k - 1]["kind"] != "push":
            continue
        for i in range(3):
            u_from = _world(steps[k - 1]["object"], raw["micads"]["centers"][i])
            u_to = _world(steps[k]["object"], raw["micads"]["centers"][i])
            start, target = steps[k - 1]["robots"][i], steps[k]["robots"][i]
            want_start = r - math.dist(start, u_from)
            want_target = min(r - math.dist(target, u_from), r - math.dist(target, u_to))
            got = slack.at(k, i)
            assert got.claim == CAGE
            assert got.start_slack_m == pytest.approx(want_start, abs=1e-12)
            assert got.target_slack_m == pytest.approx(want_target, abs=1e-12)
            checked += 1
    assert checked > 30


def test_push_targets_lie_at_least_the_margin_inside_both_discs(plan_and_raw):
    """Algorithm 1 picks targets in the discs shrunk by the margin: slack >= margin everywhere."""
    plan, _ = plan_and_raw
    slack = plan_slack(plan)
    for row in slack.robots:
        for s in row:
            if s.kind == "push":
                assert s.target_slack_m >= plan.margin_m - 1e-9
                assert s.start_slack_m >= plan.margin_m - 1e-9
    assert slack.smallest_margin_m() == pytest.approx(plan.margin_m, abs=1e-9)


def test_slack_is_the_distance_a_point_may_move_in_any_direction_and_stay_inside(plan_and_raw):
    """The meaning of the number: moved by just under its slack in any direction a target stays in
    both discs; moved by just over it in the worst direction it leaves one."""
    plan, _ = plan_and_raw
    slack = plan_slack(plan)
    r = plan.micads.radius_m
    angles = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    for k in range(1, len(plan.steps), 7):
        for i in range(3):
            s = slack.at(k, i)
            if s.target_requirement.claim != CAGE:
                continue
            centres = np.array(s.target_requirement.centres)
            q = np.array(s.target)
            inside = q + (s.target_slack_m - 1e-9) * dirs
            assert np.all(np.hypot(*(inside[:, None] - centres[None]).T) <= r + 1e-12)
            nearest = centres[np.argmin(r - np.hypot(*(centres - q).T))]
            away = (q - nearest) / np.linalg.norm(q - nearest)
            out = q + (s.target_slack_m + 1e-6) * away
            assert disc_slack_m(out, centres, r) < 0


def test_approach_steps_make_no_claim_and_the_cage_closes_at_the_first_push(plan_and_raw):
    plan, _ = plan_and_raw
    slack = plan_slack(plan)
    first_push = next(k for k, s in enumerate(plan.steps) if s.kind == "push")
    for k in range(first_push):
        for s in slack.robots[k]:
            assert s.claim == NO_CLAIM and s.start_slack_m is None and s.target_slack_m is None
    for s in slack.robots[first_push]:
        # the start is the contact g_i(0) the approach drove into: slack = the contact tolerance
        assert s.start_requirement.claim == CONTACT
        assert s.start_slack_m == pytest.approx(plan.margin_m)
        assert s.target_requirement.claim == CAGE


def test_final_grasp_targets_are_on_the_disc_boundary_and_carry_the_contact_tolerance(plan_and_raw):
    plan, _ = plan_and_raw
    slack = plan_slack(plan)
    r = plan.micads.radius_m
    for s in slack.robots[-1]:
        assert s.kind == "grasp" and s.claim == CONTACT
        centres = s.target_requirement.centres
        assert disc_slack_m(s.target, centres, r) == pytest.approx(0.0, abs=1e-9)  # boundary
        assert s.target_slack_m == pytest.approx(plan.margin_m)
        assert s.start_slack_m >= plan.margin_m - 1e-9  # the last push leaves g + margin * n


def test_slack_at_a_believed_position_near_a_contact_uses_up_the_offset(plan_and_raw):
    plan, _ = plan_and_raw
    slack = plan_slack(plan, contact_slack_m=0.008)
    first_push = next(k for k, s in enumerate(plan.steps) if s.kind == "push")
    s = slack.at(first_push, 0)
    g = np.array(s.start)
    outward = np.array(s.start_requirement.centres[0]) - g  # towards the disc centre: inside
    along = np.array([-outward[1], outward[0]]) / np.linalg.norm(outward)
    assert slack.start_slack_at(first_push, 0, g) == pytest.approx(0.008)
    assert slack.start_slack_at(first_push, 0, g + 0.003 * along) == pytest.approx(0.005)
    deep = g + 0.5 * outward  # half way to the centre: genuinely inside the disc
    assert slack.start_slack_at(first_push, 0, deep) == pytest.approx(
        plan.micads.radius_m / 2, rel=1e-6
    )
