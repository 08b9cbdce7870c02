"""Can the fleet's error model hold the plan's slack? Figures for the guarantee (runtime/execution/gating.py).

    .venv/bin/python benchmarks/guarantee.py [PLAN.yaml ...] [--fix-bound M]

For each plan (default: the shipped lab and open plans) the robots are walked through the steps
nominally (each arrives at its target, heading along its last drive; the start heading is +x as
in a run) with the default fleet's odometry error model, and the gate's rule is applied before
every step (plans/slack.py, runtime/gating.certify):

- the predicted growth per robot-step (median, p90, max; and the in-place turns behind it);
- open loop (no localizer): the first step that cannot be certified;
- closed loop with fixes of bound `--fix-bound` (default 1 mm): how many robot-steps need a fix
  before the step, how many only a fix between the turn and the drive (the turn's heading error
  is then measured away), and how many cannot be certified at all;
- the smallest slack margin the plan leaves (its slack), and the one left in the closed-loop walk.

Deterministic (no timing), so one run is the figure.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from plans.plan import load_plan
from plans.slack import NO_CLAIM, plan_slack
from runtime.config import default_fleet
from runtime.execution.gating import HEADING_ROUNDING_RAD, POSE_ROUNDING_M, certify
from runtime.execution.uncertainty import Belief
from runtime.localization.localizer import Fix

ROOT = Path(__file__).resolve().parents[1]
PLANS = [ROOT / "plans" / "examples" / "lab.yaml", ROOT / "plans" / "examples" / "open.yaml"]


def walk(plan_path: Path, fix_bound_m: float) -> dict:
    plan = load_plan(plan_path)
    fleet = default_fleet()
    slack = plan_slack(plan)
    model = fleet.robots[0].odometry
    cap = fleet.gating.hard_cap_m
    budget = fleet.budget_for(plan.margin_m)
    growth, turns, claimed_growth = [], [], []
    open_first = None
    before = after_turn = impossible = 0
    margins = []
    open_b = [
        Belief(str(i), *plan.steps[0].robots[i], 0.0, model.initial_m, model.initial_heading_rad)
        for i in range(3)
    ]
    closed_b = list(open_b)
    for k, step in enumerate(plan.steps):
        for i in range(3):
            target = step.robots[i]
            c = certify(
                open_b[i], target, step=k, robot=i, slack=slack, model=model, hard_cap_m=cap
            )
            if c.drive_m > 0:
                growth.append(c.growth_m)
                turns.append(math.degrees(c.turn_rad))
                if c.claim != NO_CLAIM:
                    claimed_growth.append(c.growth_m)
            if open_first is None and not c.held:
                open_first = (k, i, c)
            open_b[i] = _arrive(open_b[i], target, c, model)
            # closed loop: a fix (bound fix_bound_m, at the true position = the nominal one)
            b = closed_b[i]
            c = certify(b, target, step=k, robot=i, slack=slack, model=model, hard_cap_m=cap)
            if not c.held or b.radius_m > budget:
                before += 1
                b = _fixed(b, fix_bound_m)
                c = certify(b, target, step=k, robot=i, slack=slack, model=model, hard_cap_m=cap)
                if not c.held:
                    if c.start_ok and c.end_ok(c.drive_growth_refixed_m):
                        after_turn += 1  # the turn's heading error is measured away by the fix
                        c = replace(c, turn_growth_m=0.0, drive_growth_m=c.drive_growth_refixed_m)
                        b = replace(b, heading_bound_rad=_fixed(b, fix_bound_m).heading_bound_rad)
                        closed_b[i] = _arrive(b, target, c, model, refixed=True)
                        if c.claim != NO_CLAIM:
                            margins.append(c.margin_m)
                        continue
                    impossible += 1
            if c.claim != NO_CLAIM:
                margins.append(c.margin_m)
            closed_b[i] = _arrive(b, target, c, model)
    g = np.array(claimed_growth)
    return {
        "plan": plan_path.name,
        "steps": len(plan.steps),
        "growth_all": np.array(growth),
        "growth": g,
        "turns": np.array(turns),
        "plan_margin": slack.smallest_margin_m(),
        "open_first": open_first,
        "before": before,
        "after_turn": after_turn,
        "impossible": impossible,
        "closed_margin": min(margins) if margins else None,
        "robot_steps": sum(1 for s in slack.robots for r in s if r.claim != NO_CLAIM),
    }


def _fixed(b: Belief, bound_m: float) -> Belief:
    """After a fix of `bound_m` at the believed position, bounding the heading as the IR-LED
    localizer does (bound over the LEDs' 0.1 m rms radius), written into the odometry as the
    gate does (dp's rounding)."""
    fix = Fix(
        b.robot_id, b.x_m, b.y_m, b.heading_rad, bound_m, 0.0, heading_bound_rad=bound_m / 0.1
    )
    return b.fixed(fix, rounding_m=POSE_ROUNDING_M, rounding_rad=HEADING_ROUNDING_RAD)


def _arrive(b: Belief, target, c, model, *, refixed: bool = False) -> Belief:
    """The nominal belief at `target` after the step checked by `c`: disc grown by the check's
    prediction, heading bound by the model (a fix after the turn: from the fixed heading)."""
    dx, dy = target[0] - b.x_m, target[1] - b.y_m
    heading = math.atan2(dy, dx) if math.hypot(dx, dy) > 1e-9 else b.heading_rad
    turn = 0.0 if refixed else c.turn_rad
    heading_bound = model.step_growth(b.heading_bound_rad, c.drive_m, turn)[1]
    return replace(
        b,
        x_m=target[0],
        y_m=target[1],
        heading_rad=heading,
        radius_m=b.radius_m + c.growth_m,
        heading_bound_rad=heading_bound,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plans", nargs="*", type=Path, default=PLANS)
    ap.add_argument("--fix-bound", type=float, default=0.001, help="fix bound (m), default 1 mm")
    args = ap.parse_args()
    m = default_fleet().robots[0].odometry
    print(
        f"default fleet error model: {m.growth_per_m} m/m, {m.growth_per_rad} m/rad, "
        f"{m.growth_per_step_m} m/step, initial {m.initial_m} m; fix bound {args.fix_bound} m"
    )
    for path in args.plans:
        r = walk(path, args.fix_bound)
        g, t = r["growth"], r["turns"]
        print(f"\n{r['plan']}: {r['steps']} steps, {r['robot_steps']} robot-steps with a claim")
        print(
            f"  predicted growth per claimed robot-step: median {1000 * np.median(g):.1f} mm, "
            f"p90 {1000 * np.percentile(g, 90):.1f} mm, max {1000 * g.max():.1f} mm "
            f"(all moving robot-steps incl. approach: max {1000 * r['growth_all'].max():.1f} mm)"
        )
        print(
            f"  in-place turns: median {np.median(t):.0f} deg, p90 {np.percentile(t, 90):.0f} deg, "
            f"max {t.max():.0f} deg; robot-steps with growth > slack 10 mm: {(g > 0.01).sum()}"
        )
        print(f"  smallest slack in the plan: {1000 * r['plan_margin']:.2f} mm")
        k, i, c = r["open_first"] or (None, None, None)
        if c is not None:
            print(
                f"  open loop: first uncertifiable step {k} ({load_plan(path).steps[k].kind}), "
                f"robot {i}: {c.failure()}"
            )
        print(
            f"  closed loop: fix before the step {r['before']} robot-steps, fix between turn and "
            f"drive {r['after_turn']}, not certifiable even with fixes {r['impossible']}; "
            f"smallest margin left {1000 * r['closed_margin']:.2f} mm"
        )


if __name__ == "__main__":
    main()
