"""Who may drive a robot: the admission rules of a simulated Scout's TCP listener and of
`micad scout-bridge` (docs/protocol.md, "Who may drive a robot").

* **Anyone may read and stop.** Any number of connections (up to `max_connections`) are served
  at once; the reads (gs, get_sn, get_rc, get_rv, get_ra, get_bp) and st are answered on every
  one of them (`ANYONE`).
* **Everything else is the holder's alone**: pr, vm, mv, sp, ac, lp, ws, dp, da, zr, conf_tm,
  conf_sn, conf_ser and any type the robot does not know. From anyone else such a frame is
  answered with the protocol's NAK (type 8) without reaching the robot, and logged.
* **Taking the robot.** A connection becomes the holder with its first holder-only command
  when the robot is free (no holder, no reservation), or by claiming it in the access
  handshake (drivers/scout/handshake.py), which grants a claim token. When the holder is still
  connected, a newcomer waits up to `grace_s` for it to go (a reconnecting controller often
  arrives before its old connection's end has been processed) before it is refused.
* **Reservation.** When a holder that was granted a claim token loses its link, the robot stays
  reserved for it for `reserve_s` (0: not at all, the robot is free at once): meanwhile a new
  connection may read and stop, and its holder-only commands and claims are refused, unless it
  proves it holds that token (HMAC over a fresh nonce). A plain holder (no handshake) gets no
  reservation: it could never prove who it is, so a reservation would only lock it out of its
  own robot. A holder that lets go (the RELEASE frame, sent by our client on close) gets none.
* **Secret.** With `secret` (the contents of the listener's token file), a connection may move
  the robot only after proving it knows the secret in the handshake; a plain client can then
  read and stop only.
* **A stop holds.** An st from another connection while the robot is held (or reserved for
  its holder) stops it and keeps it stopped: the holder's motion commands (pr, vm, mv) are
  then refused (NAK, logged) until a connection takes the robot afresh (a plain take, or a claim
  without the old token: a new session, `micad run --resume`). A holder that proves its token
  (its own reconnection) finds it still stopped. Without this an operator's `micad fleet stop`
  that lands between two motions would be undone by the next one.
* **Readers are paced**: their reads (not their st, not the holder's requests) get one slot per
  `read_interval_s` among all of them; a connection that piles up more than `MAX_QUEUED` frames
  unanswered is closed.

The listener-specific part is `serve(frame, connection)`: it returns the robot's reply bytes
(None: no reply). Each connection's frames are answered strictly one after another (as a
robot's firmware does), connections independently of each other, so a stop from one is never
held back behind another's pending ws.
"""

from __future__ import annotations

import asyncio
import logging
import secrets
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from drivers.scout import handshake as hs
from drivers.scout.errors import ProtocolError
from drivers.scout.protocol import (
    MV,
    PR,
    ST,
    VM,
    Frame,
    FrameParser,
    Nak,
    decode_command,
    frame_bytes,
)

log = logging.getLogger("micad.access")

#: What any connection may send (the rest is the holder's: see the module docstring).
ANYONE = frozenset({"gs", "get_sn", "get_rc", "get_rv", "get_ra", "get_bp", "st"})
DEFAULT_RESERVE_S = 10.0
RECONNECT_GRACE_S = hs.RECONNECT_GRACE_S
MAX_CONNECTIONS = 16
#: Readers (connections that do not hold the robot) share one pace: at most one of their reads
#: per this many seconds, all together, so a crowd of pollers cannot crowd out the holder's
#: heartbeat (a scout-bridge's serial line carries only ~80 state packets per second).
READ_INTERVAL_S = 0.005
#: A connection with more frames than this waiting for their answers is closed (a flood).
MAX_QUEUED = 64
#: The whole st frame (st has no payload, so its bytes never vary).
ST_FRAME = frame_bytes(ST)
NAK_FRAME = Nak().encode()
_WAIT = "wait"

Serve = Callable[[Frame, "Connection"], Awaitable[bytes | None]]


@dataclass(frozen=True)
class AccessRules:
    """A listener's settings: how long a robot whose holder's link dropped stays reserved for
    it (`reserve_s`, 0: not at all), and the secret motion needs (a token file's contents)."""

    reserve_s: float = DEFAULT_RESERVE_S
    secret: bytes | None = None


#: The commands that move the robot: refused to its holder while a stop from outside holds.
MOTION = frozenset({PR, VM, MV})


def anyone_may(frame: Frame) -> bool:
    """True for a read or st (a well-sized frame of a type in `ANYONE`)."""
    try:
        return decode_command(frame).name in ANYONE
    except ProtocolError:
        return False


def refusal(why: str) -> tuple[str, str]:
    """A refusal's kind (held, reserved, secret, stopped) and its sentence ("held by another
    ...")."""
    kind, _, rest = why.partition(": ")
    return kind, (rest if kind == "secret" else f"{kind} {rest}")


def _what(frame: Frame) -> str:
    try:
        return str(decode_command(frame))
    except ProtocolError:
        return f"a packet of type {frame.type}"


class RobotAccess:
    """The rules for one robot's listener. `factory` goes to `loop.create_server`.

    `on_holder_gone()` is called when the holder leaves (link lost or released; the bridge
    stops the base); `on_change()` whenever connections or the holder change. Counters:
    `refused` (holder-only commands NAKed and claims refused), `stops` (st from a connection
    while another holds the robot), `rejected` (connections over `max_connections`). `idle` is
    set while nobody holds the robot.
    """

    def __init__(
        self,
        name: str,
        serve: Serve,
        *,
        reserve_s: float = DEFAULT_RESERVE_S,
        secret: bytes | None = None,
        grace_s: float = RECONNECT_GRACE_S,
        max_connections: int = MAX_CONNECTIONS,
        read_interval_s: float = READ_INTERVAL_S,
        on_holder_gone: Callable[[], None] | None = None,
        on_change: Callable[[], None] | None = None,
    ):
        self.name, self.serve = name, serve
        self.reserve_s, self.secret, self.grace_s = float(reserve_s), secret, float(grace_s)
        self.max_connections, self.read_interval_s = max_connections, float(read_interval_s)
        self._next_read = 0.0
        self.on_holder_gone, self.on_change = on_holder_gone, on_change
        self.connections: list[Connection] = []
        self.holder: Connection | None = None
        self.token: str | None = None  # the holder's claim token (kept while reserved)
        self.reserved_until = 0.0
        self.idle = asyncio.Event()
        self.idle.set()
        self._changed = asyncio.Event()
        self.refused = self.stops = self.rejected = 0
        #: who stopped the robot while another held it (its peer): the holder may not move it
        #: until a connection takes it afresh (module docstring, "A stop holds")
        self.halted_by: str | None = None

    def factory(self) -> Connection:
        return Connection(self)

    # -- state ---------------------------------------------------------------------------------
    def reserved_s(self) -> float:
        """Seconds left of the reservation (0: none)."""
        if self.holder is not None or self.token is None:
            return 0.0
        left = self.reserved_until - time.monotonic()
        if left <= 0:
            self.token = None  # expired
            return 0.0
        return left

    def status(self) -> str:
        return "held" if self.holder is not None else "reserved" if self.reserved_s() else "free"

    def _set_holder(self, conn: Connection | None, token: str | None) -> None:
        self.holder, self.token, self.reserved_until = conn, token, 0.0
        if conn is None:
            self.idle.set()
        else:
            self.idle.clear()
        self._notify()

    def _notify(self) -> None:
        self._changed.set()
        self._changed = asyncio.Event()
        if self.on_change is not None:
            self.on_change()

    # -- decisions -----------------------------------------------------------------------------
    def _why_not(self, conn: Connection) -> str | None:
        if conn is self.holder:
            return None
        if self.secret is not None and not conn.authenticated:
            return "secret: moving this robot needs the secret of its token file"
        if self.holder is not None:
            return _WAIT
        left = self.reserved_s()
        if left:
            return f"reserved: for its holder, whose link dropped ({left:.1f} s left)"
        return None

    async def _wait_turn(self, conn: Connection) -> str | None:
        """None once `conn` may hold the robot, else why not (waiting up to `grace_s` for a
        holder that is still connected to go)."""
        deadline = time.monotonic() + self.grace_s
        while True:
            why = self._why_not(conn)
            if why != _WAIT:
                return why
            left = deadline - time.monotonic()
            if left <= 0:
                return f"held: by another controller ({self.holder.peer})"
            changed = self._changed
            try:
                async with asyncio.timeout(left):
                    await changed.wait()
            except TimeoutError:
                pass

    async def take(self, conn: Connection) -> str | None:
        """For a holder-only command: None when `conn` holds (or has just taken) the robot."""
        why = await self._wait_turn(conn)
        if why is None and conn is not self.holder:
            self._set_holder(conn, None)
            self.halted_by = None  # a new holder: a stop before it was not its
            log.info("%s: %s took the robot (plain protocol)", self.name, conn.peer)
        return why

    async def claim(self, conn: Connection, token_proof: str, secret_proof: str) -> str | None:
        """The handshake's CLAIM: None when granted (`self.token` is the holder's token)."""
        if self.secret is not None:
            if secret_proof == "-" or not hs.proof_matches(
                secret_proof, self.secret, conn.nonce, "secret"
            ):
                return "secret: the secret was not proved (a wrong token file, or none)"
            conn.authenticated = True
        if (
            token_proof != "-"
            and (self.holder is not None or self.reserved_s())
            and self.token is not None
            and hs.proof_matches(token_proof, bytes.fromhex(self.token), conn.nonce, "token")
        ):
            old = self.holder
            self._set_holder(conn, self.token)
            log.info(
                "%s: %s proved the claim token: the holder is back%s",
                self.name,
                conn.peer,
                f" (its old connection {old.peer} no longer holds)" if old is not None else "",
            )
            return None
        why = await self._wait_turn(conn)
        if why is None:
            self._set_holder(conn, secrets.token_hex(hs.TOKEN_BYTES))
            self.halted_by = None  # a new session: a stop before it was not its
            log.info("%s: %s claimed the robot", self.name, conn.peer)
        return why

    async def pace(self) -> None:
        """Wait for a reader's slot (see READ_INTERVAL_S)."""
        now = time.monotonic()
        slot = max(now, self._next_read)
        self._next_read = slot + self.read_interval_s
        if slot > now:
            await asyncio.sleep(slot - now)

    def check_secret(self, conn: Connection, secret_proof: str) -> str:
        """A READ's secret proof: ok (the connection may then move the robot too), wrong, open
        (no secret here), or - (none given)."""
        if self.secret is None:
            return "open"
        if secret_proof == "-":
            return "-"
        if hs.proof_matches(secret_proof, self.secret, conn.nonce, "secret"):
            conn.authenticated = True
            return "ok"
        log.warning("%s: %s proved a wrong secret", self.name, conn.peer)
        return "wrong"

    def refuse(self, conn: Connection, what: str, why: str) -> None:
        self.refused += 1
        log.warning("%s: refused %s from %s: %s", self.name, what, conn.peer, refusal(why)[1])

    # -- connections ---------------------------------------------------------------------------
    def opened(self, conn: Connection) -> bool:
        if len(self.connections) >= self.max_connections:
            self.rejected += 1
            log.warning(
                "%s: closed a connection from %s: %d connections already",
                self.name,
                conn.peer,
                len(self.connections),
            )
            return False
        self.connections.append(conn)
        self._notify()
        return True

    def release(self, conn: Connection) -> None:
        if conn is self.holder:
            log.info("%s: %s let the robot go", self.name, conn.peer)
            self._set_holder(None, None)
            if self.on_holder_gone is not None:
                self.on_holder_gone()

    def closed(self, conn: Connection) -> None:
        if conn in self.connections:
            self.connections.remove(conn)
        if conn is not self.holder:
            self._notify()
            return
        token = self.token if self.reserve_s > 0 and not conn.released else None
        self._set_holder(None, token)
        if token is not None:
            self.reserved_until = time.monotonic() + self.reserve_s
            log.warning(
                "%s: the holder's link dropped (%s): reserved for it for %g s",
                self.name,
                conn.peer,
                self.reserve_s,
            )
        if self.on_holder_gone is not None:
            self.on_holder_gone()


class Connection(asyncio.Protocol):
    """One TCP connection to a robot: the optional handshake at its head, then frames, each
    answered in turn under `RobotAccess`'s rules."""

    def __init__(self, access: RobotAccess):
        self.access = access
        self.transport: asyncio.Transport | None = None
        self.peer = "?"
        self.nonce = ""
        self.hello = False  # the handshake began (HELLO seen)
        self.authenticated = False  # proved the secret
        self.released = False  # sent RELEASE
        self._mode = "head"  # head: not yet known whether a handshake comes; line; frames
        self._buf = b""
        self._parser = FrameParser()
        self._items: asyncio.Queue | None = None
        self._task: asyncio.Task | None = None
        self.closed: asyncio.Future | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport
        peer = transport.get_extra_info("peername")
        self.peer = f"{peer[0]}:{peer[1]}" if isinstance(peer, tuple) else str(peer)
        loop = asyncio.get_running_loop()
        self.closed = loop.create_future()
        self._items = asyncio.Queue()
        if not self.access.opened(self):
            transport.close()
            return
        self._task = loop.create_task(self._serve())

    # -- bytes in ------------------------------------------------------------------------------
    def data_received(self, data: bytes) -> None:
        if self._task is None:
            return
        if self._mode == "head":
            head = self._buf + data
            n = min(len(head), len(hs.MAGIC))
            if head[:n] == hs.MAGIC[:n]:
                if n < len(hs.MAGIC):
                    self._buf = head
                    return
                self._mode, self._buf = "line", b""
                self._lines(head)
                return
            self._mode, self._buf, data = "frames", b"", head
        if self._mode == "line":
            self._lines(data)
        else:
            self._frames(data)

    def _lines(self, data: bytes) -> None:
        buf = self._buf + data
        while self._mode == "line":
            i = buf.find(b"\n")
            if i < 0:
                if len(buf) >= hs.MAX_LINE:
                    self._bad(f"a handshake line longer than {hs.MAX_LINE} bytes")
                    return
                self._buf = buf
                return
            raw, buf = buf[: i + 1], buf[i + 1 :]
            try:
                words = hs.parse_line(raw)
            except ProtocolError as exc:
                self._bad(str(exc))
                return
            if not self.hello and words == ["HELLO"]:
                self.hello = True
                self._items.put_nowait(("hello",))
            elif self.hello and words[0] == "READ" and len(words) == 2:
                self._mode = "frames"
                self._items.put_nowait(("read", words[1]))
            elif self.hello and words[0] == "CLAIM" and len(words) == 3:
                self._mode = "frames"
                self._items.put_nowait(("claim", words[1], words[2]))
            else:
                self._bad(f"unexpected handshake line {' '.join(words)[:60]!r}")
                return
        self._buf = b""
        if buf:
            self._frames(buf)

    def _bad(self, why: str) -> None:
        log.warning("%s: closed %s: bad access handshake: %s", self.access.name, self.peer, why)
        self._mode = "closed"
        self.transport.close()

    def _frames(self, data: bytes) -> None:
        self._parser.feed(data)
        while True:
            try:
                frame = self._parser.next_frame()
            except ProtocolError as exc:
                log.info("%s: dropped garbage from %s: %s", self.access.name, self.peer, exc)
                continue
            if frame is None:
                return
            if self.hello and frame.type == hs.RELEASE and not frame.payload:
                self.released = True  # seen now: a link that ends right after keeps no reservation
            if self._items.qsize() >= MAX_QUEUED:
                log.warning(
                    "%s: closed %s: over %d frames waiting for answers",
                    self.access.name,
                    self.peer,
                    MAX_QUEUED,
                )
                self.transport.close()
                return
            self._items.put_nowait(("frame", frame))

    # -- answers -------------------------------------------------------------------------------
    async def _serve(self) -> None:
        a = self.access
        while True:
            item = await self._items.get()
            if item[0] == "hello":
                self.nonce = secrets.token_hex(hs.NONCE_BYTES)
                auth = "open" if a.secret is None else "secret"
                self.write(hs.line("CHALLENGE", self.nonce, a.status(), auth))
            elif item[0] == "read":
                self.write(hs.line("READING", a.check_secret(self, item[1])))
            elif item[0] == "claim":
                why = await a.claim(self, item[1], item[2])
                if why is None:
                    self.write(hs.line("GRANTED", a.token))
                else:
                    a.refuse(self, "a claim", why)
                    self.write(hs.line("REFUSED", *refusal(why)))
            else:
                reply = await self._answer(item[1])
                if reply is not None:
                    self.write(reply)

    async def _answer(self, frame: Frame) -> bytes | None:
        a = self.access
        if self.hello and frame.type == hs.RELEASE and not frame.payload:
            a.release(self)
            return None
        if not anyone_may(frame):
            why = await a.take(self)
            if why is None and a.halted_by is not None and frame.type in MOTION:
                why = (
                    f"stopped: by a stop from {a.halted_by}, which holds until a new session "
                    "takes the robot"
                )
            if why is not None:
                a.refuse(self, _what(frame), why)
                return NAK_FRAME
        elif frame.type == ST and a.holder is not self and (a.holder or a.reserved_s()):
            a.stops += 1
            a.halted_by = self.peer
            held = "its holder's link is down" if a.holder is None else f"{a.holder.peer} holds it"
            log.warning(
                "%s: stop from %s while %s: motion refused until a new session takes the robot",
                a.name,
                self.peer,
                held,
            )
        return await a.serve(frame, self)

    def write(self, data: bytes) -> None:
        if self.transport is not None and not self.transport.is_closing():
            self.transport.write(data)

    def eof_received(self):
        return False  # close our side too

    def connection_lost(self, exc) -> None:
        if self._task is not None:
            self._task.cancel()
        self.access.closed(self)
        if self.closed is not None and not self.closed.done():
            self.closed.set_result(None)

    def abort(self) -> None:
        """Cut the connection from the robot's side (fault injection for tests)."""
        if self.transport is not None:
            self.transport.abort()
