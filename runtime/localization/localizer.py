"""The localizer seam: where the executive gets an independent position fix for a robot.

The executive only ever calls ``await localizer.fix(robot_id, since_s)``. The method is a
coroutine because a real localizer waits for camera frames taken after `since_s` (the moment the
robot stopped); the executive bounds that wait with `gating.fix_timeout_s`. A localizer that has
nothing (no camera sees the robot, no frame new enough) returns None; it raises only for faults
the operator must fix (a missing calibration, a camera that cannot be opened).

A localizer may also say why it had no fix: `localizer.why_no_fix(robot_id) -> str | None`
(optional; the gate puts it in the fix attempt's reason, so a pause names e.g. a moved camera).

Times (`since_s`, `Fix.time_s`) are seconds on the executive's clock (`time.monotonic()` unless
the executive injects another clock); a localizer converts its frame timestamps to that clock.

This issue ships `NullLocalizer` (open loop); the IR-LED localizer of the next stage plugs in here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable


@dataclass(frozen=True)
class Fix:
    """A localizer's estimate of one robot's pose (world frame) and a bound on its error.

    `bound_m` bounds the position error of (x_m, y_m), `heading_bound_rad` that of heading_rad
    (None: the localizer does not vouch for the heading, and the executive keeps its own);
    `leds_used` and `cameras_used` say what the estimate was made from.
    """

    robot_id: str
    x_m: float
    y_m: float
    heading_rad: float
    bound_m: float
    time_s: float
    leds_used: int = 0
    cameras_used: tuple[str, ...] = ()
    heading_bound_rad: float | None = None  # bounds the heading error; None: heading not trusted

    def is_valid(self) -> bool:
        """Finite numbers and a non-negative bound (a localizer bug otherwise)."""
        values = (self.x_m, self.y_m, self.heading_rad, self.bound_m, self.time_s)
        hb = self.heading_bound_rad
        heading_ok = hb is None or (math.isfinite(hb) and hb >= 0)
        return all(math.isfinite(v) for v in values) and self.bound_m >= 0 and heading_ok


@runtime_checkable
class Localizer(Protocol):
    async def fix(self, robot_id: str, since_s: float) -> Fix | None:
        """A fix of `robot_id` from measurements taken at or after `since_s`, or None."""
        ...


class NullLocalizer:
    """No localizer (open loop): never has a fix."""

    async def fix(self, robot_id: str, since_s: float) -> Fix | None:
        return None
