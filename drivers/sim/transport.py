"""How a controller reaches a simulated Scout: a TCP listener or a pseudo-terminal.

TCP (`socket://127.0.0.1:PORT`, loopback unless told otherwise): one controller at a time; a
second connection while one is active is closed (and logged) unless the first goes away within
half a second (a reconnecting controller; `drivers/scout/exclusive.py`), so its first request
sees the link drop; `st` frames heading such a connection's stream are answered at once (it
stops the robot: `micad fleet stop` from another terminal during a run). A pty (`/dev/pts/N`) exercises the serial path through
pyserial for real; the simulator holds the slave end open itself (in raw mode) so the pty
survives controllers coming and going, and, like a real serial line, cannot tell two
processes opening it apart.

Each link parses the byte stream with the shared `FrameParser` (garbage is dropped without an
answer) and answers frames strictly one after another, as a robot's firmware does.
"""

from __future__ import annotations

import asyncio
import logging
import os
import tty

from drivers.scout.exclusive import OneController
from drivers.scout.protocol import ST, Frame, FrameParser, ProtocolError
from drivers.sim.scout import SimScout

log = logging.getLogger("micad.sim")


class ScoutLink(asyncio.Protocol):
    """One controller's byte stream to one `SimScout`."""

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
    """Listens on host:port (port 0: an ephemeral port) for the controller of one SimScout."""

    def __init__(self, scout: SimScout, host: str = "127.0.0.1", port: int = 0):
        self.scout, self.host, self.port = scout, host, port
        self._server: asyncio.AbstractServer | None = None
        self._admission: OneController | None = None
        self._stops: set[asyncio.Task] = set()

    @property
    def refused(self) -> int:
        return self._admission.refused if self._admission else 0

    @property
    def stops(self) -> int:
        """How many st frames a second (stop-only) connection had answered."""
        return self._admission.stops if self._admission else 0

    def _stop_now(self, transport: asyncio.Transport) -> None:
        """st from a connection waiting behind the controller: answered beside its link (a
        pending ws on that link must not hold the stop back)."""

        async def answer() -> None:
            reply = await self.scout.respond(Frame(ST, b"", 0))
            if not transport.is_closing():
                transport.write(reply)

        task = asyncio.get_running_loop().create_task(answer())
        self._stops.add(task)
        task.add_done_callback(self._stops.discard)

    async def start(self) -> None:
        self._admission = OneController(
            lambda: ScoutLink(self.scout, "tcp"), self.scout.name, on_stop=self._stop_now
        )
        self._server = await asyncio.get_running_loop().create_server(
            self._admission.factory, self.host, self.port
        )
        self.port = self._server.sockets[0].getsockname()[1]

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"socket://{host}:{self.port}"

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
            link = self.scout.controller
            if isinstance(link, ScoutLink):
                link.abort()
                await link.closed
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
