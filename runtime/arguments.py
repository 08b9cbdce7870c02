"""What the sub-commands share about their arguments: the one error for an argument that cannot
be used, and argparse value types. A wrong value is a one-line usage error (exit 2, the table in
`runtime/cli.py`) naming the option, never a traceback later on."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


class UsageError(ValueError):
    """An argument, or a combination of them, that cannot be used (`--png` without a plan,
    `--speed` for real robots, `--listen` that is not HOST:PORT). The message names the option."""


def bounded_float(
    lowest: float, highest: float, unit: str, *, low_open: bool = False
) -> Callable[[str], float]:
    """A parser of finite numbers in [lowest, highest] (lowest excluded when `low_open`), in
    `unit`: a value out of range is a usage error naming the range."""
    opening = "(" if low_open else "["

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number of {unit}, got {text!r}") from None
        if (
            not math.isfinite(value)
            or value > highest
            or value < lowest
            or (low_open and value == lowest)
        ):
            raise argparse.ArgumentTypeError(
                f"expected {unit} in {opening}{lowest:g}, {highest:g}], got {text}"
            )
        return value

    return parse


#: The physical bounds of every number a person types on the command line: option ->
#: (lowest, highest, unit, lowest excluded). Beyond them a value is a typo or an attack (a
#: `--px-per-m 1e9` picture, `--timeout 1e308` overflowing a deadline, `--jobs 100000`
#: processes), refused in one line (exit 2) before anything starts. `within(option)` parses.
CLI_BOUNDS: dict[str, tuple[float, float, str, bool]] = {
    "--speed": (0.0, 1000.0, "x real time", True),
    "--timeout": (0.0, 600.0, "seconds", True),
    "--wait-reconnect": (0.0, 3600.0, "seconds", False),
    "--reserve": (0.0, 3600.0, "seconds", False),
    "--print-truth": (0.0, 3600.0, "seconds", False),
    "--time-limit": (0.0, 3600.0, "seconds", True),
    "--seconds": (0.0, 3600.0, "seconds", True),
    "--margin": (0.0, 1.0, "metres", False),
    "--clearance": (0.0, 1.0, "metres", False),
    "--px-per-m": (1.0, 10000.0, "pixels per metre", False),  # and the picture size
    "--fps": (0.0, 1000.0, "frames per second", True),
    "--threshold-mm": (0.0, 1000.0, "millimetres", True),
    "--jobs": (1, 256, "processes", False),
    "--views": (1, 500, "views", False),
    "--camera-readers": (1, 1000, "readers", False),
    "--count": (1, 100_000, "requests", False),
    "--every": (1, 100_000, "steps", False),
    "--baud": (300, 4_000_000, "baud", False),
    "--base-port": (0, 65533, "TCP port (three robots: PORT..PORT+2; 0: any free ones)", False),
    "--camera-port": (0, 65535, "TCP port (0: any free one)", False),
    "--web-port": (0, 65535, "TCP port (0: any free one)", False),
    "--seed": (0, 2**32 - 2, "seed", False),  # numpy's and OMPL's seeds
}


def within(option: str) -> Callable[[str], float | int]:
    """The parser of `option`'s value in its CLI_BOUNDS range: an int where the bounds are ints."""
    lowest, highest, unit, low_open = CLI_BOUNDS[option]
    if isinstance(lowest, int) and isinstance(highest, int):
        return _whole(lowest, highest, unit)
    return bounded_float(lowest, highest, unit, low_open=low_open)


def _whole(lowest: int, highest: int, unit: str) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a whole number of {unit}, got {text!r}"
            ) from None
        if not lowest <= value <= highest:
            raise argparse.ArgumentTypeError(
                f"expected {unit} in [{lowest}, {highest}], got {value}"
            )
        return value

    return parse


#: `--seed` of every command.
seed = within("--seed")


def speed_factor(text: str) -> float | None:
    """`--speed`: 'max' (as fast as possible: None) or a positive factor K (simulated seconds
    per wall second); anything else is a UsageError."""
    if text.strip().lower() in ("max", "none", "inf"):
        return None
    try:
        k = float(text)
    except ValueError:
        k = float("nan")
    highest = CLI_BOUNDS["--speed"][1]
    if not (0 < k <= highest):
        raise UsageError(
            f"--speed {text!r}: expected a factor in (0, {highest:g}] (1 = real time) or 'max'"
        )
    return k


def camera_bump(text: str):
    """`--bump-camera ID:ROLL_DEG,TILT_DEG@T_S` (drivers/sim/camera_bump.py)."""
    from drivers.sim.camera_bump import parse_bump

    try:
        return parse_bump(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--bump-camera ")) from None


BUMP_HELP = (
    "simulated cameras only: from T_S s of simulated time on, camera ID is rolled by ROLL_DEG "
    "about its optical axis and tilted by TILT_DEG, its calibration file unchanged (a fault: "
    "the localizer must find it moved); may be given for several cameras"
)


def add_bump_camera(p: argparse.ArgumentParser, *, where: str = "") -> None:
    """The `--bump-camera ID:ROLL_DEG,TILT_DEG@T_S` fault option (repeatable); `where` says
    what it needs (e.g. " (with --cameras)")."""
    p.add_argument(
        "--bump-camera",
        type=camera_bump,
        action="append",
        default=[],
        metavar="ID:ROLL_DEG,TILT_DEG@T_S",
        help=BUMP_HELP + where,
    )
