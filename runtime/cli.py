"""The `micad` command line: one sub-command per module in `runtime/commands/`.

Each command module defines ``register(subparsers)``, which adds its parser and sets
``handler=fn`` where ``fn(args) -> int`` returns the exit status.

Fast start: only the command that is asked for is imported (`micad run ...` imports
`runtime/commands/run.py` alone; a command `foo-bar` lives in `foo_bar.py`); the full parser,
with every command, is built only for `micad --help`, no command, or a name that is not one.
`micad --version` imports no command at all. Command modules keep numpy, OpenCV, scipy,
shapely, rerun and the planner out of their module level, so even the full parser is quick
(tests/runtime/test_cli.py checks both; `benchmarks/cli_start.py` prints the time).

User errors are exceptions that carry an ``exit_code`` attribute (SceneError, PlanError,
ProtocolError, ...). They are printed as one line on stderr and the process exits with that
code; nothing else is caught, so a genuine bug still shows its traceback.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import sys
from typing import TYPE_CHECKING

from runtime import commands

if TYPE_CHECKING:  # argparse itself is imported only when a parser is built
    import argparse


def package_version() -> str:
    """The installed version: read from the name of the `micad-X.Y.Z.dist-info` folder on
    sys.path (importing importlib.metadata alone costs more than the 0.15 s start budget on a
    busy machine), else from importlib.metadata, else "0+unknown" (a source tree never
    installed)."""
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for name in names:
            if name.startswith("micad-") and name.endswith(".dist-info"):
                return name[len("micad-") : -len(".dist-info")]
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("micad")
    except PackageNotFoundError:
        return "0+unknown"


def command_modules() -> list[str]:
    """The module names in runtime/commands/ (listing files imports none of them)."""
    return sorted(m.name for m in pkgutil.iter_modules(commands.__path__))


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser with every command, or with just the module `only` (a fast start)."""
    import argparse

    class Version(argparse.Action):
        """--version, looking the version up only when asked for."""

        def __init__(
            self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None
        ):
            super().__init__(option_strings, dest, nargs=0, default=default, help=help)

        def __call__(self, parser, namespace, values, option_string=None):
            print(f"micad {package_version()}")
            parser.exit()

    parser = argparse.ArgumentParser(
        prog="micad",
        description="Plan and run three-Scout MICaD pushing of a polygonal object.",
    )
    parser.add_argument("--version", action=Version, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in [only] if only is not None else command_modules():
        module = importlib.import_module(f"runtime.commands.{name}")
        module.register(sub)
    return parser


def requested_module(argv: list[str]) -> str | None:
    """The command module `argv` asks for: its first word that is not an option, when that names
    a command; None when the full parser is needed (help, no command, an unknown name)."""
    for word in argv:
        if word == "--":
            return None
        if word.startswith("-"):
            if word in ("-h", "--help"):
                return None
            continue
        name = word.replace("-", "_")
        return name if name in command_modules() else None
    return None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv == ["--version"]:  # nothing to import: answer at once
        print(f"micad {package_version()}")
        return 0
    parser = build_parser(requested_module(argv))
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
