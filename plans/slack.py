"""Slack: how far each robot's start and target lie inside the capture discs it must be in.

The caging guarantee of a plan (Sec. II-III of the paper) holds while every robot is inside its
MICaD. A robot is only known up to its uncertainty disc (runtime/execution/uncertainty.py), so a step keeps
the guarantee when the disc fits: its radius is at most the *slack* of the point it stands on,
and its radius plus the growth of the step is at most the slack of the target. This module gives
those slacks from the plan alone (planner layer: no runtime imports).

Step semantics (docs/plan-format.md): in step k every robot drives a straight segment from its
start (step k-1's target) to its target `steps[k].robots[i]`; the object goes from
`steps[k-1].object` (the "from" pose) to `steps[k].object` (the "to" pose). With r the MICaD
radius and D_i(p) disc i at object pose p, the slack of a point q in a set of discs is

    slack(q) = min over the discs of ( r - |q - centre| )        (metres; < 0: outside)

What robot i must be in, per kind of step k:

- `push`: start in D_i(from); target in D_i(from) ∩ D_i(to). Both are discs ("cage" claim).
  Slack is concave (a minimum of concave functions), so along the straight segment it is at
  least the linear interpolation of the two ends: an uncertainty disc whose radius grows
  linearly along the drive from <= start slack to <= target slack stays inside D_i(from) all
  the way.
- `grasp` (the last step): start in D_i(from) as for a push; the target is g_i(1), the
  immobilizing contact, on the disc's boundary by construction (disc slack 0). A disc slack
  cannot be positive there, so the target carries the "contact" claim instead: the last push
  step leaves the robot at g_i + margin * n_i (n_i the edge's outward normal: the point of the
  shrunk disc nearest the edge), and the grasp is the straight move of `margin_m` along -n_i
  into contact. The object itself stops a robot that overshoots inward (the executive lets the
  grasp stall on contact), so only the error along the edge and outward counts: a robot within
  `contact_slack_m` (the plan's margin) of g_i still touches its own edge next to g_i (edges are
  decimetres long), stays inside D_i up to the last r - sqrt(r^2 - e^2) (< 0.6 mm for e <= 1 cm,
  r = 8.6 cm) before contact, and the three contact normals meet within that distance of the
  normal point. The target slack of a grasp is therefore `contact_slack_m`.
- `approach` (all first, t = 0): before the cage closes there is no capture disc to be in, so
  there is no caging claim ("none"): the approach route is planned collision-free with a
  clearance (plans/approach.py) and driven on odometry; the gate only applies the fleet's hard
  cap there. The cage closes at the first push step: its start is g_i(0), the contact the last
  approach step drove into, so the first push step's start carries the contact claim (slack
  `contact_slack_m`) and a robot that arrives there with a larger disc needs a fix before the
  push may begin.

A start or target "at a contact" is the point g_i of its pose (to 1e-6 m). The slack at a
believed position c near a contact g is max(disc slack(c), contact_slack_m - |c - g|): either
genuinely inside the discs, or within the contact tolerance of the contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plans.geometry import to_world
from plans.plan import Plan

CAGE = "cage"  # the point must be inside discs
CONTACT = "contact"  # the point is a grasp contact (see the module docstring)
NO_CLAIM = "none"  # approach: no capture disc yet
#: A plan point within this distance (m) of g_i is that contact.
CONTACT_MATCH_M = 1e-6


@dataclass(frozen=True)
class Requirement:
    """Where one point of a step must be: discs (centres, world frame, m) and/or a contact.

    `claim` is CAGE (inside every disc of `centres`), CONTACT (within `contact_slack_m` of
    `contact`, or inside the discs) or NO_CLAIM (nothing: approach steps).
    """

    claim: str
    centres: tuple[tuple[float, float], ...] = ()
    contact: tuple[float, float] | None = None

    def slack_at(self, q, radius_m: float, contact_slack_m: float) -> float | None:
        """Slack (m) of point `q` for this requirement; None without a claim."""
        if self.claim == NO_CLAIM:
            return None
        q = np.asarray(q, dtype=float)
        disc = disc_slack_m(q, self.centres, radius_m) if self.centres else -np.inf
        if self.claim == CONTACT:
            near = contact_slack_m - float(np.hypot(*(q - np.asarray(self.contact))))
            return float(max(disc, near))
        return float(disc)


@dataclass(frozen=True)
class RobotSlack:
    """Robot `robot` (index) at step `step`: what its start and target must be in, and the slack
    (m) of the plan's start and target points (None without a claim)."""

    step: int
    robot: int
    kind: str
    start: tuple[float, float]
    target: tuple[float, float]
    start_requirement: Requirement
    target_requirement: Requirement
    start_slack_m: float | None
    target_slack_m: float | None

    @property
    def claim(self) -> str:
        """The step's claim for this robot: the target's (CONTACT for the grasp), else the
        start's (CONTACT for the first push step), NO_CLAIM for approach steps."""
        if self.target_requirement.claim != CAGE:
            return self.target_requirement.claim
        return self.start_requirement.claim


@dataclass(frozen=True)
class PlanSlack:
    """Slack of every step of a plan: `robots[k][i]` for step k and robot i (step 0, where the
    robots stand when the run begins, has no claim)."""

    radius_m: float
    contact_slack_m: float
    robots: tuple[tuple[RobotSlack, RobotSlack, RobotSlack], ...]

    def at(self, step: int, robot: int) -> RobotSlack:
        return self.robots[step][robot]

    def start_slack_at(self, step: int, robot: int, q) -> float | None:
        """Slack (m) of a believed start position `q` (not the plan's start) at `step`."""
        return self.robots[step][robot].start_requirement.slack_at(
            q, self.radius_m, self.contact_slack_m
        )

    def smallest_margin_m(self) -> float | None:
        """The smallest slack of any claimed point of the plan (m), None if nothing is claimed."""
        values = [
            v
            for step in self.robots
            for s in step
            for v in (s.start_slack_m, s.target_slack_m)
            if v is not None
        ]
        return min(values) if values else None


def disc_slack_m(q, centres, radius_m: float) -> float:
    """min over `centres` of radius_m - |q - centre| (m): how far q lies inside every disc."""
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    d = np.hypot(*(c - np.asarray(q, dtype=float)).T)
    return float(np.min(radius_m - d))


def plan_slack(plan: Plan, *, contact_slack_m: float | None = None) -> PlanSlack:
    """The slack of every step and robot of `plan`. `contact_slack_m` (m) is the tolerance of a
    grasp contact (default: the plan's margin, see the module docstring)."""
    r = float(plan.micads.radius_m)
    tol = float(plan.margin_m if contact_slack_m is None else contact_slack_m)
    centres = np.asarray(plan.micads.centers, dtype=float)
    contacts = np.asarray(plan.micads.contacts, dtype=float)
    steps = plan.steps
    rows = []
    for k, step in enumerate(steps):
        row = []
        for i in range(3):
            target = tuple(map(float, step.robots[i]))
            start = tuple(map(float, steps[k - 1].robots[i])) if k else target
            if k == 0 or step.kind == "approach":
                none = Requirement(NO_CLAIM)
                row.append(RobotSlack(k, i, step.kind, start, target, none, none, None, None))
                continue
            prev = steps[k - 1]
            u_from = tuple(map(float, to_world(prev.object, centres[i])))
            u_to = tuple(map(float, to_world(step.object, centres[i])))
            g_from = tuple(map(float, to_world(prev.object, contacts[i])))
            g_to = tuple(map(float, to_world(step.object, contacts[i])))
            start_contact = prev.kind == "approach" and _near(start, g_from)
            start_req = (
                Requirement(CONTACT, (u_from,), g_from)
                if start_contact
                else Requirement(CAGE, (u_from,))
            )
            if step.kind == "grasp":
                target_req = Requirement(CONTACT, (u_from, u_to), g_to)
            else:
                target_req = Requirement(CAGE, (u_from, u_to))
            row.append(
                RobotSlack(
                    k,
                    i,
                    step.kind,
                    start,
                    target,
                    start_req,
                    target_req,
                    start_req.slack_at(start, r, tol),
                    target_req.slack_at(target, r, tol),
                )
            )
        rows.append(tuple(row))
    return PlanSlack(radius_m=r, contact_slack_m=tol, robots=tuple(rows))


def _near(a, b) -> bool:
    return float(np.hypot(a[0] - b[0], a[1] - b[1])) <= CONTACT_MATCH_M
