"""`micad scout ping|state|stop|jog URL`: talk to one robot.

    micad scout state socket://127.0.0.1:65001
    micad scout stop socket://127.0.0.1:65001          # st, even while a run drives the robot
    micad scout jog /dev/ttyUSB0 --forward 0.2         # place a robot by hand: 20 cm forward
    micad scout jog socket://10.0.0.11:65001 --turn -90

`state`, `ping` and `stop` go through while a `micad run` holds the robot: a simulated Scout's
listener and scout-bridge let anyone read a robot and stop it (drivers/scout/access.py). `jog`
claims the robot first (the access handshake) and refuses while a run (or any other
controller) holds it or it is reserved for one whose link dropped: the robot's listener is what
tells, and jog says the robot is busy in one line before anything moved (exit 2); a serial line
is locked by the process that has it open, with the same result. `--token-file F` proves the
secret of a bridge started with `--token-file`. While jogging, the Scout's watchdog is armed
(2 s): if jog dies the robot stops; Ctrl-C sends st.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

from drivers.scout import defaults
from runtime import arguments
from runtime.cli import ExitStatus

#: Jog limits: placing a robot by hand is short and slow.
MAX_JOG_M = 1.0
MAX_JOG_DEG = 360.0
JOG_SPEED_MPS = 0.1
MAX_JOG_SPEED_MPS = 0.3
JOG_ACCEL_MPS2 = 0.3
#: The Scout watchdog while jogging (whole seconds): a jog that dies leaves no robot driving.
JOG_WATCHDOG_S = 2


class RobotBusy(Exception):
    """The robot is held by another controller (a run): nothing was sent that moves it."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "scout",
        help="talk to one Scout (real or simulated): ping, state, stop, jog",
        description="Operator commands for one Scout over the Ndirect protocol.",
    )
    sub = p.add_subparsers(dest="scout_command", metavar="ACTION", required=True)

    def common(sp):
        sp.add_argument("url", help="serial device (/dev/ttyUSB0) or socket://host:port")
        sp.add_argument(
            "--baud",
            type=arguments.within("--baud"),
            default=defaults.BAUD,
            help=f"serial baud rate (default {defaults.BAUD})",
        )
        sp.add_argument(
            "--timeout",
            type=arguments.within("--timeout"),
            default=1.0,
            metavar="S",
            help="reply deadline (default 1 s)",
        )

    ping = sub.add_parser(
        "ping",
        help="send gs() and report each round trip",
        description="Send gs() COUNT times and print each round-trip time.",
    )
    common(ping)
    ping.add_argument(
        "--count", type=arguments.within("--count"), default=4, help="how many requests (default 4)"
    )
    ping.set_defaults(handler=run_ping)

    state = sub.add_parser(
        "state",
        help="print the robot's state packet in SI units",
        description="Send gs() once and print pose, velocities, sensors and voltages.",
    )
    common(state)
    state.add_argument("--json", action="store_true", help="print one JSON object")
    state.set_defaults(handler=run_state)

    stop = sub.add_parser(
        "stop",
        help="send st (works while a run drives the robot)",
        description="Send st to the robot and print its reply. Goes through while a `micad run` "
        "holds the robot over TCP (a simulated Scout or scout-bridge). Exit status 0 stopped, "
        "3 not reached.",
    )
    common(stop)
    stop.set_defaults(handler=run_stop)

    jog = sub.add_parser(
        "jog",
        help="move the robot a little, to place it by hand (refused while a run is active)",
        description="Drive straight by M metres (negative: backwards) or turn in place by DEG "
        "degrees (counter-clockwise positive), slowly, then print where the odometry says it "
        "went. Refused (exit 2) when another controller holds the robot, e.g. a `micad run`.",
    )
    common(jog)
    jog.add_argument(
        "--token-file",
        metavar="F",
        help="the secret of a scout-bridge started with --token-file (the same file)",
    )
    how = jog.add_mutually_exclusive_group(required=True)
    how.add_argument(
        "--forward",
        metavar="M",
        type=arguments.bounded_float(-MAX_JOG_M, MAX_JOG_M, "metres"),
        help=f"drive straight this far (metres, at most {MAX_JOG_M:g}; negative: backwards)",
    )
    how.add_argument(
        "--turn",
        metavar="DEG",
        type=arguments.bounded_float(-MAX_JOG_DEG, MAX_JOG_DEG, "degrees"),
        help="turn in place by this angle (degrees, counter-clockwise positive)",
    )
    jog.add_argument(
        "--speed",
        metavar="MPS",
        type=arguments.bounded_float(0.0, MAX_JOG_SPEED_MPS, "m/s", low_open=True),
        default=JOG_SPEED_MPS,
        help=f"wheel speed (m/s, default {JOG_SPEED_MPS:g}, at most {MAX_JOG_SPEED_MPS:g})",
    )
    jog.set_defaults(handler=run_jog)


def _client(args):
    from drivers.scout.client import ScoutClient

    return ScoutClient(args.url, baud=args.baud, reply_timeout_s=args.timeout)


def run_ping(args: argparse.Namespace) -> int:
    import asyncio

    async def main() -> int:
        times = []
        async with _client(args) as scout:
            for _i in range(max(1, args.count)):
                t0 = time.perf_counter()
                st = await scout.state()
                ms = (time.perf_counter() - t0) * 1000.0
                times.append(ms)
                print(
                    f"{scout.url}: state packet, robot clock {st.robot_time_s:.3f} s, time={ms:.2f} ms",
                    flush=True,
                )
        print(
            f"{len(times)} replies, round trip min/median/max = "
            f"{min(times):.2f}/{statistics.median(times):.2f}/{max(times):.2f} ms"
        )
        return 0

    return asyncio.run(main())


def format_state(st) -> str:
    sonar = " ".join(f"{s:.2f}" for s in st.sonar_m)
    return "\n".join(
        [
            f"pose      x {st.x_m:.4f} m  y {st.y_m:.4f} m  heading {math.degrees(st.heading_rad):.1f} deg (odometry)",
            f"velocity  {st.v_mps:.3f} m/s  {math.degrees(st.omega_radps):.1f} deg/s  moving {'yes' if st.moving else 'no'}",
            f"bumpers   0x{st.bumpers:06X}   motor status 0x{st.motor_flags:02X}",
            f"battery   {st.battery_v:.2f} V   cpu {st.cpu_v:.2f} V   robot clock {st.robot_time_s:.3f} s",
            f"sonar m   {sonar}",
        ]
    )


def run_state(args: argparse.Namespace) -> int:
    import asyncio

    async def main():
        async with _client(args) as scout:
            return await scout.state()

    st = asyncio.run(main())
    if args.json:
        print(json.dumps(st.to_dict()))
    else:
        print(format_state(st))
    return 0


def run_stop(args: argparse.Namespace) -> int:
    import asyncio

    from runtime.execution.preflight import quiet_driver_log
    from runtime.execution.remote_stop import stop_robot

    quiet_driver_log()
    result = asyncio.run(
        stop_robot(args.url, args.url, baud=args.baud, reply_timeout_s=args.timeout)
    )
    print(result.line())
    return ExitStatus.OK if result.stopped else ExitStatus.NOT_POSSIBLE


def run_jog(args: argparse.Namespace) -> int:
    import asyncio

    from drivers.scout.client import AccessRequest, LinkLost, RobotHeld, ScoutClient
    from runtime.execution.preflight import link_cause, quiet_driver_log

    quiet_driver_log()

    async def main() -> str:
        scout = ScoutClient(
            args.url,
            baud=args.baud,
            reply_timeout_s=args.timeout,
            access_request=AccessRequest(claim=True, token_file=args.token_file),
        )
        opened = False
        try:
            await scout.connect()  # a robot another controller holds refuses the claim here
            opened = True
            before = await scout.state()
        except RobotHeld as exc:
            raise RobotBusy(f"{exc}; jog does not move a robot another controller holds") from None
        except LinkLost as exc:
            await scout.close()
            cause = link_cause(exc, scout.url, opened=opened)
            if cause.startswith("busy"):
                raise RobotBusy(
                    f"{scout.url}: {cause}; jog does not move a robot a run is driving"
                ) from None
            raise
        async with scout:  # leaving on an error (or Ctrl-C) sends st first
            await scout.set_watchdog(JOG_WATCHDOG_S)
            await scout.set_limits(
                args.speed, JOG_ACCEL_MPS2, turn_speed_radps=2 * args.speed / scout.track_width_m
            )
            if args.forward is not None:
                await scout.drive(args.forward)
                distance = abs(args.forward)
            else:
                await scout.turn(math.radians(args.turn))
                distance = abs(math.radians(args.turn)) * scout.track_width_m / 2
            after = await scout.wait_stopped(distance / args.speed * 3 + 5.0)
            await scout.set_watchdog(0)
        moved = math.hypot(after.x_m - before.x_m, after.y_m - before.y_m)
        turned = math.degrees(math.remainder(after.heading_rad - before.heading_rad, 2 * math.pi))
        asked = (
            f"forward {args.forward:+.3f} m"
            if args.forward is not None
            else f"turn {args.turn:+.1f} deg"
        )
        return (
            f"{scout.url}: {asked}: odometry says moved {moved:.3f} m, turned {turned:+.1f} deg; "
            f"now at x {after.x_m:.3f} m, y {after.y_m:.3f} m, "
            f"heading {math.degrees(after.heading_rad):.1f} deg (odometry)"
        )

    print(asyncio.run(main()))
    return 0
