"""The `micad` command line: one sub-command per module in `runtime/commands/`.

Each command module defines ``register(subparsers)``, which adds its parser and sets
``handler=fn`` where ``fn(args) -> int`` returns the exit status.

Fast start: only the command that is asked for is imported (`micad run ...` imports
`runtime/commands/run.py` alone; a command `foo-bar` lives in `foo_bar.py`); the full parser,
with every command, is built only for `micad --help`, no command, or a name that is not one.
`micad --version` imports no command at all. Command modules keep numpy, OpenCV, scipy,
shapely, rerun and the planner out of their module level, so even the full parser is quick
(tests/runtime/test_cli.py checks both; `benchmarks/cli_start.py` prints the time).

Exit statuses live here and nowhere else: `ExitStatus` names them, `EXIT_STATUS` maps the
user errors (exception types) to them, `run_status` maps how a run ended. A user error is
printed as one line on stderr and the process exits with its status; an exception whose type
(or a base of it) is not in the table is not caught, so a genuine bug still shows its
traceback. Library exceptions carry no exit codes: what status an error means is the
command line's business.
"""

from __future__ import annotations

import enum
import sys

from plans.version import package_version
from runtime import commands

#: typing.TYPE_CHECKING without importing typing before main: see `command_modules`
TYPE_CHECKING = False
if TYPE_CHECKING:  # argparse itself is imported only when a parser is built
    import argparse
    from typing import Any


#: Commands that take SIGINT themselves from their first line, whatever the parent left it
#: (runtime/execution/run_sigint.py): Ctrl-C and `kill -INT` stop a run the same way whether it
#: was started in a terminal, as a background job or under nohup.
OWN_SIGINT = ("run",)


class ExitStatus(enum.IntEnum):
    """What the `micad` process tells its caller."""

    OK = 0
    #: It ran and did not get there: a run paused or failed, a plan not certified, a check
    #: that found problems.
    INCOMPLETE = 1
    #: Bad input (a file, an argument), or not ready to start (a fleet check); nothing moved.
    BAD_INPUT = 2
    #: What was asked cannot be done: no path for the object, a robot not reached or not stopped.
    NOT_POSSIBLE = 3
    #: Ctrl-C outside a run (128 + SIGINT); a canceled run exits 128 + its signal.
    INTERRUPTED = 130


#: User errors: exception type (module.QualName) -> exit status. An error's status is that of
#: the first class of its MRO found here, so a subclass may differ from its base (a Scout's
#: ProtocolError is bad input, other ScoutErrors an unreachable robot). Named, not imported:
#: the CLI starts without loading the modules that define them (tests/runtime/test_cli.py
#: resolves every name).
EXIT_STATUS: dict[str, ExitStatus] = {
    # every data file: scene, plan, fleet (and its pre-flight), rig, camera, markers, journal,
    # recording, frames folder, an output path that cannot be written
    "plans.fields.DataFileError": ExitStatus.BAD_INPUT,
    "plans.micad.MicadError": ExitStatus.BAD_INPUT,
    "plans.modified.ModifiedObjectError": ExitStatus.BAD_INPUT,
    "plans.algorithm1.MarginError": ExitStatus.BAD_INPUT,
    "plans.path.PlanningError": ExitStatus.NOT_POSSIBLE,
    "drivers.scout.errors.ScoutError": ExitStatus.NOT_POSSIBLE,
    "drivers.scout.errors.ProtocolError": ExitStatus.BAD_INPUT,
    "drivers.scout.errors.CommandRangeError": ExitStatus.BAD_INPUT,
    "drivers.scout.errors.SettingsError": ExitStatus.BAD_INPUT,
    "drivers.sim.fleet.SimError": ExitStatus.BAD_INPUT,
    "drivers.camera.errors.CameraError": ExitStatus.BAD_INPUT,
    "runtime.records.drawing.DrawingError": ExitStatus.BAD_INPUT,
    "runtime.arguments.UsageError": ExitStatus.BAD_INPUT,
    "runtime.commands.scout.RobotBusy": ExitStatus.BAD_INPUT,
}


def exit_status(exc: BaseException) -> ExitStatus | None:
    """The exit status of user error `exc` (`EXIT_STATUS`), or None: not a user error."""
    for cls in type(exc).__mro__:
        status = EXIT_STATUS.get(f"{cls.__module__}.{cls.__qualname__}")
        if status is not None:
            return status
    return None


def run_status(result: Any) -> int:
    """The exit status of a run (`runtime.execution.executive.RunResult`): completed 0; paused or failed
    1 (resumable); canceled by a signal 128 + its number (130 Ctrl-C, 143 SIGTERM)."""
    from runtime.execution.task_state import TaskState

    if result.state == TaskState.COMPLETED:
        return ExitStatus.OK
    if result.state == TaskState.CANCELED and result.signal is not None:
        return 128 + int(result.signal)
    return ExitStatus.INCOMPLETE


def command_modules() -> list[str]:
    """The module names in runtime/commands/ (listing files imports none of them)."""
    # imported here, not at the top: the less the CLI imports before main, the shorter the
    # moment at its start when a Ctrl-C is Python's traceback, not "micad: interrupted"
    import pkgutil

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
    import importlib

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
    """The `micad` command: its exit status. A Ctrl-C from here on (finding the command,
    importing it, running it) is "micad: interrupted" and `ExitStatus.INTERRUPTED`."""
    try:
        return _command(sys.argv[1:] if argv is None else list(argv))
    except KeyboardInterrupt:
        print("micad: interrupted", file=sys.stderr)
        return ExitStatus.INTERRUPTED


def _command(argv: list[str]) -> int:
    if argv == ["--version"]:  # nothing to import: answer at once
        print(f"micad {package_version()}")
        return 0
    requested = requested_module(argv)
    if requested in OWN_SIGINT:  # before its module is imported: it may get SIGINT meanwhile
        from runtime.execution.run_sigint import take_sigint

        take_sigint()
    parser = build_parser(requested)
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help(sys.stderr)
        return ExitStatus.BAD_INPUT
    try:
        return int(args.handler(args) or 0)
    except BrokenPipeError:  # output piped into `head` and the like: not an error of ours
        sys.stderr.close()
        return ExitStatus.OK
    except Exception as exc:  # noqa: BLE001 - only user errors (EXIT_STATUS) are reported briefly
        status = exit_status(exc)
        if status is None:
            raise
        print(f"micad: error: {exc}", file=sys.stderr)
        return int(status)


if __name__ == "__main__":
    sys.exit(main())
