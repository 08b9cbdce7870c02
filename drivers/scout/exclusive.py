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
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

log = logging.getLogger("micad.scout")

RECONNECT_GRACE_S = 0.5


class OneController:
    """`factory` goes to `loop.create_server`; `make_protocol()` builds the protocol that serves
    an admitted controller. `idle` is set while nobody is connected; `refused` counts refusals;
    `admitted` counts admissions."""

    def __init__(
        self,
        make_protocol: Callable[[], asyncio.Protocol],
        name: str,
        grace_s: float = RECONNECT_GRACE_S,
    ):
        self.make_protocol = make_protocol
        self.name = name
        self.grace_s = grace_s
        self.active: _Admission | None = None
        self.idle = asyncio.Event()
        self.idle.set()
        self.refused = 0
        self.admitted = 0

    def factory(self) -> asyncio.Protocol:
        return _Admission(self)

    def close_active(self) -> None:
        if self.active is not None and self.active.transport is not None:
            self.active.transport.close()


class _Admission(asyncio.Protocol):
    def __init__(self, owner: OneController):
        self.owner = owner
        self.transport: asyncio.Transport | None = None
        self.inner: asyncio.Protocol | None = None
        self.gone = False  # connection_lost has run: never admit this one
        self._buffer: list[bytes] = []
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
        else:
            self._buffer.append(data)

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
