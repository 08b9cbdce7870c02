"""Errors of the Scout driver.

Two kinds (the command line's exit statuses for them are in `runtime/cli.py`): bad bytes or bad
arguments (`ProtocolError`, `CommandRangeError`, `SettingsError`: the operator's input or a wire
that does not speak the protocol) and a robot that cannot be reached or does not answer in time
(every other `ScoutError`: check power, cable, address).
"""

from __future__ import annotations


class ScoutError(Exception):
    """Base of every error raised by the Scout driver."""


class ProtocolError(ScoutError):
    """Bytes that are not a valid Ndirect packet, or a packet that is not a valid reply/command.

    `offset` is the position (bytes since the link was opened, or in the buffer given to a
    decoder) of the first offending byte.
    """

    def __init__(self, message: str, offset: int | None = None):
        super().__init__(message if offset is None else f"byte {offset}: {message}")
        self.offset = offset


class CommandRangeError(ScoutError, ValueError):
    """A command argument that the wire format cannot carry (Ndirect would silently garble it)."""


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


class RobotHeld(ScoutError):
    """The robot's listener refused our claim: another controller holds the robot, or it is
    reserved for one whose link dropped. Nothing that moves the robot was sent."""


class SecretRefused(SettingsError):
    """The robot's listener did not accept our proof of its token file's secret (a wrong token
    file, or none where the listener has one)."""
