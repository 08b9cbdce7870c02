"""Admission control for a listener that serves one controller at a time.

Used by the simulated Scouts' TCP listeners and by `scout-bridge`. A connection that arrives
while another controller is connected waits up to `grace_s` for that one to go away (a
controller reconnecting after a link loss often connects before its old connection's EOF has
been processed); if it does, the newcomer is admitted, otherwise it is closed and logged.
Bytes the newcomer sends while waiting are kept and delivered once it is admitted.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

log = logging.getLogger("micad.scout")

RECONNECT_GRACE_S = 0.5


class OneController:
    """`factory` goes to `loop.create_server`; `make_protocol()` builds the protocol that serves
    an admitted controller. `idle` is set while nobody is connected; `refused` counts refusals."""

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
        self._buffer: list[bytes] = []
        self._eof = False
        self._waiter: asyncio.Task | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport
        if self.owner.active is None:
            self._admit()
        else:
            self._waiter = asyncio.get_running_loop().create_task(self._wait_turn())

    async def _wait_turn(self) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.owner.grace_s
        while self.owner.active is not None:
            remaining = deadline - loop.time()
            if remaining <= 0:
                self.owner.refused += 1
                log.warning(
                    "%s: refused a second controller from %s (one is connected)",
                    self.owner.name,
                    self.transport.get_extra_info("peername"),
                )
                self.transport.close()
                return
            try:
                await asyncio.wait_for(self.owner.idle.wait(), remaining)
            except TimeoutError:
                pass
        self._admit()
        for data in self._buffer:
            self.inner.data_received(data)
        self._buffer.clear()
        if self._eof and not self.inner.eof_received():
            self.transport.close()

    def _admit(self) -> None:
        self.owner.active = self
        self.owner.idle.clear()
        self.inner = self.owner.make_protocol()
        self.inner.connection_made(self.transport)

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
        if self._waiter is not None and not self._waiter.done():
            self._waiter.cancel()
        if self.inner is not None:
            self.inner.connection_lost(exc)
        if self.owner.active is self:
            self.owner.active = None
            self.owner.idle.set()
