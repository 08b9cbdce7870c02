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


def _bounded(kind: type, lowest, *, strict: bool, what: str) -> Callable[[str], object]:
    """A parser of `kind` values >= lowest (> lowest when strict), finite; `what` says which."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        if value < lowest or (strict and value == lowest):
            raise argparse.ArgumentTypeError(f"expected {what}, got {value}")
        return value

    return parse


positive_int = _bounded(int, 1, strict=False, what="a whole number >= 1")
non_negative_int = _bounded(int, 0, strict=False, what="a whole number >= 0")
positive_float = _bounded(float, 0.0, strict=True, what="a number > 0")
non_negative_float = _bounded(float, 0.0, strict=False, what="a number >= 0")


def seed(text: str) -> int:
    value = non_negative_int(text)
    if value > 2**32 - 2:
        raise argparse.ArgumentTypeError(f"expected a seed in [0, 2^32 - 2], got {value}")
    return value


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


def speed_factor(text: str) -> float | None:
    """`--speed`: 'max' (as fast as possible: None) or a positive factor K (simulated seconds
    per wall second); anything else is a UsageError."""
    if text.strip().lower() in ("max", "none", "inf"):
        return None
    try:
        k = float(text)
    except ValueError:
        k = float("nan")
    if not (k > 0 and math.isfinite(k)):
        raise UsageError(f"--speed {text!r}: expected a positive factor (1 = real time) or 'max'")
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
