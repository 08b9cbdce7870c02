"""Admission control for a listener that serves one controller at a time.

Used by the simulated Scouts' TCP listeners and by `scout-bridge`. A connection that arrives
while another controller is connected waits up to `grace_s` for that one to go away (a
controller reconnecting after a link loss often connects before its old connection's EOF has
been processed); if it does, the newcomer is admitted, otherwise it is closed and logged.
Bytes the newcomer sends while waiting are kept and delivered once it is admitted.

Race-free admission: a waiting connection can lose its socket (a reset) in the same loop
iteration in which the controller before it leaves. Python 3.11's `asyncio.wait_for` then
returns the finished wait and swallows the waiter's cancellation, so a connection that is
already gone used to be admitted and never released: the listener refused everybody after it.
So the wait uses `asyncio.timeout` (which never swallows an outer cancel), and the decision to
admit is taken in one synchronous step (no await between the check and the claim) that looks
at the connection's own `gone` flag, set by `connection_lost`, and at the owner's `active`.

Stop from any terminal: with `on_stop` given, `st` frames at the very head of a waiting
connection's stream are not kept for later but handed to `on_stop(transport)` at once, which
stops the robot and writes st's reply to that transport (the stop-only connection of
`micad fleet stop` / `micad scout stop` while a run holds the robot). The first byte that does
not belong to an `st` frame ends this: it and everything after it wait for admission as before,
so a waiting controller's commands are never reordered.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from drivers.scout.protocol import ST, frame_bytes

log = logging.getLogger("micad.scout")

RECONNECT_GRACE_S = 0.5
#: The whole st frame (st has no payload, so its bytes never vary).
ST_FRAME = frame_bytes(ST)


class OneController:
    """`factory` goes to `loop.create_server`; `make_protocol()` builds the protocol that serves
    an admitted controller. `idle` is set while nobody is connected; `refused` counts refusals;
    `admitted` counts admissions. `on_stop(transport)`, when given, serves `st` frames that
    head a waiting connection's stream (see the module docstring); `stops` counts them."""

    def __init__(
        self,
        make_protocol: Callable[[], asyncio.Protocol],
        name: str,
        grace_s: float = RECONNECT_GRACE_S,
        on_stop: Callable[[asyncio.Transport], None] | None = None,
    ):
        self.make_protocol = make_protocol
        self.on_stop = on_stop
        self.stops = 0
        self.name = name
        self.grace_s = grace_s
        self.active: _Admission | None = None
        self.idle = asyncio.Event()
        self.idle.set()
        self.refused = 0
        self.admitted = 0

    def factory(self) -> asyncio.Protocol:
        return _Admission(self)


class _Admission(asyncio.Protocol):
    def __init__(self, owner: OneController):
        self.owner = owner
        self.transport: asyncio.Transport | None = None
        self.inner: asyncio.Protocol | None = None
        self.gone = False  # connection_lost has run: never admit this one
        self._buffer: list[bytes] = []
        self._head = b""  # bytes that may still be the start of an st frame (stop-only)
        self._stop_only = owner.on_stop is not None
        self._eof = False
        self._waiter: asyncio.Task | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport
        if not self._try_admit():
            self._waiter = asyncio.get_running_loop().create_task(self._wait_turn())

    def _try_admit(self) -> bool:
        """Claim the listener if it is free and this connection still exists (synchronous: no
        other callback can run between the check and the claim)."""
        if self.gone or self.owner.active is not None:
            return False
        self.owner.active = self
        self.owner.idle.clear()
        self.owner.admitted += 1
        self.inner = self.owner.make_protocol()
        self.inner.connection_made(self.transport)
        if self._head:  # part of an st frame kept while waiting: it belongs to the stream
            self._buffer.insert(0, self._head)
            self._head = b""
        self._stop_only = False
        return True

    async def _wait_turn(self) -> None:
        try:
            async with asyncio.timeout(self.owner.grace_s):
                while not self._try_admit():
                    if self.gone:
                        return
                    await self.owner.idle.wait()
        except TimeoutError:
            if not self.gone:
                self.owner.refused += 1
                log.warning(
                    "%s: refused a second controller from %s (one is connected)",
                    self.owner.name,
                    self.transport.get_extra_info("peername"),
                )
                self.transport.close()
            return
        for data in self._buffer:
            self.inner.data_received(data)
        self._buffer.clear()
        if self._eof and not self.inner.eof_received():
            self.transport.close()

    def data_received(self, data: bytes) -> None:
        if self.inner is not None:
            self.inner.data_received(data)
        elif self._stop_only:
            self._serve_stops(data)
        else:
            self._buffer.append(data)

    def _serve_stops(self, data: bytes) -> None:
        """Answer the st frames that head the stream now; keep the rest for admission."""
        head = self._head + data
        while head.startswith(ST_FRAME):
            head = head[len(ST_FRAME) :]
            self.owner.stops += 1
            log.warning(
                "%s: stop from a second connection (%s) while waiting",
                self.owner.name,
                self.transport.get_extra_info("peername"),
            )
            self.owner.on_stop(self.transport)
        if ST_FRAME.startswith(head):  # nothing left, or part of an st frame: wait for more
            self._head = head
            return
        self._stop_only, self._head = False, b""
        self._buffer.append(head)

    def eof_received(self):
        if self.inner is not None:
            return self.inner.eof_received()
        self._eof = True
        return True  # keep the transport until we decide

    def connection_lost(self, exc) -> None:
        self.gone = True
        if self._waiter is not None and not self._waiter.done():
            self._waiter.cancel()
        if self.inner is not None:
            self.inner.connection_lost(exc)
        if self.owner.active is self:
            self.owner.active = None
            self.owner.idle.set()
