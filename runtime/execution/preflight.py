"""Pre-flight: before anything moves, can every robot be reached, is it fit, and where must it stand.

    report = preflight(fleet, plan)          # opens every link at once, reads one state each
    print(report.text())                      # every problem at once, then where to place whom
    require_ready(report)                     # PreflightError (exit 2) unless all is well

`micad fleet check FLEET.yaml [PLAN.yaml]` prints the report; `micad run` calls `preflight` and
`require_ready` before it creates a run folder, so a robot that cannot be reached is one line
and exit status 2 with nothing left behind.

Per robot the check opens its link (the fleet's `timeouts.connect_s`, then one `gs` within
`timeouts.reply_s`; nothing is sent that moves or configures the robot) and reads the state
packet: battery, bumpers, motor status. A robot that cannot be reached gets one line naming it
and the likely cause (`link_cause`): *busy* (another controller holds it: the robot's listener
or scout-bridge closed our connection unanswered, or the serial line is locked), *refused*
(nothing listens at that address), *no such device*, *no permission*, *unknown host*, *no
answer* (powered off, wrong baud rate or wrong device).

The problems a reachable robot can have: a battery below `LOW_BATTERY_V`; a motion in progress
(motor status bits 0-1: somebody else drives it, or a motion was never stopped); a bumper
pressed when the plan's first step is an approach (the robots must stand free; a plan that starts
at the object's contacts is expected to press them, so then it is only a note).

With a plan: the plan must have one target per robot in its first step, the fleet's gating must
fit the plan's margin (`Fleet.budget_for`), and the placement is where robot i (the fleet's i-th,
named by its id) must stand and which way it must face: the plan's `steps[0].robots[i]`, facing
`START_HEADING_RAD` (+x), because the executive defines each robot's odometry as that pose. A
resumed run passes the journal's last beliefs as `start_poses` instead. Where a robot really
stands cannot be read from a Scout (its odometry starts at 0 on power-up): place it by hand
(`micad scout jog`), then check it with the cameras (`micad cameras preview`).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from drivers.scout.state import MOTOR_MOVING_MASK
from runtime.config import Fleet, FleetError, RobotConfig

#: A Scout's 12 V lead-acid pack reads about 12.0-12.8 V charged; below this it is nearly flat
#: and the motors sag under load: charge it before a run.
LOW_BATTERY_V = 11.5
#: What a listener's access status (drivers/scout/handshake.py) means for a check.
BUSY = {
    "held": "busy: another controller holds it (a `micad run`, `micad scout jog`, or another "
    "program); reading and stopping it are allowed, moving it is not",
    "reserved": "busy: reserved for the controller whose link dropped (its run may reconnect); "
    "wait for the reservation to run out",
}
#: Extra wall time (s) on top of connect_s + reply_s before a robot's check is given up.
CHECK_MARGIN_S = 1.0


class PreflightError(FleetError):
    """The fleet is not ready for the plan: the message lists every problem (one line)."""


@dataclass(frozen=True)
class Placement:
    """Where robot `robot_id` (the fleet's `index`-th, MICaD `index`) must stand for the first
    step: (x_m, y_m) on the floor, facing heading_rad (counter-clockwise from +x)."""

    robot_id: str
    index: int
    x_m: float
    y_m: float
    heading_rad: float

    @property
    def facing(self) -> str:
        """The heading in words: `+x` for 0, else degrees counter-clockwise from +x."""
        deg = math.degrees(math.remainder(self.heading_rad, 2 * math.pi))
        named = {0.0: "+x", 90.0: "+y", -90.0: "-y", 180.0: "-x", -180.0: "-x"}
        for value, name in named.items():
            if abs(deg - value) < 0.05:
                return f"{name} (heading {deg:.1f} deg)"
        return f"heading {deg:.1f} deg (counter-clockwise from +x)"


@dataclass(frozen=True)
class RobotCheck:
    """What the check found for one robot. `reached` False: `cause` says why; otherwise the
    state read (volts, the 24-bit bumper vector, the motor status byte) and its problems."""

    id: str
    url: str
    reached: bool
    cause: str | None = None
    battery_v: float | None = None
    cpu_v: float | None = None
    bumpers: int | None = None
    motor_flags: int | None = None
    moving: bool | None = None
    round_trip_ms: float | None = None
    problems: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()

    def status(self) -> str:
        """The robot's line of the report."""
        if self.url == "sim":
            return "simulated: started by `micad run` itself at its place"
        if not self.reached:
            return f"NOT REACHED: {self.cause}"
        text = (
            f"battery {self.battery_v:.2f} V, cpu {self.cpu_v:.2f} V, bumpers 0x{self.bumpers:06X}, "
            f"motor status 0x{self.motor_flags:02X} ({'moving' if self.moving else 'still'}), "
            f"answered in {self.round_trip_ms:.1f} ms"
        )
        return ("ok: " if not self.problems else "PROBLEM: ") + text


@dataclass(frozen=True)
class PreflightReport:
    """The whole check: one `RobotCheck` per robot (fleet order), the placements for the plan's
    first step (empty without a plan), and every problem in one list (robots' and the plan's)."""

    fleet: str
    plan: str | None
    robots: tuple[RobotCheck, ...]
    placements: tuple[Placement, ...]
    problems: tuple[str, ...]
    first_step: str | None = None  # the kind of the plan's first step
    robot_radius_m: float | None = None
    notes: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "fleet": self.fleet,
            "plan": self.plan,
            "first_step": self.first_step,
            "problems": list(self.problems),
            "notes": list(self.notes),
            "robots": [
                {**asdict(r), "problems": list(r.problems), "notes": list(r.notes)}
                for r in self.robots
            ],
            "placements": [asdict(p) for p in self.placements],
        }

    def text(self) -> str:
        """The report for a person: each robot's state, the placements, every problem."""
        width = max(len(r.id) for r in self.robots)
        lines = [f"fleet {self.fleet}" + (f", plan {self.plan}" if self.plan else "")]
        for r in self.robots:
            lines.append(f"  {r.id:<{width}}  {r.url}  {r.status()}")
        if self.placements:
            lines.append(
                f"place the robots for the plan's first step ({self.first_step}), robot centres:"
            )
            for p in self.placements:
                lines.append(
                    f"  {p.robot_id:<{width}}  at x {p.x_m:.3f} m, y {p.y_m:.3f} m, facing {p.facing}"
                )
        for note in self.notes:
            lines.append(f"note: {note}")
        if self.problems:
            lines.append(f"{len(self.problems)} problem(s):")
            lines.extend(f"  {p}" for p in self.problems)
        else:
            lines.append(
                "ready: every robot answers and is fit" + (" for the plan" if self.plan else "")
            )
        return "\n".join(lines)


def preflight(
    fleet: Fleet,
    plan=None,
    *,
    start_poses: Sequence[Sequence[float]] | None = None,
    urls: Sequence[str] | None = None,
    step: int = 0,
) -> PreflightReport:
    """Check `fleet` (and its fit to `plan`, a `plans.plan.Plan`, when given) before anything
    moves; see the module docstring. `start_poses`: three (x_m, y_m, heading_rad) instead of the
    plan's first step (a resumed run: the journal's last beliefs), and `step` the step the session
    starts with (a resume: bumpers are judged against its kind). `urls`: where to reach the
    robots instead of the fleet's (tests; a simulated fleet's robots are otherwise not opened:
    `micad run` starts them itself). Runs its own event loop: call it from synchronous code, or
    await `preflight_async` from a coroutine."""
    return asyncio.run(preflight_async(fleet, plan, start_poses=start_poses, urls=urls, step=step))


async def preflight_async(
    fleet: Fleet,
    plan=None,
    *,
    start_poses: Sequence[Sequence[float]] | None = None,
    urls: Sequence[str] | None = None,
    step: int = 0,
) -> PreflightReport:
    """`preflight` for callers already inside an event loop."""
    problems: list[str] = []
    notes: list[str] = []
    placements: tuple[Placement, ...] = ()
    first_step = None
    if plan is not None:
        placements, first_step = _placements(fleet, plan, start_poses, problems, step)
        try:
            fleet.budget_for(plan.margin_m)
        except FleetError as exc:
            problems.append(str(exc))
    targets = list(urls) if urls is not None else [r.url for r in fleet.robots]
    if len(targets) != len(fleet.robots):
        raise ValueError(f"expected {len(fleet.robots)} urls, got {len(targets)}")
    checks = await asyncio.gather(
        *(_check_robot(robot, url, fleet, first_step) for robot, url in zip(fleet.robots, targets))
    )
    for c in checks:
        problems.extend(c.problems)
        notes.extend(c.notes)
    return PreflightReport(
        fleet=fleet.source,
        plan=None if plan is None else plan.source,
        robots=tuple(checks),
        placements=placements,
        problems=tuple(problems),
        first_step=first_step,
        robot_radius_m=None if plan is None else plan.scene.robot_radius_m,
        notes=tuple(notes),
    )


def quiet_driver_log() -> None:
    """The driver logs a refused or lost link as a warning; the operator commands (`micad fleet`,
    `micad scout`) report it themselves, in their own words (one line per robot), so the
    driver's line would only repeat it."""
    logging.getLogger("micad.scout").addHandler(logging.NullHandler())


def require_ready(report: PreflightReport) -> None:
    """Raise `PreflightError` (exit 2) naming every problem of `report`, in one line."""
    if report.problems:
        raise PreflightError(
            f"{report.fleet}: not ready ({len(report.problems)} problem"
            f"{'s' if len(report.problems) > 1 else ''}): " + "; ".join(report.problems)
        )


def _access_cause(access, robot: RobotConfig) -> str | None:
    """Why the robot's listener (its access handshake) says it cannot be driven, or None."""
    if access is None:
        return None
    if access.robot != "free":
        return BUSY[access.robot]
    if access.secret == "wrong":
        return f"its listener refused the secret of token_file {robot.token_file} (another file?)"
    if access.auth == "secret" and robot.token_file is None:
        return "its listener moves it only for the secret of a token file: set token_file"
    return None


def _placements(
    fleet: Fleet, plan, start_poses, problems: list[str], first: int = 0
) -> tuple[tuple[Placement, ...], str]:
    step = plan.steps[min(first, len(plan.steps) - 1)]
    if len(step.robots) != len(fleet.robots):
        problems.append(
            f"{plan.source}: steps[{first}] has {len(step.robots)} robot targets, the fleet "
            f"{fleet.source} has {len(fleet.robots)} robots ({', '.join(fleet.ids)})"
        )
    ids = fleet.ids
    if len(set(ids)) != len(ids):
        problems.append(f"{fleet.source}: robot ids {list(ids)} are not unique")
    if start_poses is None:
        from runtime.execution.run_start import START_HEADING_RAD  # the pose the executive defines

        start_poses = [(x, y, START_HEADING_RAD) for x, y in step.robots]
    placements = tuple(
        Placement(rid, i, float(p[0]), float(p[1]), float(p[2]))
        for i, (rid, p) in enumerate(zip(ids, start_poses))
    )
    return placements, step.kind


async def _check_robot(robot: RobotConfig, url: str, fleet: Fleet, first_step) -> RobotCheck:
    if url == "sim":
        return RobotCheck(robot.id, url, reached=True)
    from drivers.scout.client import AccessRequest, ScoutError
    from runtime.execution.fleet_client import scout_client

    t = fleet.timeouts
    # ask the listener whether another controller holds the robot, and whether the fleet's token
    # file has its secret
    client = scout_client(robot, url, t, AccessRequest(look=True, token_file=robot.token_file))
    opened = False
    try:
        async with asyncio.timeout(t.connect_s + 2 * max(t.reply_s, 1.5) + CHECK_MARGIN_S):
            await client.connect()
            opened = True
            cause = _access_cause(client.access, robot)
            if cause is not None:
                return RobotCheck(
                    robot.id,
                    url,
                    reached=False,
                    cause=cause,
                    problems=(f"{robot.id} ({url}): {cause}",),
                )
            t0 = time.perf_counter()
            state = await _first_state(client, url, t.reply_s)
            ms = (time.perf_counter() - t0) * 1000.0
    except (ScoutError, TimeoutError) as exc:
        cause = link_cause(exc, url, opened=opened)
        return RobotCheck(
            robot.id, url, reached=False, cause=cause, problems=(f"{robot.id} ({url}): {cause}",)
        )
    finally:
        await client.close()
    problems, notes = [], []
    where = f"{robot.id} ({url})"
    if state.battery_v < LOW_BATTERY_V:
        problems.append(
            f"{where}: battery {state.battery_v:.2f} V, below {LOW_BATTERY_V} V: charge it"
        )
    if state.motor_flags & MOTOR_MOVING_MASK:
        problems.append(
            f"{where}: moving (motor status 0x{state.motor_flags:02X}, {state.v_mps:.3f} m/s): "
            f"another program drives it or a motion was never stopped; `micad scout stop {url}`"
        )
    if state.bumpers:
        text = f"{where}: bumper pressed (0x{state.bumpers:06X}): something touches the robot"
        if first_step in (None, "approach"):
            problems.append(
                text + "; it must stand free: move it off by hand, or back it off with "
                f"`micad scout jog {url} --forward -0.05` (`--forward 0.05` when it touches behind; "
                f"`micad scout state {url}` shows the bumpers)"
            )
        else:
            notes.append(
                text + f" (the session starts with a {first_step} step: at the object, fine)"
            )
    return RobotCheck(
        robot.id,
        url,
        reached=True,
        battery_v=state.battery_v,
        cpu_v=state.cpu_v,
        bumpers=state.bumpers,
        motor_flags=state.motor_flags,
        moving=state.moving,
        round_trip_ms=round(ms, 3),
        problems=tuple(problems),
        notes=tuple(notes),
    )


async def _first_state(client, url: str, reply_s: float):
    """gs once. Over TCP the deadline is at least the listener's admission grace plus a margin
    (a listener that does not speak the access handshake may still be one that closes a second
    connection after that grace)."""
    from drivers.scout.access import RECONNECT_GRACE_S
    from drivers.scout.protocol import command
    from drivers.scout.state import ScoutState

    timeout_s = max(reply_s, RECONNECT_GRACE_S + 1.0) if url.startswith("socket://") else reply_s
    return ScoutState.from_packet(await client.request(command("gs"), timeout_s))


def link_cause(exc: BaseException, url: str, *, opened: bool) -> str:
    """Why a robot could not be reached, in words, with what to do (one line).

    `opened`: the link itself opened (TCP connected, serial device opened) before `exc`. A TCP
    link closed before the first reply is a listener that serves one controller and has one
    (a simulated Scout or scout-bridge); a serial line that cannot be locked is held by another
    process."""
    text = str(exc)
    low = text.lower()
    is_tcp = url.startswith("socket://")
    if opened and is_tcp and ("link lost" in low or "disconnected" in low):
        return (
            "busy: another controller holds it (a `micad run`, `micad scout`, or another "
            "program); its listener closed this connection unanswered"
        )
    if "exclusively lock" in low or "resource temporarily unavailable" in low or "errno 16" in low:
        return (
            "busy: another process holds the serial line (a `micad run`, `micad scout`, minicom?)"
        )
    if "connection refused" in low or "errno 111" in low:
        return (
            "refused: nothing listens at that address (is `micad sim` or `micad scout-bridge` "
            "running there, on that port?)"
        )
    if "no such file" in low or "errno 2]" in low:
        return "no such device: check the cable and the device name (ls /dev/serial/by-id/)"
    if "permission denied" in low or "errno 13" in low:
        return "no permission to open the device (add the user to the dialout group)"
    if "name or service not known" in low or "nodename nor servname" in low or "errno -2" in low:
        return "unknown host: the name in the URL does not resolve"
    if "no route to host" in low or "network is unreachable" in low:
        return "unreachable: no route to that host (network, address?)"
    if isinstance(exc, TimeoutError) or "within" in low:
        if not opened:
            return "no connection in time: the host does not answer (powered off, wrong address?)"
        return "no answer: the link opened but the robot did not reply (powered off, wrong baud rate or device?)"
    return text
