"""A step cut short: where the robots really stand once stopped, and the beliefs that keeps true.

When a run stops during a step (Ctrl-C, SIGTERM, a fault, an outside stop), every robot has
been sent st; `read_after_stop` then reads each connected robot's odometry until it reports it
stands still (bounded by `SETTLE_S`), and `beliefs_moved` moves each belief to that pose with its
disc grown by the path the robot reported since the step began: the same growth a completed
step gets, so the journal can say where a resume starts that step from.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Sequence

from runtime.execution.fleet_link import RobotLink
from runtime.execution.robot_fault import RobotFault
from runtime.execution.uncertainty import Belief

#: Wall seconds a stopped robot may take to report that it stands still (it decelerates).
SETTLE_S = 2.0


def beliefs_moved(beliefs: Sequence[Belief], links: Sequence[RobotLink]) -> list[Belief]:
    """Every belief moved to its robot's reported pose, its disc grown by the path the robot
    reported since `begin_step` (a robot never heard from keeps its belief)."""
    return [
        b
        if link.pose is None
        else b.moved(
            *link.pose,
            distance_m=link.moved_m,
            angle_rad=link.turned_rad,
            model=link.robot.odometry,
        )
        for b, link in zip(beliefs, links)
    ]


async def read_after_stop(links: Sequence[RobotLink], settle_s: float = SETTLE_S) -> None:
    """Poll every connected robot until it reports it stands still (or `settle_s` passed): its
    `pose` and path counters are then where it stopped. A robot that does not answer keeps what
    it last reported."""
    await asyncio.gather(*(_settle(link, settle_s) for link in links if link.connected))


async def _settle(link: RobotLink, settle_s: float) -> None:
    deadline = time.monotonic() + settle_s
    try:
        while True:
            state = await link.poll()
            if not state.moving or time.monotonic() > deadline:
                return
            await asyncio.sleep(link.heartbeat_s)  # the robot decelerates: the next state
    except RobotFault:
        return
