"""`micad scout-bridge --serial DEV`: relay one TCP controller to a Scout's serial base."""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys

from drivers.scout import defaults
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
        description="Run on a Scout's onboard computer: relay whole Ndirect frames between one TCP "
        "controller and the serial base. One controller at a time; when it goes away the "
        "bridge sends st() to the base.",
    )
    p.add_argument(
        "--serial", required=True, metavar="DEV", help="the base's serial device, e.g. /dev/ttyS0"
    )
    p.add_argument(
        "--baud",
        type=arguments.positive_int,
        default=defaults.BAUD,
        help=f"serial baud rate (default {defaults.BAUD})",
    )
    p.add_argument(
        "--listen",
        default=LISTEN,
        metavar="HOST:PORT",
        help=f"TCP address to listen on (default {LISTEN}, loopback only)",
    )
    p.add_argument("--verbose", action="store_true", help="log every connection and dropped packet")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from drivers.scout.bridge import ScoutBridge

    host, port = parse_listen(args.listen)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s %(name)s: %(message)s",
    )
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))

    async def main() -> int:
        bridge = ScoutBridge(args.serial, baud=args.baud, host=host, port=port)
        await bridge.start()
        print(
            f"relaying {args.serial} ({args.baud} baud) <-> {host}:{bridge.port}; Ctrl-C to stop",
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
