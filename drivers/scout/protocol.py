"""The Nomadic direct ("Ndirect") protocol as a Scout speaks it: bytes <-> typed values.

Both directions live here, so the client (`drivers/scout/client.py`) and the simulated robot
(`drivers/sim/scout.py`) share one codec: commands are encoded by the client and decoded by the
robot; replies are encoded by the robot and decoded by the client. The facts it follows are
those of Nomadic's own client library; `docs/protocol.md` says how and explains the choices.

Frame: ``01 | N lo | N hi | type | payload (N-2 bytes) | checksum | 5C`` where N counts type,
payload and checksum, and the checksum is the sum of every byte before it, mod 256.

Integers: "s16" is sign-magnitude little-endian (bit 15 is the sign); "u16" is little-endian of
the absolute value (as Ndirect sends ac/sp); "u8" a byte. Where Ndirect silently garbles an
argument that does not fit (40000 as s16, 1000 as u8), the encoder here raises
`CommandRangeError` instead. Units on the wire: 1/10 inch, 1/10 degree, seconds; converters to
metres and radians are at the bottom, and nothing else in the project uses those units.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from drivers.scout.errors import CommandRangeError, ProtocolError

START_BYTE = 0x01
END_BYTE = 0x5C
#: Longest frame (in N) the stream parser accepts: a Scout's longest packet, the state
#: packet, has N = 44; anything claiming more than this is taken for garbage.
MAX_FRAME_N = 64

# Packet types (= command opcodes; a reply carries the type of the command it answers).
AC, SP, PR, VM, GS, NAK, ST, LP, DP, ZR = 1, 2, 3, 5, 7, 8, 9, 10, 12, 13
CONF_SN, CONF_TM, GET_SN, GET_RC, GET_RV, GET_RA, GET_BP = 15, 18, 20, 21, 22, 23, 27
DA, WS, CONF_SER, MV = 30, 31, 35, 43

# mv() axis modes.
MV_IGNORE, MV_VM, MV_PR, MV_LP, MV_AC, MV_SP, MV_PA, MV_TQ, MV_MT = range(9)

#: Reply types Ndirect decodes as a full state packet.
STATE_REPLY_TYPES = frozenset(
    {1, 2, 3, 4, 5, 6, 7, 9, 10, 11, 12, 13, 14, 15, 17, 18, 26, 28, 30, 31, 35, 43}
)
#: Reply types Ndirect knows but only an N200 sends (compass score, IR, compass, laser, special).
N200_REPLY_TYPES = {
    16: "compass calibration",
    19: "infrared",
    24: "compass",
    25: "laser",
    29: "laser segments",
    128: "special request",
}


# ---------------------------------------------------------------------------------- integers


def encode_s16(value: int, what: str = "value") -> bytes:
    """Sign-magnitude 16-bit, little-endian; |value| must be <= 32767."""
    v = int(value)
    mag = abs(v)
    if mag > 0x7FFF:
        raise CommandRangeError(
            f"{what} = {v} does not fit a sign-magnitude 16-bit integer (|v| <= 32767)"
        )
    return bytes((mag & 0xFF, (mag >> 8) | (0x80 if v < 0 else 0)))


def decode_s16(lo: int, hi: int) -> int:
    """Inverse of `encode_s16`; ``00 80`` is 0 (negative zero)."""
    if hi > 127:
        return -(256 * (hi - 128) + lo)
    return 256 * hi + lo


def encode_u16(value: int, what: str = "value") -> bytes:
    """Little-endian 16-bit of the absolute value (Ndirect sends ac(300, -300, 0) as 300, 300)."""
    mag = abs(int(value))
    if mag > 0xFFFF:
        raise CommandRangeError(
            f"{what} = {int(value)} does not fit an unsigned 16-bit integer (<= 65535)"
        )
    return bytes((mag & 0xFF, mag >> 8))


def encode_u8(value: int, what: str = "value") -> bytes:
    v = int(value)
    if not 0 <= v <= 0xFF:
        raise CommandRangeError(f"{what} = {v} does not fit a byte (0..255)")
    return bytes((v,))


_KIND_SIZE = {"u8": 1, "u16": 2, "s16": 2}


def _encode_field(kind: str, value: int, what: str) -> bytes:
    if kind == "s16":
        return encode_s16(value, what)
    if kind == "u16":
        return encode_u16(value, what)
    return encode_u8(value, what)


def _decode_field(kind: str, data: bytes, i: int) -> int:
    if kind == "s16":
        return decode_s16(data[i], data[i + 1])
    if kind == "u16":
        return data[i] | (data[i + 1] << 8)
    return data[i]


# ----------------------------------------------------------------------------------- framing


@dataclass(frozen=True)
class Frame:
    """One well-framed packet: its type byte, payload, and where its start byte was in the stream."""

    type: int
    payload: bytes
    offset: int = 0

    @property
    def n(self) -> int:
        """The length field N (type + payload + checksum)."""
        return len(self.payload) + 2


def frame_bytes(packet_type: int, payload: bytes = b"") -> bytes:
    """Frame a packet: start, N, type, payload, checksum, end."""
    n = len(payload) + 2
    if n > 0xFFFF:
        raise CommandRangeError(f"payload of {len(payload)} bytes is too long for one frame")
    head = bytes((START_BYTE, n & 0xFF, n >> 8, packet_type)) + payload
    return head + bytes((sum(head) & 0xFF, END_BYTE))


def parse_frame(data: bytes) -> Frame:
    """Exactly one frame in `data`, else `ProtocolError` (a convenience over `FrameParser`)."""
    parser = FrameParser(max_n=max(MAX_FRAME_N, len(data)))
    parser.feed(data)
    frame = parser.next_frame(eof=True)
    if frame is None:
        raise ProtocolError("no frame", 0)
    if parser.pending:
        raise ProtocolError(f"{parser.pending} bytes after the frame", frame.n + 4)
    return frame


class FrameParser:
    """Incremental, resynchronising frame parser for a byte stream.

    `feed(data)` appends; `next_frame()` returns the next complete `Frame`, None when more bytes
    are needed, or raises `ProtocolError` (offset = position in the whole stream) after having
    discarded the offending bytes, so the caller just calls it again to go on. Garbage before a
    start byte is dropped in one piece; a frame with an impossible length, a wrong checksum or a
    wrong end byte loses only its start byte, and scanning resumes right after it, so a real frame
    hidden behind a false start is still found. The buffer never holds more than one frame's
    worth (N <= `max_n`) of undecided bytes beyond what was last fed.
    """

    def __init__(self, max_n: int = MAX_FRAME_N):
        self.max_n = max_n
        self._buf = bytearray()
        self._pos = 0  # index in _buf of the first undecided byte
        self._base = 0  # stream offset of _buf[0]

    @property
    def pending(self) -> int:
        """Bytes received but not yet decided (part of an incomplete frame, or not yet parsed)."""
        return len(self._buf) - self._pos

    @property
    def offset(self) -> int:
        """Stream offset of the next undecided byte."""
        return self._base + self._pos

    def feed(self, data: bytes) -> None:
        if self._pos > 4096:  # compact now and then instead of deleting from the front each time
            del self._buf[: self._pos]
            self._base += self._pos
            self._pos = 0
        self._buf += data

    def _drop(self, n: int) -> int:
        at = self.offset
        self._pos += n
        return at

    def next_frame(self, eof: bool = False) -> Frame | None:
        """The next frame, or None if more bytes are needed. With `eof` (no more bytes are coming,
        e.g. a reply deadline passed), an incomplete frame counts as garbage: its start byte is
        dropped with a `ProtocolError`, so what follows it can still be parsed."""
        buf, p = self._buf, self._pos
        avail = len(buf) - p
        if avail == 0:
            return None
        if buf[p] != START_BYTE:
            i = buf.find(START_BYTE, p)
            n = (len(buf) if i < 0 else i) - p
            first = buf[p]
            at = self._drop(n)
            raise ProtocolError(
                f"{n} byte(s) of garbage (first 0x{first:02X}) where a start byte 0x01 was expected",
                at,
            )
        if avail < 3:
            if eof:
                raise ProtocolError("stream ended inside a frame header", self._drop(1))
            return None
        n = buf[p + 1] | (buf[p + 2] << 8)
        if n < 2 or n > self.max_n:
            at = self._drop(1)
            raise ProtocolError(
                f"length N = {n} is not in 2..{self.max_n}; skipping the start byte", at
            )
        total = n + 4
        if avail < total:
            if eof:
                raise ProtocolError(
                    f"stream ended inside a frame of N = {n} ({avail} of {total} bytes)",
                    self._drop(1),
                )
            return None
        checksum = sum(buf[p : p + n + 2]) & 0xFF
        if buf[p + n + 2] != checksum:
            got = buf[p + n + 2]
            at = self._drop(1)
            raise ProtocolError(
                f"checksum 0x{got:02X}, expected 0x{checksum:02X}, in frame at byte {at}",
                at + n + 2,
            )
        if buf[p + n + 3] != END_BYTE:
            got = buf[p + n + 3]
            at = self._drop(1)
            raise ProtocolError(
                f"end byte 0x{got:02X}, expected 0x5C, in frame at byte {at}", at + n + 3
            )
        frame = Frame(buf[p + 3], bytes(buf[p + 4 : p + n + 2]), self.offset)
        self._pos += total
        return frame


# ---------------------------------------------------------------------------------- commands


@dataclass(frozen=True)
class CommandSpec:
    """A command a Scout accepts: its type, payload fields (name, kind) and the reply it gets."""

    name: str
    type: int
    fields: tuple[tuple[str, str], ...]
    reply: str = "state"  # state | sonar | configuration | velocity | bumper | ra

    @property
    def payload_size(self) -> int:
        return sum(_KIND_SIZE[k] for _, k in self.fields)


def _triple(kind: str) -> tuple[tuple[str, str], ...]:
    return (("t", kind), ("s", kind), ("r", kind))


COMMANDS: dict[str, CommandSpec] = {
    s.name: s
    for s in (
        CommandSpec("ac", AC, _triple("u16")),
        CommandSpec("sp", SP, _triple("u16")),
        CommandSpec("pr", PR, _triple("s16")),
        CommandSpec("vm", VM, _triple("s16")),
        CommandSpec("gs", GS, ()),
        CommandSpec("st", ST, ()),
        CommandSpec("lp", LP, ()),
        CommandSpec("dp", DP, (("x", "s16"), ("y", "s16"))),
        CommandSpec("zr", ZR, ()),
        CommandSpec(
            "conf_sn", CONF_SN, (("rate", "u8"),) + tuple((f"order{i}", "u8") for i in range(16))
        ),
        CommandSpec("conf_tm", CONF_TM, (("timeout", "u8"),)),
        CommandSpec("get_sn", GET_SN, (), reply="sonar"),
        CommandSpec("get_rc", GET_RC, (), reply="configuration"),
        CommandSpec("get_rv", GET_RV, (), reply="velocity"),
        CommandSpec("get_ra", GET_RA, (), reply="ra"),
        CommandSpec("get_bp", GET_BP, (), reply="bumper"),
        CommandSpec("da", DA, (("th", "s16"), ("tu", "s16"))),
        CommandSpec("ws", WS, (("t", "u8"), ("s", "u8"), ("r", "u8"), ("timeout", "u8"))),
        CommandSpec("conf_ser", CONF_SER, (("port", "u8"), ("baud", "u16"))),
        CommandSpec(
            "mv",
            MV,
            (
                ("t_mode", "u16"),
                ("t", "s16"),
                ("s_mode", "u16"),
                ("s", "s16"),
                ("r_mode", "u16"),
                ("r", "s16"),
            ),
        ),
    )
}
COMMANDS_BY_TYPE: dict[int, CommandSpec] = {s.type: s for s in COMMANDS.values()}


@dataclass(frozen=True)
class Command:
    """A command with its integer arguments in wire units (1/10 in, 1/10 deg, s)."""

    name: str
    args: tuple[int, ...] = ()

    @property
    def spec(self) -> CommandSpec:
        return COMMANDS[self.name]

    @property
    def type(self) -> int:
        return self.spec.type

    def encode(self) -> bytes:
        spec = self.spec
        if len(self.args) != len(spec.fields):
            raise CommandRangeError(
                f"{self.name} takes {len(spec.fields)} arguments, got {len(self.args)}"
            )
        args = self.args
        if self.name == "ws":  # Ndirect caps each axis flag at 1
            args = tuple(min(int(a), 1) for a in args[:3]) + args[3:]
        payload = b"".join(
            _encode_field(kind, v, f"{self.name} {fname}")
            for (fname, kind), v in zip(spec.fields, args)
        )
        return frame_bytes(spec.type, payload)

    def __str__(self) -> str:
        return f"{self.name}({', '.join(str(a) for a in self.args)})"


def command(name: str, *args: int) -> Command:
    """Build a command by name, checking the argument count: ``command("vm", 100, -50, 0)``."""
    spec = COMMANDS.get(name)
    if spec is None:
        raise CommandRangeError(
            f"unknown Scout command {name!r}; expected one of {sorted(COMMANDS)}"
        )
    if len(args) != len(spec.fields):
        raise CommandRangeError(
            f"{name} takes {len(spec.fields)} arguments "
            f"({', '.join(f for f, _ in spec.fields) or 'none'}), got {len(args)}"
        )
    return Command(name, tuple(int(a) for a in args))


def decode_command(frame: Frame) -> Command:
    """The command a frame carries (robot side); `ProtocolError` for an unknown type or a payload
    of the wrong size (a robot answers those with NAK)."""
    spec = COMMANDS_BY_TYPE.get(frame.type)
    if spec is None:
        raise ProtocolError(
            f"packet type {frame.type} is not a command a Scout accepts", frame.offset + 3
        )
    if len(frame.payload) != spec.payload_size:
        raise ProtocolError(
            f"{spec.name} needs N = {spec.payload_size + 2}, got N = {frame.n}", frame.offset + 1
        )
    args, i = [], 0
    for _, kind in spec.fields:
        args.append(_decode_field(kind, frame.payload, i))
        i += _KIND_SIZE[kind]
    return Command(spec.name, tuple(args))


# ----------------------------------------------------------------------------------- replies


def _time_bytes(time_ms: int) -> bytes:
    return struct.pack("<I", int(time_ms) & 0xFFFFFFFF)


def _bumper_bytes(bumpers: int) -> bytes:
    b = int(bumpers) & 0xFFFFFF
    return bytes((b & 0xFF, (b >> 8) & 0xFF, b >> 16))  # Scout: least significant byte first


def _bumper_value(data: bytes, i: int) -> int:
    return data[i] | (data[i + 1] << 8) | (data[i + 2] << 16)


def _sonar_bytes(sonar_in: tuple[int, ...]) -> bytes:
    if len(sonar_in) != 16:
        raise CommandRangeError(f"expected 16 sonar ranges, got {len(sonar_in)}")
    return bytes(max(0, min(255, int(s))) for s in sonar_in)


@dataclass(frozen=True)
class StatePacket:
    """The Scout's 48-byte state packet (N = 44), in wire units.

    Sonar in whole inches; x, y in 1/10 in; steer (heading) and turret in 1/10 deg; vtrans in
    1/10 in/s; vsteer in 1/10 deg/s; compass raw; motor the motor status byte; time_ms the
    robot clock; cpu_raw / motor_raw the raw voltage bytes. `type` is the command it answers.
    """

    type: int = GS
    sonar_in: tuple[int, ...] = (255,) * 16
    bumpers: int = 0
    x: int = 0
    y: int = 0
    steer: int = 0
    turret: int = 0
    vtrans: int = 0
    vsteer: int = 0
    vturret: int = 0
    compass: int = 0
    motor: int = 0
    time_ms: int = 0
    cpu_raw: int = 0
    motor_raw: int = 0

    N = 44

    def encode(self) -> bytes:
        if self.type not in STATE_REPLY_TYPES:
            raise CommandRangeError(f"type {self.type} does not answer with a state packet")
        words = (
            self.x,
            self.y,
            self.steer,
            self.turret,
            self.vtrans,
            self.vsteer,
            self.vturret,
            self.compass,
        )
        names = ("x", "y", "steer", "turret", "vtrans", "vsteer", "vturret", "compass")
        payload = (
            _sonar_bytes(self.sonar_in)
            + _bumper_bytes(self.bumpers)
            + b"".join(encode_s16(w, f"state {n}") for w, n in zip(words, names))
            + encode_u8(self.motor, "motor status")
            + _time_bytes(self.time_ms)
            + encode_u8(self.cpu_raw, "cpu voltage")
            + encode_u8(self.motor_raw, "motor voltage")
        )
        return frame_bytes(self.type, payload)

    @classmethod
    def decode(cls, frame: Frame) -> StatePacket:
        _expect_n(frame, cls.N, "state packet")
        d = frame.payload
        w = [decode_s16(d[i], d[i + 1]) for i in range(19, 35, 2)]
        return cls(
            type=frame.type,
            sonar_in=tuple(d[0:16]),
            bumpers=_bumper_value(d, 16),
            x=w[0],
            y=w[1],
            steer=w[2],
            turret=w[3],
            vtrans=w[4],
            vsteer=w[5],
            vturret=w[6],
            compass=w[7],
            motor=d[35],
            time_ms=struct.unpack_from("<I", d, 36)[0],
            cpu_raw=d[40],
            motor_raw=d[41],
        )


@dataclass(frozen=True)
class SonarReply:
    """get_sn's reply (type 20, N = 22): 16 ranges in inches and the robot clock."""

    sonar_in: tuple[int, ...]
    time_ms: int = 0
    N = 22

    def encode(self) -> bytes:
        return frame_bytes(GET_SN, _sonar_bytes(self.sonar_in) + _time_bytes(self.time_ms))

    @classmethod
    def decode(cls, frame: Frame) -> SonarReply:
        _expect_n(frame, cls.N, "sonar reply")
        return cls(tuple(frame.payload[:16]), struct.unpack_from("<I", frame.payload, 16)[0])


@dataclass(frozen=True)
class ConfigurationReply:
    """get_rc's reply (type 21, N = 10): x, y (1/10 in), steer, turret (1/10 deg)."""

    x: int
    y: int
    steer: int
    turret: int
    N = 10

    def encode(self) -> bytes:
        return frame_bytes(
            GET_RC, b"".join(encode_s16(v) for v in (self.x, self.y, self.steer, self.turret))
        )

    @classmethod
    def decode(cls, frame: Frame) -> ConfigurationReply:
        _expect_n(frame, cls.N, "configuration reply")
        d = frame.payload
        return cls(*(decode_s16(d[i], d[i + 1]) for i in range(0, 8, 2)))


@dataclass(frozen=True)
class VelocityReply:
    """get_rv's reply (type 22, N = 8): vtrans (1/10 in/s), vsteer, vturret (1/10 deg/s)."""

    vtrans: int
    vsteer: int
    vturret: int
    N = 8

    def encode(self) -> bytes:
        return frame_bytes(
            GET_RV, b"".join(encode_s16(v) for v in (self.vtrans, self.vsteer, self.vturret))
        )

    @classmethod
    def decode(cls, frame: Frame) -> VelocityReply:
        _expect_n(frame, cls.N, "velocity reply")
        d = frame.payload
        return cls(*(decode_s16(d[i], d[i + 1]) for i in range(0, 6, 2)))


@dataclass(frozen=True)
class BumperReply:
    """get_bp's reply (type 27, N = 9): the 24-bit bumper vector and the robot clock."""

    bumpers: int
    time_ms: int = 0
    N = 9

    def encode(self) -> bytes:
        return frame_bytes(GET_BP, _bumper_bytes(self.bumpers) + _time_bytes(self.time_ms))

    @classmethod
    def decode(cls, frame: Frame) -> BumperReply:
        _expect_n(frame, cls.N, "bumper reply")
        return cls(_bumper_value(frame.payload, 0), struct.unpack_from("<I", frame.payload, 3)[0])


@dataclass(frozen=True)
class RaReply:
    """get_ra's reply (type 23); Ndirect ignores the body, so any N >= 2 is accepted."""

    body: bytes = b""

    def encode(self) -> bytes:
        return frame_bytes(GET_RA, self.body)

    @classmethod
    def decode(cls, frame: Frame) -> RaReply:
        return cls(frame.payload)


@dataclass(frozen=True)
class Nak:
    """Type 8: the robot did not accept the command. The body (normally empty) is ignored."""

    def encode(self) -> bytes:
        return frame_bytes(NAK)

    @classmethod
    def decode(cls, frame: Frame) -> Nak:
        return cls()


Reply = StatePacket | SonarReply | ConfigurationReply | VelocityReply | BumperReply | RaReply | Nak

_SHORT_REPLIES = {
    GET_SN: SonarReply,
    GET_RC: ConfigurationReply,
    GET_RV: VelocityReply,
    GET_RA: RaReply,
    GET_BP: BumperReply,
    NAK: Nak,
}
#: Reply type a command's spec.reply names (for state replies the command's own type).
REPLY_TYPE_OF_KIND = {
    "sonar": GET_SN,
    "configuration": GET_RC,
    "velocity": GET_RV,
    "ra": GET_RA,
    "bumper": GET_BP,
}


def _expect_n(frame: Frame, n: int, what: str) -> None:
    if frame.n != n:  # Ndirect would read the missing fields from stale memory; we refuse
        raise ProtocolError(
            f"{what} of type {frame.type} needs N = {n}, got N = {frame.n}", frame.offset + 1
        )


def decode_reply(frame: Frame) -> Reply:
    """Decode a reply by its own type byte, as Ndirect does, but check its length."""
    if frame.type in STATE_REPLY_TYPES:
        return StatePacket.decode(frame)
    cls = _SHORT_REPLIES.get(frame.type)
    if cls is not None:
        return cls.decode(frame)
    if frame.type in N200_REPLY_TYPES:
        raise ProtocolError(
            f"reply type {frame.type} ({N200_REPLY_TYPES[frame.type]}) is not sent by a Scout",
            frame.offset + 3,
        )
    raise ProtocolError(f"invalid robot response: packet type {frame.type}", frame.offset + 3)


def expected_reply_type(cmd: Command) -> int:
    """The packet type a Scout answers `cmd` with (NAK aside)."""
    kind = cmd.spec.reply
    return cmd.type if kind == "state" else REPLY_TYPE_OF_KIND[kind]


# --------------------------------------------------------------------- units at the boundary

TENTH_INCH_M = 0.00254
TENTH_DEGREE_RAD = math.pi / 1800.0
INCH_M = 0.0254
#: Nomadic's ROTATION_CONSTANT: wheel travel per degree of turn in place (inches).
ROTATION_CONSTANT_IN_PER_DEG = 0.118597
#: The wheel track it implies: 2 * 0.118597 in/deg * 180/pi deg/rad = 13.590 in = 0.34519 m.
NOMADIC_TRACK_WIDTH_M = 2.0 * ROTATION_CONSTANT_IN_PER_DEG * (180.0 / math.pi) * INCH_M
CPU_VOLTS_RANGE = 12.0
MOTOR_VOLTS_RANGE = 12.85


def m_to_tenth_inch(m: float) -> int:
    return int(round(m / TENTH_INCH_M))


def tenth_inch_to_m(v: int) -> float:
    return v * TENTH_INCH_M


def rad_to_tenth_degree(rad: float) -> int:
    return int(round(rad / TENTH_DEGREE_RAD))


def tenth_degree_to_rad(v: int) -> float:
    return v * TENTH_DEGREE_RAD


def volts_from_raw(raw: int, volts_range: float) -> float:
    """Ndirect's voltage formula: (2 + 3 raw/255) * range/5."""
    return (2.0 + 3.0 * raw / 255.0) * volts_range / 5.0
