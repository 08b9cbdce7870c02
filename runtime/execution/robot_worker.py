"""One robot's task during a run: it executes the targets the supervisor gives it and heartbeats
in between, so a robot that stops answering is noticed at any time, not only while it moves."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from runtime.execution.fleet_link import RobotLink
from runtime.execution.robot_fault import FaultKind, Halted, RobotFault


class RobotWorker:
    """One robot's task: executes targets given by the supervisor, heartbeats in between.

    Stopping does not rely on task cancellation alone (Python 3.11's `wait_for` can swallow a
    cancellation that coincides with its result): `cancel()` also halts the link, which refuses
    every motion command from then on, and the loop checks the flag at each turn.
    """

    def __init__(self, link: RobotLink, on_fault: Callable[[RobotFault], None]):
        self.link = link
        self._on_fault = on_fault
        self._stopped = False
        self._jobs: asyncio.Queue[tuple[tuple[float, float], bool, bool, asyncio.Future]] = (
            asyncio.Queue()
        )
        self.task = asyncio.get_running_loop().create_task(self._run(), name=f"robot-{link.id}")

    def submit(
        self, target: tuple[float, float], contact_ok: bool = False, *, turn_only: bool = False
    ) -> asyncio.Future:
        """Drive to `target` (or only turn in place toward it); the future's result is None or
        why the robot stopped short."""
        fut = asyncio.get_running_loop().create_future()
        if self._stopped:
            fut.cancel()
        else:
            self._jobs.put_nowait((target, contact_ok, turn_only, fut))
        return fut

    async def _run(self) -> None:
        link = self.link
        while not self._stopped:
            fut: asyncio.Future | None = None
            try:
                try:
                    target, contact_ok, turn_only, fut = await asyncio.wait_for(
                        self._jobs.get(), link.heartbeat_s
                    )
                except TimeoutError:
                    if not self._stopped:
                        await link.poll()
                    continue
                if self._stopped:
                    fut.cancel()
                    return
                if turn_only:
                    short = await link.turn_toward(target)
                else:
                    short = await link.move_to(target, contact_ok=contact_ok)
                if not fut.done():
                    fut.set_result(short)
            except Halted:
                if fut is not None and not fut.done():
                    fut.cancel()
                return
            except asyncio.CancelledError:
                if fut is not None and not fut.done():
                    fut.cancel()
                raise
            except RobotFault as fault:
                if fut is not None and not fut.done():
                    fut.set_exception(fault)
                self._on_fault(fault)
                return
            except Exception as exc:  # noqa: BLE001 - a bug here must still stop the run, not hang it
                fault = RobotFault(link.id, FaultKind.INTERNAL, f"{type(exc).__name__}: {exc}")
                if fut is not None and not fut.done():
                    fut.set_exception(fault)
                self._on_fault(fault)
                return

    def cancel(self) -> None:
        self._stopped = True
        self.link.halt()
        self.task.cancel()
        while not self._jobs.empty():
            *_, fut = self._jobs.get_nowait()
            fut.cancel()


async def all_at_once(coros) -> list:
    """Run the three robots' calls at once; when one fails, wait for the others (each has its own
    deadline) before raising the first failure, so nothing is left half-done in the background."""
    results = await asyncio.gather(*coros, return_exceptions=True)
    for r in results:
        if isinstance(r, BaseException):
            raise r
    return results


async def unless_fault(aw, fault_event: asyncio.Event, fault: Callable[[], RobotFault | None]):
    """Await `aw` unless `fault_event` is set first (a worker reported a fault): then raise the
    fault (`fault()`), after cancelling `aw`."""
    task = asyncio.ensure_future(aw)
    fault_wait = asyncio.get_running_loop().create_task(fault_event.wait())
    try:
        await asyncio.wait({task, fault_wait}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        fault_wait.cancel()
        if not task.done():
            task.cancel()
        task.add_done_callback(_retrieve)  # its outcome is handled here, or not wanted
    if task.done() and not task.cancelled() and task.exception() is None:
        return task.result()
    if task.done() and not task.cancelled() and isinstance(task.exception(), RobotFault):
        raise task.exception()  # type: ignore[misc]
    if (reported := fault()) is not None:
        raise reported
    return task.result()  # cancelled or another error: re-raise it


def _retrieve(fut: asyncio.Future) -> None:
    if not fut.cancelled():
        fut.exception()
