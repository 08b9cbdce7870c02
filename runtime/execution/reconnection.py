"""Getting lost robots back during a run's reconnection pause.

While the run waits (`ExecutiveOptions.wait_reconnect_s`), the robots still connected are kept
polled every heartbeat, so their links stay alive and their watchdogs do not fire during the
pause; one that stops answering meanwhile is reconnected too. A reconnection counts once the
robot has acknowledged st on the new link; a link lost again before that is another attempt,
within the wait. A robot whose odometry moved farther than it can have driven before its
watchdog stopped it was probably power-cycled: its odometry no longer means anything.
"""

from __future__ import annotations

import asyncio
import math

from drivers.scout.client import ScoutState
from runtime.config import Timeouts
from runtime.events import EventStream
from runtime.execution.fleet_link import RobotLink
from runtime.execution.robot_fault import RobotFault

#: Pause between reconnection attempts (s).
RECONNECT_RETRY_S = 0.2


class ReconnectFailed(Exception):
    """A lost robot did not come back in time, or came back with odometry that jumped
    (`jumped`); the run fails with this text."""

    def __init__(self, text: str, *, jumped: bool = False):
        super().__init__(text)
        self.jumped = jumped


async def reconnect_lost(
    lost: list[RobotLink],
    healthy: list[RobotLink],
    fault: RobotFault,
    *,
    wait_s: float,
    timeouts: Timeouts,
    events: EventStream,
) -> list[RobotLink]:
    """Reconnect every robot of `lost` (and any of `healthy` lost meanwhile) within `wait_s`,
    polling `healthy` every heartbeat until then. Returns the links that came back, in order."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + wait_s
    lost = list(lost)
    keep_alive = loop.create_task(
        _keep_alive(list(healthy), lost, timeouts.heartbeat_s, events), name="keep-alive"
    )
    back: list[RobotLink] = []
    try:
        while lost:
            link = lost[0]
            await _reconnect_one(link, fault, deadline, wait_s, timeouts, events)
            lost.remove(link)
            back.append(link)
    finally:
        keep_alive.cancel()
        (ended,) = await asyncio.gather(keep_alive, return_exceptions=True)
        if isinstance(ended, Exception):
            events.message(
                f"keeping the other robots polled failed: {type(ended).__name__}: {ended}",
                level="ERROR",
                kind="keep-alive-failed",
            )
    return back


async def _reconnect_one(
    link: RobotLink,
    fault: RobotFault,
    deadline: float,
    wait_s: float,
    timeouts: Timeouts,
    events: EventStream,
) -> None:
    loop = asyncio.get_running_loop()
    while True:
        remaining = deadline - loop.time()
        if remaining <= 0:
            raise ReconnectFailed(
                f"{link.id} did not come back within {wait_s:g} s ({fault}); all robots stopped"
            )
        try:
            state = await link.reconnect(remaining)
            _check_jump(link, state, timeouts)
            link.took(state)  # what it drove until its watchdog stopped it counts
            await link.stop()
            return
        except RobotFault as exc:
            events.message(
                f"{link.id}: reconnection failed: {exc}",
                level="WARN",
                kind="reconnect-failed",
                robot_id=link.id,
            )
            await asyncio.sleep(min(RECONNECT_RETRY_S, max(0.0, deadline - loop.time())))


async def _keep_alive(
    links: list[RobotLink], lost: list[RobotLink], heartbeat_s: float, events: EventStream
) -> None:
    """Poll `links` every heartbeat until cancelled; a robot whose link breaks meanwhile moves to
    `lost` and is reconnected as well."""
    while links:
        await asyncio.sleep(heartbeat_s)
        results = await asyncio.gather(*(link.poll() for link in links), return_exceptions=True)
        for link, res in zip(list(links), results):
            if isinstance(res, RobotFault):
                events.message(
                    f"{link.id}: lost while waiting for the reconnection ({res}); "
                    "reconnecting it too",
                    level="WARN",
                    kind="reconnect-lost",
                    robot_id=link.id,
                )
                links.remove(link)
                lost.append(link)
            elif isinstance(res, BaseException):
                raise res


def _check_jump(link: RobotLink, state: ScoutState, timeouts: Timeouts) -> None:
    if link.pose is None:
        return
    reach = (
        link.robot.limits.speed_mps
        * (timeouts.watchdog_s + timeouts.reply_s + timeouts.heartbeat_s)
        + 0.05
    )
    jump = math.hypot(state.x_m - link.pose[0], state.y_m - link.pose[1])
    if jump > reach:
        raise ReconnectFailed(
            f"{link.id}: odometry jumped {jump:.3f} m across the reconnection (more than the "
            f"{reach:.2f} m it can have driven): power-cycled?",
            jumped=True,
        )
