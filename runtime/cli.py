"""The `micad` command line: one sub-command per module in `runtime/commands/`.

Each command module defines ``register(subparsers)``, which adds its parser and sets
``handler=fn`` where ``fn(args) -> int`` returns the exit status.

User errors are exceptions that carry an ``exit_code`` attribute (SceneError, PlanError,
ProtocolError, ...). They are printed as one line on stderr and the process exits with that
code; nothing else is caught, so a genuine bug still shows its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from importlib.metadata import PackageNotFoundError, version

from runtime import commands


def package_version() -> str:
    try:
        return version("micad")
    except PackageNotFoundError:  # running from a source tree that was never installed
        return "0+unknown"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="micad",
        description="Plan and run three-Scout MICaD pushing of a polygonal object.",
    )
    parser.add_argument("--version", action="version", version=f"micad {package_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"runtime.commands.{info.name}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.handler(args) or 0)
    except KeyboardInterrupt:
        print("micad: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like: not an error of ours
        sys.stderr.close()
        return 0
    except Exception as exc:  # noqa: BLE001 - only user errors (with exit_code) are reported briefly
        code = getattr(exc, "exit_code", None)
        if code is None:
            raise
        print(f"micad: error: {exc}", file=sys.stderr)
        return int(code)


if __name__ == "__main__":
    sys.exit(main())
