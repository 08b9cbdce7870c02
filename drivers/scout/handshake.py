"""The optional access handshake between our client and our listeners (docs/protocol.md).

A connection to a simulated Scout or to `micad scout-bridge` may begin with a few ASCII lines
before the Ndirect packets; a plain-protocol client (Nomadic's Ndirect) never sends them and
never sees them. Every line starts with `MAGIC` and ends with a newline:

    client: MICAD-ACCESS/1 HELLO
    robot:  MICAD-ACCESS/1 CHALLENGE <nonce: 64 hex> <free|held|reserved> <open|secret>
    client: MICAD-ACCESS/1 READ <secret proof|->                  (only looking)
        or  MICAD-ACCESS/1 CLAIM <token proof|-> <secret proof|->  (taking the robot)
    robot:  MICAD-ACCESS/1 READING <ok|wrong|open|->              (the secret proof: right,
                                                                   wrong, no secret here, none)
        or  MICAD-ACCESS/1 GRANTED <token: 32 hex> | REFUSED <kind> <reason ...>

(`kind`: held, reserved or secret)

then packets, both ways. Why it can never be mistaken for the protocol: every Ndirect stream
begins with the start byte 0x01, and the listener takes a connection for a handshake only when
its very first bytes are `MAGIC` ("M" is 0x4D); the lines contain no 0x01 byte at all, so a
listener that does not know them drops them as garbage before any frame.

Proofs are HMAC-SHA256 over the robot's fresh nonce, never the secret or the token itself:
`proof(key, nonce, label)` with label "token" (key: the claim token the robot granted before,
presented on reconnect) or "secret" (key: the token file's contents). Compared with
`hmac.compare_digest`.

`RELEASE` is a frame type (no payload, no reply) that only a connection which did the
handshake may send, when it lets the robot go for good (`ScoutClient.close`), so no
reservation is kept for it.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, replace
from pathlib import Path

from drivers.scout.errors import (
    ProtocolError,
    ReplyTimeout,
    RobotHeld,
    SecretRefused,
    SettingsError,
)

MAGIC = b"MICAD-ACCESS/1 "
#: Longest handshake line (bytes, newline included); a longer one is not a handshake.
MAX_LINE = 256
NONCE_BYTES = 32
TOKEN_BYTES = 16
#: How long a listener lets a claim (or a motion command) wait for a holder that is still
#: connected to go: a reconnecting controller often arrives before its old connection's end
#: has been processed.
RECONNECT_GRACE_S = 0.5
#: Frame type of the release (not an Ndirect type; only valid after a handshake).
RELEASE = 0xA0
ROBOT_STATES = ("free", "held", "reserved")
AUTH_MODES = ("open", "secret")
#: A token file: at least this many characters of secret, at most this many bytes in all.
MIN_SECRET_CHARS = 16
MAX_TOKEN_FILE_BYTES = 4096


def line(*words: str) -> bytes:
    """One handshake line: MAGIC, the words, a newline."""
    return MAGIC + " ".join(words).encode("ascii") + b"\n"


def parse_line(raw: bytes) -> list[str]:
    """The words of one handshake line (MAGIC and newline stripped); ProtocolError otherwise."""
    if not raw.startswith(MAGIC) or not raw.endswith(b"\n") or len(raw) > MAX_LINE:
        raise ProtocolError(f"not an access handshake line: {raw[:40]!r}", 0)
    body = raw[len(MAGIC) : -1]
    if not body or any(b < 0x20 or b > 0x7E for b in body):
        raise ProtocolError(
            f"access handshake line with no words or non-ASCII bytes: {raw[:40]!r}", 0
        )
    return body.decode("ascii").split(" ")


def is_hex(text: str, n_bytes: int) -> bool:
    return len(text) == 2 * n_bytes and all(c in "0123456789abcdef" for c in text)


def proof(key: bytes, nonce_hex: str, label: str) -> str:
    """HMAC-SHA256 of the nonce under `key`, as hex; `label` ("token" or "secret") keeps the two
    proofs apart."""
    msg = f"micad-access/1 {label} ".encode("ascii") + bytes.fromhex(nonce_hex)
    return hmac.new(key, msg, hashlib.sha256).hexdigest()


def proof_matches(given: str, key: bytes, nonce_hex: str, label: str) -> bool:
    return hmac.compare_digest(given.encode("ascii"), proof(key, nonce_hex, label).encode("ascii"))


@dataclass(frozen=True)
class AccessRequest:
    """What a client asks of the handshake: `claim` the robot (take it; the claim token is kept
    and proved on reconnect), or only `look` (is it free, held or reserved?); `token_file`: the
    file whose secret is proved (a bridge started with --token-file). Neither claim nor look:
    no handshake, the plain protocol."""

    claim: bool = False
    look: bool = False
    token_file: str | os.PathLike | None = None

    @property
    def wanted(self) -> bool:
        return self.claim or self.look


@dataclass(frozen=True)
class AccessStatus:
    """What a listener said in its CHALLENGE: `robot` is free, held (a controller has it) or
    reserved (its holder's link dropped; kept for it); `auth` is open or secret (motion needs
    the token file's secret); after a READ with a secret proof, `secret` is its verdict (ok,
    wrong, or open: the listener has no secret)."""

    robot: str
    auth: str
    nonce: str
    secret: str = "-"


def parse_challenge(words: list[str]) -> AccessStatus:
    if (
        len(words) != 4
        or words[0] != "CHALLENGE"
        or not is_hex(words[1], NONCE_BYTES)
        or words[2] not in ROBOT_STATES
        or words[3] not in AUTH_MODES
    ):
        raise ProtocolError(f"malformed access challenge: {' '.join(words)[:80]!r}", 0)
    return AccessStatus(robot=words[2], auth=words[3], nonce=words[1])


def read_token_file(path: str | os.PathLike) -> bytes:
    """The secret in a token file: its contents without surrounding whitespace. SettingsError
    (one line, naming the file) for a file that is missing, not a regular file, readable or
    writable by group or others (`chmod 600`), larger than MAX_TOKEN_FILE_BYTES or shorter than
    MIN_SECRET_CHARS."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)  # a FIFO must not hang the open
    except OSError as exc:
        raise SettingsError(f"{p}: cannot read the token file ({exc.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise SettingsError(f"{p}: the token file is not a regular file")
        if st.st_mode & 0o077:
            raise SettingsError(
                f"{p}: the token file is open to group or others (mode "
                f"{stat.S_IMODE(st.st_mode):o}); expected chmod 600"
            )
        data = os.read(fd, MAX_TOKEN_FILE_BYTES + 1)
    finally:
        os.close(fd)
    if len(data) > MAX_TOKEN_FILE_BYTES:
        raise SettingsError(f"{p}: the token file is over {MAX_TOKEN_FILE_BYTES} bytes")
    secret = data.strip()
    if len(secret) < MIN_SECRET_CHARS:
        raise SettingsError(
            f"{p}: the token file holds {len(secret)} characters of secret; expected at least "
            f"{MIN_SECRET_CHARS} (e.g. `openssl rand -hex 32 > {p.name}`)"
        )
    return secret


async def client_handshake(
    send: Callable[[bytes], None],
    receive: Callable[[float], Awaitable[list[str] | None]],
    *,
    name: str,
    url: str,
    claim: bool,
    token_file: str | os.PathLike | None,
    claim_token: str | None,
    reply_timeout_s: float,
) -> tuple[AccessStatus | None, str | None]:
    """The client's side: HELLO, then READ (only looking; the token file's secret is proved
    when given, so a pre-flight can tell a wrong file) or CLAIM (with `claim`; `claim_token`
    is proved when we hold one). `send(line)` writes a line, `receive(s)`
    returns the next line's words or None after s seconds. Returns (the listener's status, the
    claim token granted); (None, None) for a listener that does not answer HELLO (a plain
    robot). Raises RobotHeld, SecretRefused, SettingsError (a token file for a plain robot)."""
    send(line("HELLO"))
    words = await receive(reply_timeout_s)
    if words is None:
        if token_file is not None:
            raise SettingsError(
                f"{name}: a token file is set but {url} does not answer the access handshake "
                f"(not a micad scout-bridge or simulator?)"
            )
        return None, None
    status = parse_challenge(words)
    token_proof = secret_proof = "-"
    if token_file is not None:
        secret_proof = proof(read_token_file(token_file), status.nonce, "secret")
    if not claim:
        send(line("READ", secret_proof))
        words = await receive(reply_timeout_s)
        if words is None or len(words) != 2 or words[0] != "READING":
            raise ProtocolError(f"{name}: no or a malformed answer to the access READ", 0)
        return replace(status, secret=words[1]), None
    if claim_token is not None:
        token_proof = proof(bytes.fromhex(claim_token), status.nonce, "token")
    send(line("CLAIM", token_proof, secret_proof))
    wait_s = reply_timeout_s + RECONNECT_GRACE_S
    words = await receive(wait_s)
    if words is None:
        raise ReplyTimeout(f"{name}: no answer to the access claim within {wait_s:g} s")
    if len(words) == 2 and words[0] == "GRANTED" and is_hex(words[1], TOKEN_BYTES):
        return status, words[1]
    if len(words) >= 2 and words[0] == "REFUSED":
        reason = " ".join(words[2:])
        if words[1] == "secret":
            where = f" ({token_file})" if token_file is not None else ""
            raise SecretRefused(f"{name}: {url} refused the claim: {reason}{where}")
        raise RobotHeld(f"{name}: busy: the robot is {reason}")
    raise ProtocolError(f"malformed answer to the access claim: {' '.join(words)[:80]!r}", 0)
