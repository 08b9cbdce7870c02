"""Why a run paused, in one line naming the real cause and what to do next.

The state reasons `micad run` prints and the recording keeps: a step the gate could not certify
(each robot's reason, its rejected fixes once each, then what to do: with no localizer, add one;
with one running, the fixes could not bring the disc within the slack), and a robot stopped from
outside. The summary prints the resume command after them (runtime/run_output.py).
"""

from __future__ import annotations

from collections.abc import Sequence


def uncertified_reason(paused: Sequence[str], k: int, run_dir, open_loop: bool) -> str:
    """Step `k` was not driven: the gate's reasons `paused` (one per robot), then the way on."""
    what_next = (
        "no localizer runs (open loop): give the run a rig (--rig RIG.yaml or the fleet's `rig:`)"
        if open_loop
        else "the localizer's fixes could not bring the disc within the slack (see the fixes "
        "above: a camera's view, a reflection, the robot's LEDs)"
    )
    return (
        "; ".join(paused)
        + f"; all robots stopped, step {k} not driven; {what_next}; then: micad run --resume "
        f"{run_dir} (or add --no-guarantee to go on without the guarantee)"
    )


def outside_stop_reason(robot_id: str, what: str, k: int | None) -> str:
    """`robot_id` was stopped by someone else during step `k` (`what`: what was seen)."""
    return (
        f"{robot_id} was stopped from outside at step {k}: {what}; all robots stopped, step "
        f"{k} not completed (where each stopped is journaled: the resume starts it from there)"
    )
