"""Stop robots from any terminal: `st` to each, all at once, even while a run holds their links.

How it reaches a robot that a `micad run` is driving: a simulated Scout's listener and
`micad scout-bridge` answer `st` (and reads) on any connection, beside the holder's link, while
motion stays the holder's (drivers/scout/access.py): the robot stops and the reply comes back
on that connection. So `stop_robots` just opens an ordinary link, sends `st` and reads the
reply, whether or not the robot is free. A Scout wired straight to a serial port
(`url: /dev/ttyUSB0`) is locked by the run's process and cannot be reached from another one:
stop that run (Ctrl-C, or `kill PID`: SIGTERM stops every robot) or run `micad scout-bridge` on
the robot's computer instead.

`st` is idempotent, so a garbled, NAKed or lost reply is answered by sending it again (up to
`STOP_ATTEMPTS` times); the link is never left open.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Sequence
from dataclasses import dataclass

from drivers.scout import defaults

#: How many times st is sent to one robot when its reply is garbled, NAKed or missing.
STOP_ATTEMPTS = 3


@dataclass(frozen=True)
class StopResult:
    """One robot's stop: `stopped` when it answered st (`moving`: the state in that reply, a
    robot still braking reads moving), `latency_ms` from opening the link to the reply; else
    `cause` (in words, `runtime.execution.preflight.link_cause`)."""

    name: str
    url: str
    stopped: bool
    latency_ms: float | None = None
    moving: bool | None = None
    cause: str | None = None

    def line(self) -> str:
        who = self.url if self.name == self.url else f"{self.name}  {self.url}"
        if self.stopped:
            braking = ", braking" if self.moving else ", at rest"
            return f"{who}  stopped (st answered in {self.latency_ms:.0f} ms{braking})"
        return f"{who}  NOT STOPPED: {self.cause}"


async def stop_robot(
    name: str,
    url: str,
    *,
    baud: int = defaults.BAUD,
    reply_timeout_s: float = 1.0,
    connect_timeout_s: float = 3.0,
) -> StopResult:
    """Open a link to one robot, send st until it answers (at most STOP_ATTEMPTS), close."""
    from drivers.scout.client import (
        CommandRejected,
        ProtocolError,
        ReplyTimeout,
        ScoutClient,
        ScoutError,
    )
    from runtime.execution.preflight import link_cause

    client = ScoutClient(
        url,
        baud=baud,
        reply_timeout_s=reply_timeout_s,
        connect_timeout_s=connect_timeout_s,
        name=name,
    )
    t0 = time.perf_counter()
    opened = False
    last: BaseException | None = None
    try:
        await client.connect()
        opened = True
        for _ in range(STOP_ATTEMPTS):
            try:
                state = await client.stop()
            except (ProtocolError, CommandRejected, ReplyTimeout) as exc:
                last = exc
                continue
            ms = (time.perf_counter() - t0) * 1000.0
            return StopResult(name, url, True, round(ms, 1), state.moving)
    except ScoutError as exc:
        last = exc
    finally:
        await client.close()
    return StopResult(name, url, False, cause=link_cause(last, url, opened=opened))


async def stop_robots(
    targets: Sequence[tuple[str, str, int]],
    *,
    reply_timeout_s: float = 1.0,
    connect_timeout_s: float = 3.0,
) -> list[StopResult]:
    """`stop_robot` for every (name, url, baud) at the same time; results in the same order."""
    return list(
        await asyncio.gather(
            *(
                stop_robot(
                    name,
                    url,
                    baud=baud,
                    reply_timeout_s=reply_timeout_s,
                    connect_timeout_s=connect_timeout_s,
                )
                for name, url, baud in targets
            )
        )
    )
