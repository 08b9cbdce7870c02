"""Robots are called by their fleet ids in everything a person reads.

Plan robot i (the robot of MICaD i, `Step.robots[i]`) is the fleet's robot i, as `micad run`
drives them; with no fleet given, the built-in fleet's ids (scout-1, scout-2, scout-3). The
planner knows no fleet and says "robot 0"; `name_robots` rewrites that for the reader.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence

_PLANNER_ROBOT = re.compile(r"\brobot (\d+)\b")


def fleet_robot_ids(fleet_path: str | os.PathLike | None = None) -> tuple[str, ...]:
    """The ids of the fleet file at `fleet_path` (FleetError, exit 2, when it is bad), or of the
    built-in fleet when None."""
    from runtime.config import default_fleet, load_fleet

    fleet = load_fleet(fleet_path) if fleet_path is not None else default_fleet()
    return fleet.ids


def name_robots(text: str, ids: Sequence[str]) -> str:
    """`text` with the planner's "robot 0", "robot 1", ... replaced by ids[0], ids[1], ...
    (an index past the fleet stays as it was)."""

    def one(m: re.Match) -> str:
        i = int(m.group(1))
        return ids[i] if i < len(ids) else m.group(0)

    return _PLANNER_ROBOT.sub(one, text)
