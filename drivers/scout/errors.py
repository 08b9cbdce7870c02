"""Errors of the Scout driver.

Exit codes (read by `runtime/cli.py`): 2 for bad bytes or bad arguments (the operator's input
or a wire that does not speak the protocol), 3 for a robot that cannot be reached or does not
answer in time (check power, cable, address).
"""

from __future__ import annotations


class ScoutError(Exception):
    """Base of every error raised by the Scout driver."""

    exit_code = 3


class ProtocolError(ScoutError):
    """Bytes that are not a valid Ndirect packet, or a packet that is not a valid reply/command.

    `offset` is the position (bytes since the link was opened, or in the buffer given to a
    decoder) of the first offending byte.
    """

    exit_code = 2

    def __init__(self, message: str, offset: int | None = None):
        super().__init__(message if offset is None else f"byte {offset}: {message}")
        self.offset = offset


class CommandRangeError(ScoutError, ValueError):
    """A command argument that the wire format cannot carry (Ndirect would silently garble it)."""

    exit_code = 2


class LinkLost(ScoutError):
    """The serial line or TCP connection to the robot is gone (or could not be opened)."""


class ReplyTimeout(ScoutError):
    """The robot did not answer a request within its deadline."""


class CommandRejected(ScoutError):
    """The robot answered NAK (packet type 8): it did not accept the command."""


class MotionTimeout(ScoutError):
    """`wait_stopped` ran out of time while the base was still moving; `.state` is the last state."""

    def __init__(self, message: str, state=None):
        super().__init__(message)
        self.state = state


class SettingsError(ScoutError, ValueError):
    """A client setting that cannot work: a malformed URL, an unknown wheel order."""

    exit_code = 2
