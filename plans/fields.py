"""Reading validated fields out of YAML data files, with errors that name file and key path.

Every data file the program reads (scene, plan, fleet) goes through a `FieldReader`, so a
wrong value always produces one line of the form ``FILE: key.path[2]: expected ...``.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import yaml


class DataFileError(ValueError):
    """Base of the errors for unreadable or invalid data files; the CLI exits with status 2."""

    exit_code = 2


def key_path(parent: str, key: str | int) -> str:
    """Join a key path: ``obstacles`` + 2 -> ``obstacles[2]``; ``object`` + ``name`` -> ``object.name``."""
    if isinstance(key, int):
        return f"{parent}[{key}]"
    return f"{parent}.{key}" if parent else str(key)


@dataclass(frozen=True)
class FieldReader:
    """Validates values read from one file; `error` is the exception type to raise."""

    source: str
    error: type[DataFileError] = DataFileError

    def fail(self, path: str, problem: str) -> NoReturn:
        where = f"{self.source}: {path}" if path else self.source
        raise self.error(f"{where}: {problem}")

    def mapping(
        self, value: Any, path: str, required: Iterable[str], optional: Iterable[str] = ()
    ) -> dict:
        required, optional = list(required), list(optional)
        if not isinstance(value, dict):
            self.fail(path, f"expected a mapping with keys {required}, got {type_name(value)}")
        for key in value:
            if key not in required and key not in optional:
                allowed = ", ".join(required + optional)
                self.fail(key_path(path, str(key)), f"unknown key (allowed: {allowed})")
        for key in required:
            if key not in value:
                self.fail(key_path(path, key), "missing required key")
        return value

    def string(self, value: Any, path: str, choices: Iterable[str] | None = None) -> str:
        if not isinstance(value, str) or not value:
            self.fail(path, f"expected a non-empty string, got {type_name(value)}")
        if choices is not None and value not in set(choices):
            self.fail(path, f"expected one of {sorted(choices)}, got {value!r}")
        return value

    def number(
        self, value: Any, path: str, *, positive: bool = False, non_negative: bool = False
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(path, f"expected a number, got {type_name(value)}")
        x = float(value)
        if not math.isfinite(x):
            self.fail(path, f"expected a finite number, got {x}")
        if positive and x <= 0:
            self.fail(path, f"expected a number > 0, got {x}")
        if non_negative and x < 0:
            self.fail(path, f"expected a number >= 0, got {x}")
        return x

    def integer(self, value: Any, path: str, *, minimum: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(path, f"expected an integer, got {type_name(value)}")
        if minimum is not None and value < minimum:
            self.fail(path, f"expected an integer >= {minimum}, got {value}")
        return int(value)

    def sequence(
        self, value: Any, path: str, *, length: int | None = None, min_length: int = 0
    ) -> list:
        if not isinstance(value, (list, tuple)):
            self.fail(path, f"expected a list, got {type_name(value)}")
        if length is not None and len(value) != length:
            self.fail(path, f"expected a list of {length} items, got {len(value)}")
        if len(value) < min_length:
            self.fail(path, f"expected at least {min_length} items, got {len(value)}")
        return list(value)

    def vector(self, value: Any, path: str, length: int) -> tuple[float, ...]:
        items = self.sequence(value, path, length=length)
        return tuple(self.number(v, key_path(path, i)) for i, v in enumerate(items))


def type_name(value: Any) -> str:
    if value is None:
        return "nothing"
    return {
        bool: "a boolean",
        str: "a string",
        int: "an integer",
        float: "a number",
        list: "a list",
        dict: "a mapping",
    }.get(type(value), type(value).__name__)


def load_yaml(path: str | os.PathLike, error: type[DataFileError] = DataFileError) -> Any:
    """Parse a YAML file; unreadable files and syntax errors raise `error` naming file and line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, expected a YAML file") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: byte {exc.start}: not UTF-8 text") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror})") from None
    return parse_yaml(text, str(path), error)


def parse_yaml(text: str, source: str, error: type[DataFileError] = DataFileError) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f"line {mark.line + 1} column {mark.column + 1}" if mark else "?"
        raise error(f"{source}: {where}: not valid YAML ({exc.problem})") from None
    except yaml.YAMLError as exc:
        raise error(f"{source}: not valid YAML ({exc})") from None


def write_atomic(path: str | os.PathLike, text: str) -> None:
    """Write a text file so that readers see the old or the new content, never a torn one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
