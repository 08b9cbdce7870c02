"""How a controller reaches a simulated Scout: a TCP listener or a pseudo-terminal.

TCP (`socket://127.0.0.1:PORT`, loopback unless told otherwise): any number of connections
(up to 16) under the access rules of `drivers/scout/access.py`: anyone may read the robot and
stop it (`micad scout state`, `micad fleet stop` from another terminal during a run); moving it
is the holder's alone, other connections' motion commands are answered with NAK and logged; a
holder whose link drops keeps the robot reserved for `reserve_s` (its reconnect proves its claim
token); with `secret`, motion needs the token file's secret. A pty (`/dev/pts/N`) exercises the
serial path through pyserial for real; the simulator holds the slave end open itself (in raw
mode) so the pty survives controllers coming and going, and, like a real serial line, cannot
tell two processes opening it apart.

Each connection parses its byte stream with the shared `FrameParser` (garbage is dropped
without an answer) and has its frames answered strictly one after another, as a robot's
firmware does.
"""

from __future__ import annotations

import asyncio
import logging
import os
import tty

from drivers.scout.access import AccessRules, RobotAccess
from drivers.scout.protocol import Frame, FrameParser, ProtocolError
from drivers.sim.scout import SimScout

log = logging.getLogger("micad.sim")


class ScoutLink(asyncio.Protocol):
    """The byte stream of a pty to one `SimScout` (whoever opened the pty is the controller)."""

    def __init__(self, scout: SimScout, label: str):
        self.scout = scout
        self.label = label
        self.transport: asyncio.BaseTransport | None = None
        self._write = None
        self._parser = FrameParser()
        self._frames: asyncio.Queue = asyncio.Queue()
        self._task: asyncio.Task | None = None
        self.closed = asyncio.get_running_loop().create_future()

    def connection_made(self, transport) -> None:
        self.transport = transport
        if self._write is None:
            self._write = transport.write
        self.scout.controller = self
        self._task = asyncio.get_running_loop().create_task(self._serve())
        log.info("%s: controller connected (%s)", self.scout.name, self.label)

    def data_received(self, data: bytes) -> None:
        self._parser.feed(data)
        while True:
            try:
                frame = self._parser.next_frame()
            except ProtocolError as exc:
                log.info("%s: dropped garbage: %s", self.scout.name, exc)
                continue
            if frame is None:
                return
            self._frames.put_nowait(frame)

    def eof_received(self):
        return False  # close our side too

    def connection_lost(self, exc) -> None:
        if self._task is not None:
            self._task.cancel()
        if self.scout.controller is self:
            self.scout.controller = None
        log.info("%s: controller gone (%s)", self.scout.name, self.label)
        if not self.closed.done():
            self.closed.set_result(None)

    async def _serve(self) -> None:
        while True:
            frame = await self._frames.get()
            reply = await self.scout.respond(frame)
            self._write(reply)

    def abort(self) -> None:
        """Cut the link from the robot's side (fault injection for tests)."""
        if self.transport is not None:
            if hasattr(self.transport, "abort"):
                self.transport.abort()
            else:
                self.transport.close()


class TcpEndpoint:
    """Listens on host:port (port 0: an ephemeral port) for the controllers of one SimScout,
    under the access rules of `drivers/scout/access.py` (`rules`: reservation, secret)."""

    def __init__(
        self,
        scout: SimScout,
        host: str = "127.0.0.1",
        port: int = 0,
        rules: AccessRules = AccessRules(),  # noqa: B008 (frozen)
    ):
        self.scout, self.host, self.port, self.rules = scout, host, port, rules
        self._server: asyncio.AbstractServer | None = None
        self.access: RobotAccess | None = None

    @property
    def refused(self) -> int:
        """Holder-only commands NAKed and claims refused."""
        return self.access.refused if self.access else 0

    @property
    def stops(self) -> int:
        """How many st frames came from another connection while one held the robot."""
        return self.access.stops if self.access else 0

    async def _serve(self, frame: Frame, conn) -> bytes:
        # Only the holder's commands count as the controller's heartbeat (conf_tm watchdog).
        return await self.scout.respond(frame, heartbeat=conn is self.access.holder)

    def _changed(self) -> None:
        """`scout.controller`: the holder's connection, else the newest (for `cut_link`)."""
        a = self.access
        self.scout.controller = a.holder or (a.connections[-1] if a.connections else None)

    async def start(self) -> None:
        self.access = RobotAccess(
            self.scout.name,
            self._serve,
            reserve_s=self.rules.reserve_s,
            secret=self.rules.secret,
            on_change=self._changed,
        )
        self._server = await asyncio.get_running_loop().create_server(
            self.access.factory, self.host, self.port
        )
        self.port = self._server.sockets[0].getsockname()[1]

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"socket://{host}:{self.port}"

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
            for conn in list(self.access.connections):
                conn.abort()
                await conn.closed
            await self._server.wait_closed()
            self._server = None


class PtyEndpoint:
    """A pseudo-terminal whose slave path (`url`) a controller opens like a serial port."""

    def __init__(self, scout: SimScout):
        self.scout = scout
        self._master = self._slave = -1
        self.path = ""
        self._link: ScoutLink | None = None
        self._transports: list[asyncio.BaseTransport] = []

    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line discipline: a clean 8-bit line
        self.path = os.ttyname(self._slave)
        link = ScoutLink(self.scout, f"pty {self.path}")
        writer_fd = os.dup(self._master)
        wt, _ = await loop.connect_write_pipe(
            asyncio.BaseProtocol, os.fdopen(writer_fd, "wb", buffering=0)
        )
        link._write = wt.write
        rt, _ = await loop.connect_read_pipe(
            lambda: link, os.fdopen(self._master, "rb", buffering=0)
        )
        self._link = link
        self._transports = [rt, wt]

    @property
    def url(self) -> str:
        return self.path

    async def close(self) -> None:
        for t in self._transports:
            t.close()
        if self._link is not None:
            await self._link.closed
        if self._slave >= 0:
            os.close(self._slave)
            self._slave = -1
