"""The object's error at the end of a simulated run, only when it means something.

A completed run is judged against the scene's goal: `object_final_error_m` / `_rad`. A run that
stopped early (paused, failed, canceled) never meant to reach the goal, so its distance to the
goal says nothing; it is judged against the plan's object pose at the last step it completed,
and labelled so (`object_error_m` / `_rad`, `against: "step K"`). A run that completed no step
has no error to report at all (None), rather than a "0.0000" that looks like a perfect result.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


def object_error(
    state: str, object_pose: Sequence[float], plan, steps_done: int
) -> dict[str, float | str] | None:
    """The error entry of a run's summary (`summary["sim"]`), or None; see the module docstring.
    `object_pose`: the true (x_m, y_m, theta_rad) at rest; `plan`: a `plans.plan.Plan`."""
    if state == "completed":
        return {"against": "goal", **object_final_error(object_pose, plan.scene.goal)}
    if steps_done <= 0:
        return None
    k = steps_done - 1
    dx, dy, dt = _difference(object_pose, plan.steps[k].object)
    return {
        "against": f"step {k}",
        "object_error_m": round(math.hypot(dx, dy), 6),
        "object_error_rad": round(abs(dt), 6),
    }


def object_final_error(object_pose: Sequence[float], goal: Sequence[float]) -> dict[str, float]:
    """Distance (m) and absolute angle (rad, wrapped) from the object's true pose to `goal`."""
    dx, dy, dt = _difference(object_pose, goal)
    return {
        "object_final_error_m": round(math.hypot(dx, dy), 6),
        "object_final_error_rad": round(abs(dt), 6),
    }


def format_object_error(entry: dict | None) -> str | None:
    """The summary's `simulation:` line for `entry` (from `object_error`), or None."""
    if entry is None:
        return None
    if entry["against"] == "goal":
        m, rad = entry["object_final_error_m"], entry["object_final_error_rad"]
        return f"object final error {m:.4f} m, {rad:.4f} rad ({math.degrees(rad):.2f} deg) from the goal"
    m, rad = entry["object_error_m"], entry["object_error_rad"]
    return (
        f"object error {m:.4f} m, {rad:.4f} rad ({math.degrees(rad):.2f} deg) from the plan's "
        f"pose at {entry['against']} (the last completed; the run did not finish)"
    )


def _difference(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float]:
    return a[0] - b[0], a[1] - b[1], math.remainder(a[2] - b[2], 2 * math.pi)
