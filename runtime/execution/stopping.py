"""Stopping every robot at once: st to each connected robot, then again to those whose worker
was still running when the first st went out.

The workers are not waited for before the first st: a request a worker has in flight holds its
link for one reply at most, so st queues behind it. Once they have ended, st goes again to the
robots whose worker was still running: a motion command it had under way may have followed the
first st. A robot that cannot be reached is stopped by its own watchdog; that is said.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from runtime.config import Timeouts
from runtime.events import EventStream
from runtime.execution.fleet_link import RobotLink
from runtime.execution.robot_worker import RobotWorker


async def stop_every_robot(
    links: list[RobotLink],
    workers: list[RobotWorker],
    *,
    timeouts: Timeouts,
    events: EventStream,
    on_first_acked: Callable[[], tuple[float | None, float | None]],
) -> None:
    """st to every connected link of `links` (the workers already cancelled and the links
    halted). `on_first_acked` is called once the first round is answered and returns the stop's
    latencies for the record: (since the signal, since the fault was reported), s or None."""
    running = [w for w in workers if not w.task.done()]
    connected = [link for link in links if link.connected]
    outcome: dict[str, tuple[RobotLink, object]] = {}
    results = await asyncio.gather(*(link.stop() for link in connected), return_exceptions=True)
    outcome.update((link.id, (link, res)) for link, res in zip(connected, results))
    latency_s, after_fault_s = on_first_acked()
    if running:  # make sure st came last on their links
        grace = 2 * timeouts.reply_s + 0.5
        await asyncio.wait([w.task for w in running], timeout=grace)
        again = [w.link for w in running if w.link.connected]
        results = await asyncio.gather(*(link.stop() for link in again), return_exceptions=True)
        outcome.update((link.id, (link, res)) for link, res in zip(again, results))
    for link, res in outcome.values():
        if isinstance(res, BaseException):
            events.message(
                f"{link.id}: could not send st ({res}); its watchdog "
                f"({timeouts.watchdog_s} s) stops it",
                level="ERROR",
                kind="stop-failed",
                robot_id=link.id,
            )
    for link in links:
        if not link.connected:
            events.message(
                f"{link.id}: not connected; its watchdog ({timeouts.watchdog_s} s) stops it",
                level="WARN",
                kind="stop-failed",
                robot_id=link.id,
            )
    if outcome:
        events.message(
            f"st sent to {', '.join(link.id for link, _ in outcome.values())}",
            kind="stopped",
            latency_s=latency_s,
            after_fault_s=after_fault_s,
        )
