"""Uncertainty discs: what the executive believes about each robot and how sure it is.

A robot's belief is its pose as the executive knows it (from the Scout's odometry, or from an
accepted localizer fix) plus a disc around the believed position that bounds the true position.
After every motion the disc grows by the odometry error model; an accepted fix moves the centre
to the fix and shrinks the radius to the fix's own bound (see `runtime/gating.py` for when).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # only for annotations: the localizer seam does not depend on discs
    from runtime.localizer import Fix


@dataclass(frozen=True)
class OdometryErrorModel:
    """A bound on the position error one step of odometry adds, linear in what the robot did.

    The executive calls `growth_m` once per step with the step's whole motion (the in-place turn
    and the straight drive), so `growth_per_step_m` is added once per step:

        growth_m = growth_per_m * |distance_m| + growth_per_rad * |angle_rad| + growth_per_step_m

    - `growth_per_m` (m of error per m driven): wheel radius mismatch and slip along the drive.
    - `growth_per_rad` (m of error per rad turned): a turn's heading error shows up as a lateral
      offset on the following drive; the linear term bounds it for the step lengths of a plan.
    - `growth_per_step_m` (m): settling, backlash and the stop of each motion.
    - `initial_m` (m): how well the robots were placed at the plan's first step (the starting
      radius of every disc).
    """

    growth_per_m: float = 0.015
    growth_per_rad: float = 0.005
    growth_per_step_m: float = 0.0
    initial_m: float = 0.0

    def growth_m(self, distance_m: float, angle_rad: float) -> float:
        return (
            self.growth_per_m * abs(distance_m)
            + self.growth_per_rad * abs(angle_rad)
            + self.growth_per_step_m
        )


@dataclass(frozen=True)
class Belief:
    """One robot's believed pose (world frame) and its uncertainty disc.

    The disc is centred on (x_m, y_m) with radius `radius_m`: the true position is within
    `radius_m` of the believed one as long as the error model holds. `heading_rad` is what the
    motions are computed from; the disc bounds position only.
    """

    robot_id: str
    x_m: float
    y_m: float
    heading_rad: float
    radius_m: float

    def distance_to(self, x_m: float, y_m: float) -> float:
        """Distance (m) from the disc centre to (x_m, y_m)."""
        return math.hypot(x_m - self.x_m, y_m - self.y_m)

    def contains(self, x_m: float, y_m: float) -> bool:
        """True when (x_m, y_m) lies inside the disc or on its boundary."""
        return self.distance_to(x_m, y_m) <= self.radius_m

    def moved(
        self,
        x_m: float,
        y_m: float,
        heading_rad: float,
        *,
        distance_m: float,
        angle_rad: float,
        model: OdometryErrorModel,
    ) -> Belief:
        """The belief after one step: the pose odometry now reports, the disc grown by the model
        for `distance_m` driven and `angle_rad` turned."""
        return replace(
            self,
            x_m=float(x_m),
            y_m=float(y_m),
            heading_rad=float(heading_rad),
            radius_m=self.radius_m + model.growth_m(distance_m, angle_rad),
        )

    def fixed(self, fix: Fix) -> Belief:
        """The belief after accepting `fix`: centre and heading from the fix, radius = its bound."""
        return replace(
            self, x_m=fix.x_m, y_m=fix.y_m, heading_rad=fix.heading_rad, radius_m=fix.bound_m
        )


def initial_belief(
    robot_id: str, x_m: float, y_m: float, heading_rad: float, model: OdometryErrorModel
) -> Belief:
    """The belief at the start of a run: the robot stands where the plan's first step says, up to
    the placement error `model.initial_m`."""
    return Belief(robot_id, float(x_m), float(y_m), float(heading_rad), model.initial_m)
