"""Why a robot cannot go on: the faults a robot link raises (runtime/execution/fleet_link.py)
and the executive decides on (pause, fail, reconnect), named by `FaultKind`."""

from __future__ import annotations

import enum


class FaultKind(enum.StrEnum):
    """What made a robot unable to go on (`RobotFault.kind`)."""

    #: lost, silent, garbled, or a read or st NAKed: the link (a `wait_reconnect_s` run may get
    #: it back)
    LINK = "link"
    #: a motion that did not end within its deadline: stalled or blocked
    MOTION = "motion"
    #: a bug of ours while driving the robot (the run stops all the same)
    INTERNAL = "internal"
    #: a motion that ended short of its goal though nobody here sent st, or that the robot's
    #: listener refused after such a st: stopped from outside (another terminal's
    #: `fleet stop` / `scout stop`, the bridge, a hardware e-stop)
    STOPPED = "stopped"


class Halted(Exception):
    """The link was halted (the executive is stopping every robot): no motion command may go out."""


class RobotFault(Exception):
    """A robot that cannot go on, and why (`kind`, a `FaultKind`). `cause` is the driver error
    behind a LINK fault (None for the outer deadline)."""

    def __init__(
        self, robot_id: str, kind: FaultKind, message: str, cause: BaseException | None = None
    ):
        super().__init__(f"{robot_id}: {message}")
        self.robot_id = robot_id
        self.kind = kind
        self.cause = cause


def without_robot_prefix(exc: BaseException, robot_id: str) -> str:
    """The driver's message without its own `robot_id: ` prefix (RobotFault adds it)."""
    text = str(exc)
    return text[len(robot_id) + 2 :] if text.startswith(f"{robot_id}: ") else text
