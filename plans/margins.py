"""The safety margin against the steps it costs.

Every target lies `margin_m` inside its discs, so Algorithm 1 steps with discs of radius
r - margin: the step length shrinks with the margin and the step count grows. The margin is the
execution's error budget (the localizer's bound plus one step of odometry growth: the command
`micad plan --fleet/--rig` works it out, plans never read a fleet); these helpers tell the user
what it costs so they can choose.
"""

from __future__ import annotations

from dataclasses import dataclass

from plans.algorithm1 import Stepper
from plans.micad import Micads
from plans.path import ObjectPath, PlanningError
from plans.scene import Scene

#: The margins (m) of the table `micad plan` prints.
TABLE_MARGINS_M = (0.002, 0.005, 0.01)
#: A margin above this share of the MICaD radius draws a warning.
WARN_SHARE = 0.5


@dataclass(frozen=True)
class MarginSteps:
    """Algorithm 1 steps along one object path with one margin (None: the margin does not fit
    in the discs, or Algorithm 1 cannot step with it)."""

    margin_m: float
    steps: int | None
    note: str = ""


def steps_for_margins(
    scene: Scene, micads: Micads, path: ObjectPath, margins_m, known: dict | None = None
) -> list[MarginSteps]:
    """Algorithm 1 run along the same object path for each margin (m); `known` maps margins
    to push-step counts already found along that path (the plan's own), which are not run
    again (Algorithm 1 is deterministic: the run would give the same count)."""
    known = known or {}
    out = []
    for m in margins_m:
        if m in known:
            out.append(MarginSteps(float(m), int(known[m])))
            continue
        if not 0 <= m < micads.radius_m:
            out.append(MarginSteps(float(m), None, f"not below r = {micads.radius_m:.4f} m"))
            continue
        try:
            out.append(MarginSteps(float(m), len(Stepper(scene, micads, path, m).run())))
        except PlanningError as exc:
            out.append(MarginSteps(float(m), None, f"blocked: {exc}"))
    return out


def margin_table(rows: list[MarginSteps], path_length_m: float, chosen_m: float) -> str:
    """The rows as a small text table (margin mm, push steps, m per push step), the chosen one
    marked."""
    lines = ["margin (mm)   push steps   m/push step"]
    for row in sorted(rows, key=lambda r: r.margin_m):
        mark = "  <- this plan" if abs(row.margin_m - chosen_m) < 1e-12 else ""
        if row.steps is None:
            lines.append(f"{row.margin_m * 1e3:>11.1f}   {'-':>10}   {row.note}{mark}")
        else:
            per = path_length_m / max(row.steps, 1)
            lines.append(f"{row.margin_m * 1e3:>11.1f}   {row.steps:>10}   {per:.4f}{mark}")
    return "\n".join(lines)


def margin_warning(margin_m: float, radius_m: float, steps: int, steps_at_half: int | None) -> str:
    """A warning when the margin takes more than WARN_SHARE of the MICaD radius, with the steps
    it costs against a margin of half the radius; '' otherwise."""
    if margin_m <= WARN_SHARE * radius_m:
        return ""
    share = margin_m / radius_m
    cost = (
        f"{steps} push steps instead of {steps_at_half} with a margin of {WARN_SHARE * radius_m:.4f} m"
        if steps_at_half is not None
        else f"{steps} push steps"
    )
    return (
        f"warning: the margin {margin_m:.4f} m takes {share:.0%} of the MICaD radius "
        f"{radius_m:.4f} m: {cost}; a more accurate localizer or odometry would save steps"
    )
