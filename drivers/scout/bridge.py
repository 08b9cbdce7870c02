"""Serial-to-TCP bridge for a Scout's onboard computer (`micad scout-bridge`).

Relays whole Ndirect frames between one TCP controller and the serial base: bytes that do not
form a frame are dropped (and logged) in either direction, so a confused controller cannot
feed garbage to the motors. Loopback by default; any other address must be asked for.

* One controller at a time: a second connection is closed (logged) unless the first goes away
  within half a second (a reconnecting controller; see `exclusive.py`).
* Controller lost (EOF, reset): the bridge sends st() to the base at once.
* Stop from anywhere: `st` frames that head a second connection's stream (while the first
  controller holds the robot) go to the base at once, and st's reply goes back to that
  connection (`micad fleet stop`; `exclusive.py`).
* Replies are matched to commands first-in first-out; replies still owed to a controller that
  has gone (and the reply to the bridge's own st) are swallowed instead of reaching the next
  controller. An expectation lapses after the command's reply deadline (ws: its timeout + 1 s,
  zr: 120 s, others 2 s), so a reply the base never sends does not shift the matching.
* Losing the serial line ends `serve()` with `LinkLost` (let the service manager restart it).
"""

from __future__ import annotations

import asyncio
import collections
import logging
import time
from dataclasses import dataclass

import serial

from drivers.scout import defaults
from drivers.scout.client import close_port
from drivers.scout.errors import LinkLost, ProtocolError
from drivers.scout.exclusive import OneController
from drivers.scout.protocol import ST, WS, ZR, Frame, FrameParser, frame_bytes

log = logging.getLogger("micad.bridge")

REPLY_DEADLINE_S = 2.0
ZERO_DEADLINE_S = 120.0


@dataclass
class _Owed:
    deadline: float
    orphaned: bool = False
    #: The reply goes here instead of to the controller (an st from a stop-only connection).
    route: asyncio.Transport | None = None


def _deadline_s(frame: Frame) -> float:
    if frame.type == WS and len(frame.payload) == 4:
        return frame.payload[3] + 1.0 + REPLY_DEADLINE_S
    if frame.type == ZR:
        return ZERO_DEADLINE_S
    return REPLY_DEADLINE_S


class _Controller(asyncio.Protocol):
    def __init__(self, bridge: ScoutBridge):
        self.bridge = bridge
        self.transport: asyncio.Transport | None = None
        self.parser = FrameParser()

    def connection_made(self, transport) -> None:
        self.transport = transport
        self.bridge._controller_made(self)

    def data_received(self, data: bytes) -> None:
        self.parser.feed(data)
        while True:
            try:
                frame = self.parser.next_frame()
            except ProtocolError as exc:
                log.warning("controller sent garbage, dropped: %s", exc)
                continue
            if frame is None:
                return
            self.bridge._to_base(frame)

    def connection_lost(self, exc) -> None:
        self.bridge._controller_lost(self)


class ScoutBridge:
    """Relay between `serial_url` (a device or any pyserial URL) and a TCP listener.

    `await start()` opens both ends; `port` is the bound TCP port (listen port 0 picks one);
    `idle` is an event set while no controller is connected; `await serve()` runs until the
    serial line is lost (raises `LinkLost`) or `close()` is called.
    """

    def __init__(
        self,
        serial_url: str,
        *,
        baud: int = defaults.BAUD,
        host: str = "127.0.0.1",
        port: int = defaults.TCP_PORT,
    ):
        self.serial_url, self.baud, self.host, self.port = serial_url, baud, host, port
        self._serial: serial.SerialBase | None = None
        self._server: asyncio.AbstractServer | None = None
        self._controller: _Controller | None = None
        self._parser = FrameParser()
        self._owed: collections.deque[_Owed] = collections.deque()
        self._done: asyncio.Future | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._admission = OneController(
            lambda: _Controller(self), "scout-bridge", on_stop=self._stop_for
        )
        self.relayed_to_base = 0
        self.relayed_to_controller = 0

    @property
    def idle(self) -> asyncio.Event:
        """Set while no controller is connected."""
        return self._admission.idle

    @property
    def refused(self) -> int:
        return self._admission.refused

    async def start(self) -> None:
        loop = self._loop = asyncio.get_running_loop()
        self._done = loop.create_future()
        kwargs = dict(baudrate=self.baud, timeout=0, write_timeout=1.0)
        if "://" not in self.serial_url:
            kwargs["exclusive"] = True
        try:
            self._serial = await loop.run_in_executor(
                None, lambda: serial.serial_for_url(self.serial_url, **kwargs)
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkLost(
                f"{self.serial_url}: cannot open the base's serial line ({exc})"
            ) from None
        loop.add_reader(self._serial.fileno(), self._on_serial)
        try:
            self._server = await loop.create_server(self._admission.factory, self.host, self.port)
        except OSError as exc:
            self._close_serial()
            raise LinkLost(
                f"cannot listen on {self.host}:{self.port} ({exc.strerror or exc})"
            ) from None
        self.port = self._server.sockets[0].getsockname()[1]
        log.info("relaying %s <-> %s:%d", self.serial_url, self.host, self.port)

    async def serve(self) -> None:
        """Run until `close()` (returns) or serial loss (raises `LinkLost`)."""
        assert self._done is not None, "call start() first"
        await asyncio.shield(self._done)

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
        if self._controller is not None and self._controller.transport is not None:
            self._controller.transport.close()
        if self._serial is not None:
            self._send_stop()
        self._close_serial()
        if self._server is not None:
            await self._server.wait_closed()
            self._server = None
        if self._done is not None and not self._done.done():
            self._done.set_result(None)

    # ------------------------------------------------------------------- controller

    def _controller_made(self, c: _Controller) -> None:
        self._controller = c
        log.info("controller connected from %s", c.transport.get_extra_info("peername"))

    def _controller_lost(self, c: _Controller) -> None:
        if self._controller is not c:
            return
        self._controller = None
        for owed in self._owed:
            owed.orphaned = True
        log.warning("controller gone: sending st() to the base")
        self._send_stop()

    def _send_stop(self) -> None:
        if self._write(frame_bytes(ST)):
            self._owed.append(_Owed(time.monotonic() + REPLY_DEADLINE_S, orphaned=True))

    def _stop_for(self, transport: asyncio.Transport) -> None:
        """st from a stop-only connection: to the base now, its reply back to that connection."""
        if self._write(frame_bytes(ST)):
            self._owed.append(_Owed(time.monotonic() + REPLY_DEADLINE_S, route=transport))

    def _to_base(self, frame: Frame) -> None:
        if self._write(frame_bytes(frame.type, frame.payload)):
            self._owed.append(_Owed(time.monotonic() + _deadline_s(frame)))
            self.relayed_to_base += 1

    def _write(self, data: bytes) -> bool:
        if self._serial is None:
            return False
        try:
            self._serial.write(data)
            return True
        except (serial.SerialException, OSError) as exc:
            self._serial_lost(exc)
            return False

    # ------------------------------------------------------------------------- base

    def _on_serial(self) -> None:
        if self._serial is None:
            return
        try:
            data = self._serial.read(4096)
        except (serial.SerialException, OSError) as exc:
            self._serial_lost(exc)
            return
        self._parser.feed(data)
        while True:
            try:
                frame = self._parser.next_frame()
            except ProtocolError as exc:
                log.warning("base sent garbage, dropped: %s", exc)
                continue
            if frame is None:
                return
            self._from_base(frame)

    def _from_base(self, frame: Frame) -> None:
        now = time.monotonic()
        while self._owed and self._owed[0].deadline < now:
            self._owed.popleft()
        owed = self._owed.popleft() if self._owed else None
        if owed is not None and owed.route is not None:
            if not owed.route.is_closing():
                owed.route.write(frame_bytes(frame.type, frame.payload))
            return
        if owed is not None and owed.orphaned:
            log.info("swallowed a reply (type %d) owed to a controller that has gone", frame.type)
            return
        c = self._controller
        if c is None or c.transport is None:
            log.info("dropped a packet of type %d from the base: no controller", frame.type)
            return
        c.transport.write(frame_bytes(frame.type, frame.payload))
        self.relayed_to_controller += 1

    def _serial_lost(self, exc: BaseException) -> None:
        log.error("serial line %s lost: %s", self.serial_url, exc)
        self._close_serial()
        if self._controller is not None and self._controller.transport is not None:
            self._controller.transport.close()
        if self._server is not None:
            self._server.close()
        if self._done is not None and not self._done.done():
            self._done.set_exception(LinkLost(f"{self.serial_url}: serial line lost ({exc})"))

    def _close_serial(self) -> None:
        ser, self._serial = self._serial, None
        if ser is None:
            return
        if self._loop is not None:
            try:
                self._loop.remove_reader(ser.fileno())
            except (ValueError, RuntimeError, OSError):
                pass
        close_port(ser)
