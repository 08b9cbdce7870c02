"""Uncertainty discs: what the executive believes about each robot and how sure it is.

A robot's belief is its pose as the executive knows it (from the Scout's odometry, or from an
accepted localizer fix) plus a disc around the believed position that bounds the true position.
After every motion the disc grows by the odometry error model; an accepted fix moves the centre
to the fix and shrinks the radius to the fix's own bound (see `runtime/execution/gating.py` for when).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # only for annotations: the localizer seam does not depend on discs
    from runtime.localization.localizer import Fix


@dataclass(frozen=True)
class OdometryErrorModel:
    """A bound on the error one step of odometry adds, with the heading error carried along.

    A Scout's dead reckoning errs in two ways that grow differently: along its path (wheel radius,
    slip: linear in the distance) and sideways, because the heading it drives on is off by the
    heading error accumulated since the last fix (track width error on turns, wheel mismatch on
    drives). The sideways part is the heading bound times the distance, so a long drive after a
    large turn grows the disc far more than either alone; a fix that measures heading resets it.

    For one step (in-place turn by `angle_rad`, then a straight drive of `distance_m`) from a
    heading bound h:

        h_turn   = h + heading_per_rad * |angle|                       (rad)
        growth_m = growth_per_m * |d| + growth_per_rad * |angle| + growth_per_step_m
                   + |d| * (h_turn + heading_per_m * |d| / 2)          (the sideways drift)
        h_after  = h_turn + heading_per_m * |d|

    - `growth_per_m` (m per m driven): wheel radius mismatch and slip along the drive.
    - `growth_per_rad` (m per rad turned): how far the centre moves in an in-place turn.
    - `growth_per_step_m` (m): settling, backlash and the stop of each motion.
    - `heading_per_rad` (rad per rad turned): the track width error (0.5 % one sigma on a
      calibrated Scout; 0.02 is four sigma).
    - `heading_per_m` (rad per m driven): wheel radius mismatch and slip between the wheels.
    - `initial_m`, `initial_heading_rad`: how well the robots were placed at the first step.

    Defaults bound the simulated calibrated Scout (drivers/sim/odometry.py) at about four sigma.
    """

    growth_per_m: float = 0.006
    growth_per_rad: float = 0.0005
    growth_per_step_m: float = 0.0
    initial_m: float = 0.0
    heading_per_rad: float = 0.02
    heading_per_m: float = 0.025
    initial_heading_rad: float = 0.0

    def step_growth(
        self, heading_bound_rad: float, distance_m: float, angle_rad: float
    ) -> tuple[float, float]:
        """(growth_m, heading bound after, rad) of one step from heading bound `heading_bound_rad`."""
        d, a = abs(distance_m), abs(angle_rad)
        h_turn = heading_bound_rad + self.heading_per_rad * a
        growth = (
            self.growth_per_m * d
            + self.growth_per_rad * a
            + self.growth_per_step_m
            + d * (h_turn + 0.5 * self.heading_per_m * d)
        )
        return growth, h_turn + self.heading_per_m * d

    def growth_m(
        self, distance_m: float, angle_rad: float, heading_bound_rad: float = 0.0
    ) -> float:
        """The disc growth (m) of one step; see `step_growth`."""
        return self.step_growth(heading_bound_rad, distance_m, angle_rad)[0]


@dataclass(frozen=True)
class Belief:
    """One robot's believed pose (world frame) and its uncertainty disc.

    The disc is centred on (x_m, y_m) with radius `radius_m`: the true position is within
    `radius_m` of the believed one as long as the error model holds. `heading_rad` is what the
    motions are computed from, within `heading_bound_rad` of the true heading.
    """

    robot_id: str
    x_m: float
    y_m: float
    heading_rad: float
    radius_m: float
    heading_bound_rad: float = 0.0  # bound on the heading error (rad): drives turn it sideways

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
        """The belief after one step: the pose odometry now reports, the disc (and the heading
        bound) grown by the model for `distance_m` driven and `angle_rad` turned."""
        growth, heading_bound = model.step_growth(self.heading_bound_rad, distance_m, angle_rad)
        return replace(
            self,
            x_m=float(x_m),
            y_m=float(y_m),
            heading_rad=float(heading_rad),
            radius_m=self.radius_m + growth,
            heading_bound_rad=heading_bound,
        )

    def fixed(self, fix: Fix, *, rounding_m: float = 0.0, rounding_rad: float = 0.0) -> Belief:
        """The belief after accepting `fix`: centre from the fix, radius = its bound. The heading
        comes from the fix too when the fix bounds it (`heading_bound_rad`); otherwise the
        believed heading and its bound stay. `rounding_m` / `rounding_rad`: what writing the
        pose into the robot's odometry loses (the Scout takes 1/10 inch and 1/10 degree)."""
        if fix.heading_bound_rad is None:
            heading, heading_bound = self.heading_rad, self.heading_bound_rad
        else:
            heading, heading_bound = fix.heading_rad, fix.heading_bound_rad
        return replace(
            self,
            x_m=fix.x_m,
            y_m=fix.y_m,
            heading_rad=heading,
            radius_m=fix.bound_m + rounding_m,
            heading_bound_rad=heading_bound + rounding_rad,
        )


def initial_belief(
    robot_id: str, x_m: float, y_m: float, heading_rad: float, model: OdometryErrorModel
) -> Belief:
    """The belief at the start of a run: the robot stands where the plan's first step says, up to
    the placement errors `model.initial_m` and `model.initial_heading_rad`."""
    return Belief(
        robot_id,
        float(x_m),
        float(y_m),
        float(heading_rad),
        model.initial_m,
        model.initial_heading_rad,
    )
