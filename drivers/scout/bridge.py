"""Serial-to-TCP bridge for a Scout's onboard computer (`micad scout-bridge`).

Relays whole Ndirect frames between TCP controllers and the serial base: bytes that do not
form a frame are dropped (and logged) in either direction, so a confused controller cannot
feed garbage to the motors. Loopback by default; any other address must be asked for.

* Who may drive (`drivers/scout/access.py`): any connection may read the robot and stop it;
  moving it is the holder's alone (other connections' motion commands get NAK, logged); a
  holder whose link drops keeps the robot reserved for `reserve_s` (its reconnect proves its
  claim token); with `secret` (`--token-file`) only a controller that proves the secret by
  challenge-response may move it.
* Holder gone (EOF, reset, or it let go): the bridge sends st() to the base at once.
* Holder silent: the bridge keeps the holder's conf_tm watchdog itself (armed when the holder's
  request is answered, disarmed when its next one arrives) and sends st() when it fires, since
  the base's own watchdog is fed by every reader's gs too.
* Replies are matched to commands first-in first-out and go back to the connection that sent
  the command; replies owed to a connection that has gone (and the reply to the bridge's own
  st) are swallowed. An expectation lapses after the command's reply deadline (ws: its
  timeout + 1 s, zr: 120 s, others 2 s), so a reply the base never sends does not shift the
  matching.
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
from drivers.scout.access import AccessRules, RobotAccess
from drivers.scout.client import close_port
from drivers.scout.errors import LinkLost, ProtocolError
from drivers.scout.protocol import CONF_TM, ST, WS, ZR, Frame, FrameParser, frame_bytes

log = logging.getLogger("micad.bridge")

REPLY_DEADLINE_S = 2.0
#: Readers' reads, all together, at most one per this many seconds: a 38400-baud line carries
#: about 80 state packets per second, and the holder's heartbeat needs most of them.
READ_INTERVAL_S = 0.05
ZERO_DEADLINE_S = 120.0


@dataclass
class _Owed:
    deadline: float
    #: Where the reply goes (None: the bridge's own st, swallowed).
    reply: asyncio.Future | None = None


def _deadline_s(frame: Frame) -> float:
    if frame.type == WS and len(frame.payload) == 4:
        return frame.payload[3] + 1.0 + REPLY_DEADLINE_S
    if frame.type == ZR:
        return ZERO_DEADLINE_S
    return REPLY_DEADLINE_S


class ScoutBridge:
    """Relay between `serial_url` (a device or any pyserial URL) and a TCP listener.

    `await start()` opens both ends; `port` is the bound TCP port (listen port 0 picks one);
    `idle` is an event set while nobody holds the robot; `await serve()` runs until the serial
    line is lost (raises `LinkLost`) or `close()` is called. `access`: the listener's
    `AccessRules` (drivers/scout/access.py).
    """

    def __init__(
        self,
        serial_url: str,
        *,
        baud: int = defaults.BAUD,
        host: str = "127.0.0.1",
        port: int = defaults.TCP_PORT,
        access: AccessRules = AccessRules(),  # noqa: B008 (frozen)
    ):
        self.serial_url, self.baud, self.host, self.port = serial_url, baud, host, port
        self._serial: serial.SerialBase | None = None
        self._server: asyncio.AbstractServer | None = None
        self._parser = FrameParser()
        self._owed: collections.deque[_Owed] = collections.deque()
        self._done: asyncio.Future | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.access = RobotAccess(
            "scout-bridge",
            self._exchange,
            reserve_s=access.reserve_s,
            secret=access.secret,
            on_holder_gone=self._holder_gone,
            read_interval_s=READ_INTERVAL_S,
        )
        self._watchdog_s = 0
        self._watchdog: asyncio.TimerHandle | None = None
        self.relayed_to_base = 0
        self.relayed_to_controller = 0

    @property
    def idle(self) -> asyncio.Event:
        """Set while nobody holds the robot."""
        return self.access.idle

    @property
    def refused(self) -> int:
        """Holder-only commands NAKed and claims refused."""
        return self.access.refused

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
            self._server = await loop.create_server(self.access.factory, self.host, self.port)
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
        self._close_connections()
        if self._serial is not None:
            self._send_stop()
        self._close_serial()
        if self._server is not None:
            await self._server.wait_closed()
            self._server = None
        if self._done is not None and not self._done.done():
            self._done.set_result(None)

    def _close_connections(self) -> None:
        for conn in list(self.access.connections):
            if conn.transport is not None:
                conn.transport.close()

    # ------------------------------------------------------------------- controllers

    async def _exchange(self, frame: Frame, conn) -> bytes | None:
        """One frame to the base; its reply (None: none within the command's deadline)."""
        holder = conn is self.access.holder
        if holder:
            self._disarm_watchdog()
            if frame.type == CONF_TM and len(frame.payload) == 1:
                self._watchdog_s = frame.payload[0]
        reply = asyncio.get_running_loop().create_future()
        deadline_s = _deadline_s(frame)
        try:
            if not self._write(frame_bytes(frame.type, frame.payload)):
                return None
            self._owed.append(_Owed(time.monotonic() + deadline_s, reply))
            self.relayed_to_base += 1
            try:
                async with asyncio.timeout(deadline_s):
                    data = await reply
            except TimeoutError:
                log.info("no reply from the base to a packet of type %d", frame.type)
                return None
            self.relayed_to_controller += 1
            return data
        finally:
            reply.cancel()  # a reply arriving after this is swallowed
            if holder and conn is self.access.holder:
                self._arm_watchdog()

    def _holder_gone(self) -> None:
        self._disarm_watchdog()
        self._watchdog_s = 0
        log.warning("holder gone: sending st() to the base")
        self._send_stop()

    def _arm_watchdog(self) -> None:
        if self._watchdog_s and self._loop is not None:
            self._watchdog = self._loop.call_later(self._watchdog_s, self._watchdog_fire)

    def _disarm_watchdog(self) -> None:
        if self._watchdog is not None:
            self._watchdog.cancel()
            self._watchdog = None

    def _watchdog_fire(self) -> None:
        self._watchdog = None
        log.warning(
            "holder silent for %d s (its conf_tm): sending st() to the base", self._watchdog_s
        )
        self._send_stop()

    def _send_stop(self) -> None:
        if self._write(frame_bytes(ST)):
            self._owed.append(_Owed(time.monotonic() + REPLY_DEADLINE_S))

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
        if owed is None:
            log.info("dropped a packet of type %d from the base: no command owed it", frame.type)
        elif owed.reply is None:
            log.info("swallowed the reply (type %d) to the bridge's own st", frame.type)
        elif owed.reply.done():
            log.info("swallowed a reply (type %d) owed to a controller that has gone", frame.type)
        else:
            owed.reply.set_result(frame_bytes(frame.type, frame.payload))

    def _serial_lost(self, exc: BaseException) -> None:
        log.error("serial line %s lost: %s", self.serial_url, exc)
        self._close_serial()
        self._close_connections()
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
