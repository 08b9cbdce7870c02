"""asyncio client for one Nomadic Scout, real or simulated, over the Ndirect protocol.

    async with ScoutClient("socket://127.0.0.1:65001") as scout:
        await scout.set_watchdog(2.0)
        await scout.define_pose(1.0, 2.0, 0.0)
        await scout.turn(math.pi / 2)
        await scout.wait_stopped(10.0)
        await scout.drive(0.5)
        state = await scout.wait_stopped(10.0)

Transport: pyserial's `serial_for_url`, so `url` is a serial device (`/dev/ttyUSB0`, 8N1 at
`baud`) or `socket://host:port` (a simulated Scout, or `micad scout-bridge` on a robot; a
missing port means Ndirect's default 65001). Reads are driven by the event loop (add_reader),
so nothing blocks it.

Rules the client keeps (see docs/protocol.md):

* One request in flight: calls are serialised by a lock; each waits for its own reply within a
  deadline (`reply_timeout_s`; ws: its timeout + `reply_timeout_s`; zr: `zero_timeout_s`).
  Nothing is ever retransmitted: a motion command that timed out may or may not have run.
* The reply must have the type the command gets (its own type for a state packet, 20/21/22/23/27
  for get_sn/rc/rv/ra/bp); NAK raises `CommandRejected`. Garbage and stray packets are skipped
  (the parser resynchronises); if no valid reply arrives in time the last `ProtocolError` is
  raised instead of `ReplyTimeout`.
* Link loss (EOF, I/O error) raises `LinkLost` at once, in the pending call or the next one.
  The reader watches the link all the time (not only while a request waits), so a peer that
  closes or resets the connection is seen the moment the socket says so, and `on_lost(exc)` is
  called then, once per loss (the executive stops the other robots at once, not at its next
  poll). `reconnect()` reopens the link and re-arms the watchdog set by `set_watchdog`.
* `pr` is relative to where the wheels are when it arrives and replaces an unfinished `pr`:
  call `wait_stopped` between `turn` and `drive`, or the two motions blend into an arc.
* Wheel order: a Scout takes (right, left) in pr/vm/sp/ac/mv per Nomadic's header; carmen's
  driver sends left first. `wheel_order` picks one; positive angles turn counter-clockwise.
* Leaving `async with` because of an exception sends st() (best effort) before closing.
* Access (docs/protocol.md, "Who may drive a robot"): over TCP, with
  `access_request=AccessRequest(claim=True)` the client takes
  the robot in the optional access handshake (drivers/scout/handshake.py) when it connects and
  keeps the claim token it is granted; `reconnect()` presents it (an HMAC over the listener's
  fresh nonce), so a robot reserved for us after a link loss is ours again at once. With
  `token_file` it proves the listener's secret the same way. `look` only asks (`access`: free,
  held or reserved; with `token_file`, `access.secret` says whether the secret was right). A refused claim raises `RobotHeld` (`SecretRefused` for the secret);
  `close()` lets a claimed robot go (RELEASE), so no reservation is kept. A listener that does
  not answer the handshake within `reply_timeout_s` is a plain robot: `access` stays None.

`on_traffic(direction, name, value)` is called for every command sent ("tx", command name,
the `Command`) and every reply decoded ("rx", the name of the command answered, a
`ScoutState` for state packets or the reply dataclass otherwise); "rx" with name "unexpected"
or "garbage" reports stray packets and `ProtocolError`s. It runs on the event loop; keep it quick.

Errors (from `drivers/scout/errors.py`, importable from here; all are `ScoutError`s):
`ProtocolError` (bad bytes; `.offset`), `CommandRangeError` (an argument the wire cannot
carry), `SettingsError` (bad URL or setting): bad input; `LinkLost`, `ReplyTimeout`,
`CommandRejected` (NAK), `MotionTimeout` (`.state`: the last state seen), `RobotHeld`: the
robot; `SecretRefused` (a `SettingsError`): a wrong token file.
"""

from __future__ import annotations

import asyncio
import logging
import math
import re
import socket
from collections.abc import Callable
from dataclasses import dataclass, field

import serial

from drivers.scout import defaults
from drivers.scout import handshake as hs
from drivers.scout.errors import (
    CommandRangeError,
    CommandRejected,
    LinkLost,
    MotionTimeout,
    ProtocolError,
    ReplyTimeout,
    RobotHeld,
    ScoutError,
    SecretRefused,
    SettingsError,
)
from drivers.scout.protocol import (
    INCH_M,
    NOMADIC_TRACK_WIDTH_M,
    Command,
    FrameParser,
    Nak,
    Reply,
    StatePacket,
    command,
    decode_reply,
    expected_reply_type,
    frame_bytes,
    m_to_tenth_inch,
    rad_to_tenth_degree,
)
from drivers.scout.state import ScoutState

AccessRequest = hs.AccessRequest

__all__ = [
    "ScoutClient",
    "ScoutState",
    "ScoutError",
    "ProtocolError",
    "LinkLost",
    "ReplyTimeout",
    "CommandRejected",
    "MotionTimeout",
    "CommandRangeError",
    "SettingsError",
    "RobotHeld",
    "SecretRefused",
    "AccessRequest",
    "normalise_url",
]

log = logging.getLogger("micad.scout")

Traffic = Callable[[str, str, object], None]


def normalise_url(url: str) -> str:
    """`socket://host` gets Ndirect's default port 65001; other URLs and device paths are kept."""
    if not isinstance(url, str) or not url.strip():
        raise SettingsError(f"robot URL {url!r}: expected a serial device or socket://host:port")
    url = url.strip()
    m = re.fullmatch(r"socket://(\[[^\]]*\]|[^:/?\[\]]*)(:\d*)?(\?.*)?", url)
    if url.startswith("socket://") and not m:
        raise SettingsError(f"robot URL {url!r}: expected socket://host:port")
    if m and (m.group(2) is None or m.group(2) == ":"):
        host = m.group(1) or "localhost"
        url = f"socket://{host}:{defaults.TCP_PORT}{m.group(3) or ''}"
    return url


def close_port(ser: serial.SerialBase) -> None:
    """Close a pyserial port without blocking: pyserial's socket:// handler sleeps 0.3 s in
    close() "to give the server time", which would stall the event loop; our listeners take a
    reconnecting controller in at once anyway (drivers/scout/access.py)."""
    sock = getattr(ser, "_socket", None)
    try:
        if sock is not None:
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            sock.close()
            ser._socket = None
            ser.is_open = False
        else:
            ser.close()
    except (serial.SerialException, OSError):
        pass


@dataclass
class _Pending:
    cmd: Command
    expected_type: int
    future: asyncio.Future
    errors: list[ProtocolError] = field(default_factory=list)
    #: its reply came after its wait was cancelled (taken quietly: ScoutClient._on_frame)
    late: bool = False


class ScoutClient:
    """One connection to one Scout. See the module docstring for the rules it keeps.

    Arguments: `url` (device path or socket://host:port), `wheel_order` ("right-first" as
    Nomadic, or "left-first"), `track_width_m` (Nomadic's 0.345 m by default, used to turn
    angles into wheel travel), `baud` (serial only), `reply_timeout_s` (deadline of an ordinary
    request), `connect_timeout_s`,
    `on_traffic` (observer of every command and reply), `on_lost` (called with the `LinkLost`
    when the link breaks, on the event loop, whether a request was waiting or not; not for
    `close()` or `reconnect()`), `name` (for messages), `access_request` (an `AccessRequest`:
    claim the robot or look, and the token file, in the access handshake over TCP; see the
    module docstring). `zero_timeout_s` (zr's deadline; Nomadic's code allows 120 s) is an
    attribute.
    """

    def __init__(
        self,
        url: str,
        *,
        wheel_order: str = defaults.WHEEL_ORDER,
        track_width_m: float = NOMADIC_TRACK_WIDTH_M,
        baud: int = defaults.BAUD,
        reply_timeout_s: float = 1.0,
        connect_timeout_s: float = 10.0,
        on_traffic: Traffic | None = None,
        on_lost: Callable[[LinkLost], None] | None = None,
        name: str | None = None,
        access_request: hs.AccessRequest = hs.AccessRequest(),  # noqa: B008 (frozen)
    ):
        if wheel_order not in defaults.WHEEL_ORDERS:
            raise SettingsError(
                f"wheel_order {wheel_order!r}: expected one of {list(defaults.WHEEL_ORDERS)}"
            )
        if not track_width_m > 0:
            raise SettingsError(
                f"track_width_m {track_width_m}: expected a positive width in metres"
            )
        self.url = normalise_url(url)
        self.name = name or self.url
        self.wheel_order = wheel_order
        self.track_width_m = float(track_width_m)
        self.baud = int(baud)
        self.reply_timeout_s = float(reply_timeout_s)
        self.connect_timeout_s = float(connect_timeout_s)
        self.zero_timeout_s = 120.0
        self.on_traffic = on_traffic
        self.on_lost = on_lost
        self._serial: serial.SerialBase | None = None
        self._fd: int | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._parser = FrameParser()
        self._pending: _Pending | None = None
        #: the request whose wait for its reply was cancelled (a pausing run cancels its polls
        #: and motions): its reply still comes, maybe while the next request waits, and is
        #: taken quietly then, not as a stray packet or a wrong reply
        self._owed: _Pending | None = None
        self._lock = asyncio.Lock()
        self._lost: LinkLost | None = None
        self._watchdog_s = 0
        self._drive_limits: tuple[int, int] | None = None
        self._turn_limits: tuple[int, int] | None = None
        self._active_limits: tuple[int, int] | None = None
        self.access_request = access_request
        #: What the listener said in the handshake (None: no handshake, or a plain robot).
        self.access: hs.AccessStatus | None = None
        #: The claim token the listener granted (kept across `reconnect()`).
        self.claim_token: str | None = None
        self._hs: bytearray | None = None  # bytes of the handshake's answer lines
        self._hs_event = asyncio.Event()

    # ------------------------------------------------------------------------ connection

    @property
    def connected(self) -> bool:
        return self._serial is not None

    async def connect(self) -> None:
        """Open the link (nothing is sent, as a Scout has no handshake, unless `claim`,
        `token_file` or `look` asks for the access handshake over TCP). Raises `LinkLost`,
        and `RobotHeld` / `SecretRefused` for a refused claim."""
        if self._serial is not None:
            return
        loop = asyncio.get_running_loop()
        try:
            ser = await asyncio.wait_for(
                loop.run_in_executor(None, self._open), self.connect_timeout_s
            )
        except TimeoutError:
            raise LinkLost(
                f"{self.name}: no connection within {self.connect_timeout_s:g} s"
            ) from None
        except (serial.SerialException, OSError) as exc:
            raise LinkLost(f"{self.name}: cannot open ({exc})") from None
        except ValueError as exc:
            raise SettingsError(f"{self.name}: {exc}") from None
        self._serial, self._loop, self._lost = ser, loop, None
        self._fd = ser.fileno()
        self._parser = FrameParser()
        loop.add_reader(self._fd, self._on_readable)
        log.debug("%s: connected", self.name)
        if self.url.startswith("socket://") and self.access_request.wanted:
            try:
                await self._handshake()
            except BaseException:
                self._detach()
                raise

    def _open(self) -> serial.SerialBase:
        kwargs = dict(
            baudrate=self.baud,
            bytesize=serial.EIGHTBITS,
            parity=serial.PARITY_NONE,
            stopbits=serial.STOPBITS_ONE,
            timeout=0,
            write_timeout=self.reply_timeout_s,
        )
        if "://" not in self.url:
            kwargs["exclusive"] = True  # a second local controller on the same line is refused
        return serial.serial_for_url(self.url, **kwargs)

    async def close(self) -> None:
        """Close the link (no command is sent; a robot we claimed is let go: RELEASE).
        Idempotent."""
        if self.claim_token is not None and self._serial is not None:
            try:
                self._serial.write(frame_bytes(hs.RELEASE))
            except (serial.SerialException, OSError):
                pass
        self.claim_token = None
        self._detach()

    # ------------------------------------------------------------------------- access

    async def _handshake(self) -> None:
        """The access handshake (drivers/scout/handshake.py): HELLO, then READ or CLAIM."""
        self._hs = bytearray()
        try:
            self.access, self.claim_token = await hs.client_handshake(
                self._send_line,
                self._answer_line,
                name=self.name,
                url=self.url,
                claim=self.access_request.claim,
                token_file=self.access_request.token_file,
                claim_token=self.claim_token,
                reply_timeout_s=self.reply_timeout_s,
            )
        finally:
            rest, self._hs = self._hs, None
            if rest:
                self._parser.feed(bytes(rest))

    def _send_line(self, data: bytes) -> None:
        try:
            self._serial.write(data)
        except (serial.SerialException, OSError) as exc:
            self._link_lost(f"{self.name}: link lost during the access handshake ({exc})")
            raise self._lost from None

    async def _answer_line(self, timeout_s: float) -> list[str] | None:
        """The listener's next handshake line, or None when none came within `timeout_s`."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while True:
            i = self._hs.find(b"\n")
            if i >= 0:
                raw = bytes(self._hs[: i + 1])
                del self._hs[: i + 1]
                return hs.parse_line(raw)
            if len(self._hs) >= hs.MAX_LINE:
                raise ProtocolError(
                    f"{self.name}: no access handshake line in {hs.MAX_LINE} bytes", 0
                )
            if self._serial is None:
                raise self._lost or LinkLost(f"{self.name}: not connected")
            self._hs_event.clear()
            try:
                async with asyncio.timeout(max(0.0, deadline - loop.time())):
                    await self._hs_event.wait()
            except TimeoutError:
                return None

    def _detach(self) -> None:
        ser, self._serial = self._serial, None
        if ser is None:
            return
        if self._loop is not None and self._fd is not None:
            try:
                self._loop.remove_reader(self._fd)
            except (ValueError, RuntimeError):  # loop already closed
                pass
        close_port(ser)
        self._fd = None

    async def reconnect(self) -> ScoutState:
        """Reopen the link, re-arm the watchdog set by `set_watchdog` and re-send the limits set
        by `set_limits` (the robot may have been power-cycled); return the robot's state."""
        self._detach()
        self._lost = None
        await self.connect()
        self._active_limits = None
        if self._watchdog_s:
            await self._state_request(command("conf_tm", self._watchdog_s))
        if self._drive_limits is not None:
            await self._send_limits(self._drive_limits)
        return await self.state()

    async def __aenter__(self) -> ScoutClient:
        await self.connect()
        return self

    async def __aexit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and self.connected:
            try:  # leaving because something went wrong: stop the base before letting go
                await asyncio.wait_for(self.stop(), self.reply_timeout_s + 0.5)
            except (TimeoutError, ScoutError, asyncio.CancelledError):
                pass
        await self.close()

    # --------------------------------------------------------------------------- reading

    def _on_readable(self) -> None:
        ser = self._serial
        if ser is None:
            return
        try:
            data = ser.read(4096)
        except (serial.SerialException, OSError) as exc:
            self._link_lost(f"{self.name}: link lost ({exc})")
            return
        if not data:
            return
        if self._hs is not None:  # the handshake's answer lines
            self._hs += data
            self._hs_event.set()
            return
        self._parser.feed(data)
        self._parse()

    def _parse(self, eof: bool = False) -> None:
        while True:
            try:
                frame = self._parser.next_frame(eof=eof)
            except ProtocolError as exc:
                self._on_protocol_error(exc)
                continue
            if frame is None:
                return
            self._on_frame(frame)

    def _on_frame(self, frame) -> None:
        pending = self._pending
        try:
            reply = decode_reply(frame)
        except ProtocolError as exc:
            self._on_protocol_error(exc)
            return
        # replies come in order: a frame of the cancelled request's reply type (or a NAK) is
        # its reply, unless the waiting request expects that type too (then it is taken as the
        # waiting one's, as before, and the next such frame is the owed one)
        waiting = pending is not None and not pending.future.done()
        # the cancelled request: its wait may still be unwinding (then it is still pending)
        owed = pending if pending is not None and pending.future.cancelled() else self._owed
        if (
            owed is not None
            and not owed.late
            and (frame.type == owed.expected_type or isinstance(reply, Nak))
            and not (waiting and frame.type == pending.expected_type)
        ):
            log.debug("%s: the reply to %s, whose wait was cancelled", self.name, owed.cmd)
            self._emit("rx", f"{owed.cmd.name} (cancelled)", reply)
            owed.late, self._owed = True, None
            return
        if not waiting:
            log.warning(
                "%s: unexpected packet of type %d (no request waiting)", self.name, frame.type
            )
            self._emit("rx", "unexpected", reply)
            return
        if isinstance(reply, Nak):
            self._emit("rx", pending.cmd.name, reply)
            pending.future.set_exception(
                CommandRejected(f"{self.name}: robot answered NAK to {pending.cmd}")
            )
            return
        if frame.type != pending.expected_type:
            self._on_protocol_error(
                ProtocolError(
                    f"reply of type {frame.type} to {pending.cmd.name}, expected type {pending.expected_type}",
                    frame.offset + 3,
                )
            )
            return
        pending.future.set_result(reply)

    def _on_protocol_error(self, exc: ProtocolError) -> None:
        log.warning("%s: %s", self.name, exc)
        self._emit("rx", "garbage", exc)
        if self._pending is not None:
            self._pending.errors.append(exc)

    def _link_lost(self, message: str) -> None:
        log.warning("%s", message)
        self._detach()
        self._lost = LinkLost(message)
        self._hs_event.set()  # a handshake waiting for its answer sees the loss
        pending = self._pending
        if pending is not None and not pending.future.done():
            pending.future.set_exception(LinkLost(message))
        if self.on_lost is not None:
            try:
                self.on_lost(self._lost)
            except Exception:  # noqa: BLE001 - an observer must not break the client
                log.exception("%s: on_lost hook failed", self.name)

    def _emit(self, direction: str, name: str, value: object) -> None:
        if self.on_traffic is None:
            return
        try:
            self.on_traffic(direction, name, value)
        except Exception:  # noqa: BLE001 - an observer must not break the link
            log.exception("%s: on_traffic hook failed", self.name)

    # -------------------------------------------------------------------------- requests

    async def request(self, cmd: Command, timeout_s: float | None = None) -> Reply:
        """Send one command and return its decoded reply (low level; wire units)."""
        timeout_s = self.reply_timeout_s if timeout_s is None else float(timeout_s)
        data = cmd.encode()  # CommandRangeError before anything is sent
        async with self._lock:
            if self._serial is None:
                raise self._lost or LinkLost(f"{self.name}: not connected")
            self._on_readable()  # like Ndirect, drain what arrived unasked before writing
            if self._serial is None:
                raise self._lost or LinkLost(f"{self.name}: not connected")
            pending = _Pending(
                cmd, expected_reply_type(cmd), asyncio.get_running_loop().create_future()
            )
            self._pending = pending
            try:
                self._emit("tx", cmd.name, cmd)
                try:
                    self._serial.write(data)
                except (serial.SerialException, OSError) as exc:
                    self._link_lost(f"{self.name}: link lost while sending {cmd} ({exc})")
                try:
                    reply = await asyncio.wait_for(pending.future, timeout_s)
                except asyncio.CancelledError:
                    if pending.future.cancelled() and not pending.late:  # its reply to come
                        self._owed = pending
                    raise
                except TimeoutError:
                    self._parse(eof=True)  # an incomplete frame now counts as garbage
                    if pending.future.done() and not pending.future.cancelled():
                        reply = pending.future.result()
                    elif pending.errors:
                        last = pending.errors[-1]
                        raise ProtocolError(
                            f"{self.name}: no valid reply to {cmd} within {timeout_s:g} s; "
                            f"last error: {last}",
                            last.offset,
                        ) from None
                    else:
                        raise ReplyTimeout(
                            f"{self.name}: no reply to {cmd} within {timeout_s:g} s"
                        ) from None
            finally:
                self._pending = None
        value = ScoutState.from_packet(reply) if isinstance(reply, StatePacket) else reply
        self._emit("rx", cmd.name, value)
        return reply

    async def _state_request(self, cmd: Command, timeout_s: float | None = None) -> ScoutState:
        reply = await self.request(cmd, timeout_s)
        assert isinstance(reply, StatePacket)  # request() checked the reply type
        return ScoutState.from_packet(reply)

    def _wheels(self, right: int, left: int) -> tuple[int, int]:
        return (right, left) if self.wheel_order == "right-first" else (left, right)

    # ------------------------------------------------------------------- high-level API

    async def state(self) -> ScoutState:
        """gs(): the full state packet."""
        return await self._state_request(command("gs"))

    async def set_watchdog(self, timeout_s: float) -> ScoutState:
        """conf_tm: the robot stops if no command arrives for `timeout_s` (whole seconds, rounded
        up, 1..255; 0 disables). Remembered and re-armed by `reconnect()`."""
        seconds = 0 if timeout_s <= 0 else math.ceil(timeout_s)
        if seconds > 255:
            raise CommandRangeError(
                f"watchdog timeout {timeout_s} s: the Scout takes at most 255 s"
            )
        st = await self._state_request(command("conf_tm", seconds))
        self._watchdog_s = seconds
        return st

    async def zero(self) -> ScoutState:
        """zr(): zero the robot's odometry (deadline `zero_timeout_s`)."""
        return await self._state_request(command("zr"), self.zero_timeout_s)

    async def define_pose(self, x_m: float, y_m: float, heading_rad: float) -> ScoutState:
        """dp then da: make the odometry read (x_m, y_m, heading_rad); heading sent as 0..3599."""
        await self._state_request(command("dp", m_to_tenth_inch(x_m), m_to_tenth_inch(y_m)))
        th = rad_to_tenth_degree(heading_rad % (2.0 * math.pi)) % 3600
        return await self._state_request(command("da", th, 0))

    async def turn(self, angle_rad: float) -> ScoutState:
        """Turn in place by `angle_rad` (counter-clockwise positive): pr(+a, -a) of the wheels.
        Returns at once with the state; use `wait_stopped` for the end of the motion."""
        await self._use_limits("turn")
        arc = m_to_tenth_inch(0.5 * self.track_width_m * angle_rad)
        return await self._state_request(command("pr", *self._wheels(arc, -arc), 0))

    async def drive(self, distance_m: float) -> ScoutState:
        """Drive straight by `distance_m` (negative: backwards): pr(d, d), both wheels."""
        await self._use_limits("drive")
        d = m_to_tenth_inch(distance_m)
        return await self._state_request(command("pr", d, d, 0))

    async def move_wheels(self, right_m: float, left_m: float) -> ScoutState:
        """pr of each wheel's own travel (m): a turn and a drive in one motion (a press-turn).
        Returns at once with the state, as `turn` and `drive` do."""
        right, left = m_to_tenth_inch(right_m), m_to_tenth_inch(left_m)
        return await self._state_request(command("pr", *self._wheels(right, left), 0))

    async def set_wheel_speeds(self, right_mps: float, left_mps: float) -> ScoutState:
        """sp of each wheel's own speed limit (m/s; at least 1/10 in/s, so no wheel is held).
        The turn and drive limits are no longer in force: the next `turn` or `drive` sends its
        own again."""
        return await self._per_wheel("sp", right_mps, left_mps)

    async def set_wheel_accels(self, right_mps2: float, left_mps2: float) -> ScoutState:
        """ac of each wheel's own acceleration limit (m/s^2; at least 1/10 in/s^2); as
        `set_wheel_speeds`."""
        return await self._per_wheel("ac", right_mps2, left_mps2)

    async def _per_wheel(self, name: str, right: float, left: float) -> ScoutState:
        self._active_limits = None
        ticks = (max(1, m_to_tenth_inch(abs(v))) for v in (right, left))
        return await self._state_request(command(name, *self._wheels(*ticks), 0))

    async def velocity(self, v_mps: float, omega_radps: float) -> ScoutState:
        """vm: drive at `v_mps` while turning at `omega_radps` until told otherwise (or the
        watchdog fires)."""
        half = 0.5 * self.track_width_m * omega_radps
        right, left = m_to_tenth_inch(v_mps + half), m_to_tenth_inch(v_mps - half)
        return await self._state_request(command("vm", *self._wheels(right, left), 0))

    async def stop(self) -> ScoutState:
        """st(): decelerate both wheels to rest and drop any unfinished motion."""
        return await self._state_request(command("st"))

    async def limp(self) -> ScoutState:
        """lp(): let the motors go limp (the robot can be pushed by hand)."""
        return await self._state_request(command("lp"))

    async def set_limits(
        self,
        speed_mps: float = defaults.SPEED_MPS,
        accel_mps2: float = defaults.ACCEL_MPS2,
        turn_speed_radps: float | None = None,
        turn_accel_radps2: float | None = None,
    ) -> ScoutState:
        """sp/ac: per-wheel speed (m/s) and acceleration (m/s^2) for pr motions (by default the
        limits a run drives with, `drivers/scout/defaults.py`). With `turn_speed_radps` /
        `turn_accel_radps2` the client sends the wheel limits they imply before each `turn` and
        switches back before each `drive` (only when they differ from what was last sent)."""
        if not (speed_mps > 0 and accel_mps2 > 0):
            raise CommandRangeError(
                f"speed {speed_mps} m/s and acceleration {accel_mps2} m/s^2 must be > 0"
            )
        self._drive_limits = (m_to_tenth_inch(speed_mps), m_to_tenth_inch(accel_mps2))
        self._turn_limits = None
        if turn_speed_radps is not None or turn_accel_radps2 is not None:
            half = 0.5 * self.track_width_m
            ts = turn_speed_radps * half if turn_speed_radps is not None else speed_mps
            ta = turn_accel_radps2 * half if turn_accel_radps2 is not None else accel_mps2
            self._turn_limits = (m_to_tenth_inch(ts), m_to_tenth_inch(ta))
        return await self._send_limits(self._drive_limits)

    async def _send_limits(self, limits: tuple[int, int]) -> ScoutState:
        speed, accel = limits
        await self._state_request(command("sp", speed, speed, 0))
        st = await self._state_request(command("ac", accel, accel, 0))
        self._active_limits = limits
        return st

    async def use_limits(self, kind: str) -> None:
        """Send the wheel limits of a "turn" or a "drive" now (if they are not the ones in force),
        so that the motion command itself goes out without them: `turn` and `drive` call it."""
        await self._use_limits(kind)

    async def _use_limits(self, kind: str) -> None:
        if self._drive_limits is None:  # set_limits was never called: the robot's own limits
            return
        turn = kind == "turn" and self._turn_limits is not None
        want = self._turn_limits if turn else self._drive_limits
        if want != self._active_limits:  # also after per-wheel limits (`set_wheel_speeds`)
            await self._send_limits(want)

    async def wait_stopped(self, timeout_s: float) -> ScoutState:
        """ws(1, 1, 0, t): wait until both wheels have finished their motion; returns the state
        sent when they did. Waits in slices shorter than the watchdog (so a firmware that counts
        the wait against it does not fire); raises `MotionTimeout` if still moving after
        `timeout_s`."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        cap = 255 if self._watchdog_s == 0 else max(1, self._watchdog_s - 1)
        state: ScoutState | None = None
        while True:
            remaining = deadline - loop.time()
            if remaining <= 0:
                raise MotionTimeout(f"{self.name}: still moving after {timeout_s:g} s", state)
            tmo = max(1, min(cap, math.ceil(remaining)))
            state = await self._state_request(
                command("ws", 1, 1, 0, tmo), tmo + self.reply_timeout_s
            )
            if not state.moving:
                return state

    # ----------------------------------------------------------------- short requests

    async def sonar_m(self) -> tuple[float, ...]:
        """get_sn(): the 16 sonar ranges in metres."""
        reply = await self.request(command("get_sn"))
        return tuple(s * INCH_M for s in reply.sonar_in)

    async def bumpers(self) -> int:
        """get_bp(): the 24-bit bumper vector."""
        return (await self.request(command("get_bp"))).bumpers
