"""`micad scout-bridge --serial DEV [--token-file F] [--reserve S]`: relay TCP controllers to a
Scout's serial base; anyone may read and stop the robot, moving it is its holder's alone
(drivers/scout/access.py)."""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys

from drivers.scout import defaults
from drivers.scout.access import DEFAULT_RESERVE_S, AccessRules
from runtime import arguments

LISTEN = f"127.0.0.1:{defaults.TCP_PORT}"


def parse_listen(text: str) -> tuple[str, int]:
    """'HOST:PORT' (IPv6 as [addr]:port) -> (host, port)."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise arguments.UsageError(f"--listen {text!r}: expected HOST:PORT, e.g. {LISTEN}")
    host = host.strip("[]") or "127.0.0.1"
    return host, int(port)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "scout-bridge",
        help="relay a TCP controller to a Scout's serial base (run on the robot)",
        description="Run on a Scout's onboard computer: relay whole Ndirect frames between TCP "
        "controllers and the serial base. Anyone may read the robot's state and stop it; moving "
        "it is the holder's alone (other connections' motion commands get NAK, logged). When the "
        "holder goes away the bridge sends st() to the base and keeps the robot reserved for it "
        "for --reserve seconds.",
    )
    p.add_argument(
        "--serial", required=True, metavar="DEV", help="the base's serial device, e.g. /dev/ttyS0"
    )
    p.add_argument(
        "--baud",
        type=arguments.within("--baud"),
        default=defaults.BAUD,
        help=f"serial baud rate (default {defaults.BAUD})",
    )
    p.add_argument(
        "--listen",
        default=LISTEN,
        metavar="HOST:PORT",
        help=f"TCP address to listen on (default {LISTEN}, loopback only)",
    )
    p.add_argument(
        "--token-file",
        metavar="F",
        help="admit motion only from a controller that proves the secret in F by "
        "challenge-response (the fleet file names the same file: token_file)",
    )
    p.add_argument(
        "--reserve",
        type=arguments.within("--reserve"),
        default=DEFAULT_RESERVE_S,
        metavar="S",
        help=f"keep the robot reserved for a holder whose link dropped this long "
        f"(default {DEFAULT_RESERVE_S:g} s; 0: free at once)",
    )
    p.add_argument("--verbose", action="store_true", help="log every connection and dropped packet")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from drivers.scout.bridge import ScoutBridge
    from drivers.scout.handshake import read_token_file

    host, port = parse_listen(args.listen)
    secret = read_token_file(args.token_file) if args.token_file else None  # bad: exit 2
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s %(name)s: %(message)s",
    )
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))

    async def main() -> int:
        bridge = ScoutBridge(
            args.serial,
            baud=args.baud,
            host=host,
            port=port,
            access=AccessRules(args.reserve, secret),
        )
        await bridge.start()
        motion = "motion needs the token file's secret" if secret else "no token file"
        print(
            f"relaying {args.serial} ({args.baud} baud) <-> {host}:{bridge.port}; {motion}; "
            f"reserve {args.reserve:g} s; Ctrl-C to stop",
            flush=True,
        )
        try:
            await bridge.serve()
        finally:
            await bridge.close()
        return 0

    try:
        return asyncio.run(main())
    except KeyboardInterrupt:
        print("micad scout-bridge: stopped (st() sent to the base)", file=sys.stderr)
        return 0
