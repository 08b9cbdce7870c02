"""`micad scout ping URL` and `micad scout state URL [--json]`: talk to one robot."""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import statistics
import time

from runtime import arguments


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "scout",
        help="talk to one Scout (real or simulated): ping, state",
        description="Operator commands for one Scout over the Ndirect protocol.",
    )
    sub = p.add_subparsers(dest="scout_command", metavar="ACTION", required=True)

    def common(sp):
        sp.add_argument("url", help="serial device (/dev/ttyUSB0) or socket://host:port")
        sp.add_argument(
            "--baud",
            type=arguments.positive_int,
            default=38400,
            help="serial baud rate (default 38400)",
        )
        sp.add_argument(
            "--timeout",
            type=arguments.positive_float,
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
        "--count", type=arguments.positive_int, default=4, help="how many requests (default 4)"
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


def _client(args):
    from drivers.scout.client import ScoutClient

    return ScoutClient(args.url, baud=args.baud, reply_timeout_s=args.timeout)


def run_ping(args: argparse.Namespace) -> int:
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
    async def main():
        async with _client(args) as scout:
            return await scout.state()

    st = asyncio.run(main())
    if args.json:
        print(json.dumps(st.to_dict()))
    else:
        print(format_state(st))
    return 0
