"""Reading validated fields out of YAML data files, with errors that name file and key path.

Every data file the program reads (scene, plan, fleet, rig, camera, markers; the frames index
and images through `read_bounded` too) is parsed by
`parse_yaml` and validated through a `FieldReader`, so a wrong value always produces one line of
the form ``FILE: key.path[2]: expected ...``.

The YAML reader is stricter than `yaml.safe_load`, because a lab file that is silently read
differently from how it reads to a person moves robots:

* a key given twice in one mapping is refused (PyYAML keeps the last one); `<<` merges are
  fine, their keys may be overridden;
* nesting deeper than `MAX_NESTING` levels is refused (libyaml's parser, used when PyYAML has
  it, composes without recursing in Python; PyYAML's own composer is stopped at the limit, and
  a RecursionError is still caught, should the caller's stack be deep already);
* characters YAML does not allow (a NUL byte, other control characters) are reported with
  their line and column, on one line;
* a scalar its tag cannot construct (`2025-02-30`, `!!float abc`, `!!timestamp x`, an integer
  of more digits than Python converts) is reported with its line and column;
* every message is one line: control characters in names and values are escaped.

Every file is read through `read_bounded`: only a regular file (a device such as /dev/zero, a
FIFO or a socket is refused from `os.stat`, before it is opened, so nothing blocks), at most
`MAX_FILE_BYTES[kind]` bytes (refused from its size, before a byte is parsed).

`FieldReader.number(..., bounds=Bounds(low, high, unit))` range-checks a number a person writes
against physical bounds, the unit in the message; each format keeps its bounds in one table.

`FieldReader.mapping` refuses anything but a mapping where one is expected; `section` is the
same for optional sections, where only an absent (or empty, `key:`) section means "defaults"
(`[]`, `false` or `0` are not an empty mapping).

The wrong kind of file is named as such: every reader calls `FieldReader.expect_format` before
anything else, so a plan given where a scene is expected says it is a `micad-plan/1` plan file
and what takes one (`FILE_KINDS`), instead of complaining about its first unknown key.

Files are written atomically (`write_atomic`, `write_atomic_bytes`: a reader sees the old or
the new content) with the permissions an ordinary `open()` would give: a new file gets
0o666 minus the user's umask, a replaced file keeps its mode. A path that cannot be written
raises `OutputError` (one line, exit 2), never an OSError traceback.
"""

from __future__ import annotations

import math
import os
import re
import stat
import sys
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import yaml

#: What an id may be made of (robots, cameras, markers); used with fullmatch.
ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")


class DataFileError(ValueError):
    """Base of the errors for unreadable or invalid data files; the CLI exits with status 2."""


def key_path(parent: str, key: str | int) -> str:
    """Join a key path: ``obstacles`` + 2 -> ``obstacles[2]``; ``object`` + ``name`` -> ``object.name``."""
    if isinstance(key, int):
        return f"{parent}[{key}]"
    return f"{parent}.{key}" if parent else str(key)


@dataclass(frozen=True)
class Bounds:
    """The physical range of a number a person writes in a file: `low` <= x <= `high`, in
    `unit`; `note` says why, briefly, in the message (e.g. "a Scout's is 0.345 m")."""

    low: float
    high: float
    unit: str
    note: str = ""

    def __str__(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        note = f" ({self.note})" if self.note else ""
        return f"{self.low:g} to {self.high:g}{unit}{note}"


@dataclass(frozen=True)
class FieldReader:
    """Validates values read from one file; `error` is the exception type to raise."""

    source: str
    error: type[DataFileError] = DataFileError

    def fail(self, path: str, problem: str) -> NoReturn:
        where = f"{self.source}: {path}" if path else self.source
        raise self.error(one_line(f"{where}: {problem}"))

    def expect_format(self, data: Any, expected: str, path: str = "") -> None:
        """Refuse a file of another known kind, naming it and what takes it (`FILE_KINDS`);
        anything else (no `format`, an unknown one) is left to the reader's own checks."""
        got = data.get("format") if isinstance(data, dict) else None
        if not isinstance(got, str) or got == expected or got not in FILE_KINDS:
            return
        kind, use = FILE_KINDS[got]
        wanted = FILE_KINDS[expected][0] if expected in FILE_KINDS else expected
        self.fail(
            key_path(path, "format"),
            f"this is a {kind} file ({got}), not a {wanted} file ({expected}); "
            + use.format(file=self.source),
        )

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

    def section(
        self, value: Any, path: str, required: Iterable[str] = (), optional: Iterable[str] = ()
    ) -> dict:
        """An optional mapping: None (absent, or `key:` with nothing after it) is empty; any
        other non-mapping (`[]`, `false`, `0`) is refused like in `mapping`."""
        return self.mapping({} if value is None else value, path, required, optional)

    def identifier(self, value: Any, path: str) -> str:
        """An id (robot, camera, marker): letters, digits, '-' and '_', starting with a letter or
        digit. Ids name files and recording entities, and show in one-line messages."""
        text = self.string(value, path)
        if not ID_PATTERN.fullmatch(text):  # fullmatch: `$` would also match before a newline
            self.fail(path, f"expected letters, digits, '-' or '_' (an id), got {text!r}")
        return text

    def string(self, value: Any, path: str, choices: Iterable[str] | None = None) -> str:
        if not isinstance(value, str) or not value:
            self.fail(path, f"expected a non-empty string, got {type_name(value)}")
        if choices is not None and value not in set(choices):
            self.fail(path, f"expected one of {sorted(choices)}, got {value!r}")
        return value

    def number(
        self,
        value: Any,
        path: str,
        *,
        positive: bool = False,
        non_negative: bool = False,
        bounds: Bounds | None = None,
    ) -> float:
        """A finite number; with `bounds`, within them (the unit in the message)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(path, f"expected a number, got {type_name(value)}{_number_hint(value)}")
        try:
            x = float(value)
        except OverflowError:  # an integer of hundreds of digits
            self.fail(path, f"expected a finite number, got {shown(value)}")
        if not math.isfinite(x):
            self.fail(path, f"expected a finite number, got {x}")
        if positive and x <= 0:
            self.fail(path, f"expected a number > 0, got {x}")
        if non_negative and x < 0:
            self.fail(path, f"expected a number >= 0, got {x}")
        if bounds is not None and not bounds.low <= x <= bounds.high:
            unit = f" {bounds.unit}" if bounds.unit else ""
            self.fail(path, f"expected {bounds}, got {x:g}{unit}")
        return x

    def integer(
        self, value: Any, path: str, *, minimum: int | None = None, bounds: Bounds | None = None
    ) -> int:
        """An integer; with `bounds`, within them (the unit in the message)."""
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(path, f"expected an integer, got {type_name(value)}")
        if minimum is not None and value < minimum:
            self.fail(path, f"expected an integer >= {minimum}, got {shown(value)}")
        if bounds is not None and not bounds.low <= value <= bounds.high:
            unit = f" {bounds.unit}" if bounds.unit else ""
            self.fail(path, f"expected an integer from {bounds}, got {shown(value)}{unit}")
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

    def vector(
        self, value: Any, path: str, length: int, bounds: Bounds | None = None
    ) -> tuple[float, ...]:
        items = self.sequence(value, path, length=length)
        return tuple(self.number(v, key_path(path, i), bounds=bounds) for i, v in enumerate(items))


#: The data files of the project: format -> (what it is, what takes it; `{file}` is the path).
FILE_KINDS: dict[str, tuple[str, str]] = {
    "micad-scene/1": (
        "scene",
        "plan it with `micad plan {file} -o PLAN.yaml` (or `micad sim {file}`)",
    ),
    "micad-plan/1": ("plan", "use it with `micad run|verify|show {file}`"),
    "micad-fleet/1": (
        "fleet",
        "use it with `micad run PLAN.yaml --fleet {file}` or `micad fleet check {file}`",
    ),
    "micad-rig/1": (
        "rig",
        "use it with `micad run PLAN.yaml --rig {file}` or `micad cameras preview {file}`",
    ),
    "micad-camera/1": ("camera calibration", "a rig file names it under cameras[].calibration"),
    "micad-markers/1": (
        "floor markers",
        "use it with `micad calibrate floor CAMERA.yaml --markers {file}`",
    ),
}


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


def _number_hint(value: Any) -> str:
    """Why a number written like `1e-300` is text: YAML 1.1 floats need a dot (`1.0e-300`)."""
    if isinstance(value, str) and re.fullmatch(r"[-+]?[0-9]+[eE][-+]?[0-9]+", value.strip()):
        return f" {value!r} (YAML reads it as text: write {value.lower().replace('e', '.0e', 1)})"
    return ""


def shown(value: Any) -> str:
    """`value` for a message: an integer of many digits by its number of digits."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**20:
        return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    return repr(value)


#: Deepest nesting of mappings and lists a data file may have (ours need fewer than 10).
MAX_NESTING = 64

_CONTROL = {c: f"\\x{c:02x}" for c in range(32) if c not in (9,)}
_CONTROL.update({10: "\\n", 13: "\\r", 127: "\\x7f"})


def one_line(text: str) -> str:
    """`text` with newlines and other control characters escaped (a message is one line)."""
    return text.translate(_CONTROL)


class _YamlProblem(Exception):
    """Raised inside the loader; `parse_yaml` turns it into the caller's error type."""

    def __init__(self, mark, problem: str):
        super().__init__(problem)
        self.mark, self.problem = mark, problem


#: What a YAML tag's scalar must look like (a scalar its constructor refuses names it).
_TAG_EXPECTED = {
    "timestamp": "a date (YYYY-MM-DD) or a date and time that exists",
    "float": "a number",
    "int": f"an integer (at most {sys.get_int_max_str_digits()} digits)",
    "bool": "true or false",
}


#: libyaml's parser (about seven times faster than PyYAML's own) when PyYAML was built with it;
#: it refuses nesting beyond 1000 levels itself, without recursing in Python.
_BASE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
#: libyaml's word for the nesting it refuses (reported as nesting deeper than MAX_NESTING).
_LIBYAML_TOO_DEEP = "exceeded maximum nesting depth"


class StrictLoader(_BASE_LOADER):
    """A safe loader (libyaml's when there is one) that refuses nesting deeper than
    `MAX_NESTING` and duplicate keys (both checked on the composed node graph, the keys with
    their key paths), and reports a scalar its tag cannot construct at its line and column."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        # PyYAML's own composer (no libyaml) recurses per level: stop it before the stack does
        self._depth += 1
        try:
            if self._depth > MAX_NESTING:
                mark = self.peek_event().start_mark
                raise _YamlProblem(mark, f"nested more than {MAX_NESTING} levels deep")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_object(self, node, deep=False):
        """The constructor's own errors (a date that does not exist, `!!float abc`, an integer of
        more digits than Python converts) as a problem at the node, not a traceback."""
        try:
            return super().construct_object(node, deep)
        except (ValueError, TypeError, AttributeError, ArithmeticError, LookupError) as exc:
            what = "this value"
            if isinstance(node, yaml.ScalarNode):
                v = node.value
                what = repr(v) if len(v) <= 40 else f"{v[:20]!r}... ({len(v)} characters)"
            tag = node.tag.rsplit(":", 1)[-1]
            expected = _TAG_EXPECTED.get(tag, f"a valid {tag}")
            reason = f" ({exc})" if tag == "timestamp" and isinstance(exc, ValueError) else ""
            raise _YamlProblem(node.start_mark, f"{what} is not {expected}{reason}") from None

    def get_single_data(self):
        node = self.get_single_node()
        if node is None:
            return None
        self._check_nodes(node)
        return self.construct_document(node)

    def _check_nodes(self, root) -> None:
        """Nesting depth and duplicate keys, walking the node graph without recursion."""
        seen: set[int] = set()  # each node once: aliases share nodes (no exponential walk)
        stack = [(root, "", 1)]
        while stack:
            node, path, depth = stack.pop()
            if id(node) in seen:
                continue
            seen.add(id(node))
            if depth > MAX_NESTING:
                raise _YamlProblem(node.start_mark, f"nested more than {MAX_NESTING} levels deep")
            if isinstance(node, yaml.SequenceNode):
                stack.extend((v, key_path(path, i), depth + 1) for i, v in enumerate(node.value))
            elif isinstance(node, yaml.MappingNode):
                first: dict = {}
                for k, v in node.value:
                    if k.tag == "tag:yaml.org,2002:merge" or not isinstance(k, yaml.ScalarNode):
                        stack.extend([(k, path, depth + 1), (v, path, depth + 1)])
                        continue
                    key = self.construct_object(k)
                    try:
                        earlier = first.setdefault(key, k)
                    except TypeError:  # unhashable: the constructor reports it
                        continue
                    child = key_path(path, str(key))
                    if earlier is not k:
                        a, b = earlier.start_mark.line + 1, k.start_mark.line + 1
                        lines = f"twice on line {a}" if a == b else f"on lines {a} and {b}"
                        raise _YamlProblem(
                            None, f"{child}: key given {lines}; expected each key once"
                        )
                    stack.append((v, child, depth + 1))
        self.constructed_objects.clear()


def _line_column(text: str, position: int) -> str:
    line = text.count("\n", 0, position) + 1
    column = position - (text.rfind("\n", 0, position) + 1) + 1
    return f"line {line} column {column}"


#: The largest file of each kind (bytes), refused from its size before it is parsed. The YAML
#: reader takes about 5 s per MB on a busy lab computer; each cap is at least ten times the
#: largest file of its kind the project ships (a plan: 70 KB, a scene 1.4 KB, a fleet 3 KB, a
#: rig 1.6 KB, a camera 0.6 KB). A frames index grows with a recording (about 90 bytes a frame:
#: 64 MB is some 700 000 frames, over four hours of three cameras at 15 fps); each of its lines
#: is at most MAX_LINE_BYTES. An image file: a 5000 x 5000 16-bit PNG stored raw is 50 MB.
MAX_FILE_BYTES: dict[str, int] = {
    "YAML": 1 << 20,
    "plan": 1 << 20,
    "scene": 1 << 20,
    "markers": 1 << 20,
    "rig": 256 << 10,
    "fleet": 256 << 10,
    "camera": 64 << 10,
    "frames index": 64 << 20,
    "image": 64 << 20,
    "journal": 64 << 20,
}
#: The longest line of a line-oriented file (bytes): a frames index line is about 90.
MAX_LINE_BYTES: dict[str, int] = {"frames index": 4096, "journal": 64 << 10}

_NOT_REGULAR = (
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
)


def _size_text(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 100_000 else f"{n} bytes"


def _refuse_not_regular(mode: int, path: Path, kind: str, error: type[DataFileError]) -> None:
    if stat.S_ISDIR(mode):
        raise error(one_line(f"{path}: is a directory, expected a {kind} file"))
    if not stat.S_ISREG(mode):
        what = next((name for test, name in _NOT_REGULAR if test(mode)), "not a regular file")
        raise error(one_line(f"{path}: is {what}, expected a regular {kind} file"))


def _refuse_size(size: int, path: Path, kind: str, error: type[DataFileError]) -> None:
    cap = MAX_FILE_BYTES[kind]
    if size > cap:
        got, most = _size_text(size), _size_text(cap)
        if got == most:  # just over the cap: in bytes
            got, most = f"{size} bytes", f"{cap} bytes"
        raise error(
            one_line(
                f"{path}: {got}, larger than a {kind} file may be "
                f"({most}, plans.fields.MAX_FILE_BYTES); expected a {kind} file"
            )
        )


def read_bounded(
    path: str | os.PathLike,
    kind: str,
    error: type[DataFileError] = DataFileError,
    head: int | None = None,
) -> bytes:
    """The bytes of the regular file `path`, at most `MAX_FILE_BYTES[kind]` (only its first
    `head` bytes when given, e.g. an image's header): a device, FIFO, socket or folder is
    refused from `os.stat` before it is opened (a FIFO would block the open, /dev/zero never
    end), a larger file from its size; every problem raises `error` in one line naming the
    file. Opened non-blocking, so a file swapped for a FIFO after the check does not block
    either, and checked again on the open descriptor."""
    path = Path(path)
    try:
        _refuse_not_regular(os.stat(path).st_mode, path, kind, error)
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise error(one_line(f"{path}: no such file")) from None
    except NotADirectoryError as exc:
        raise error(one_line(f"{path}: no such file ({_why(exc, path)})")) from None
    except OSError as exc:
        raise error(one_line(f"{path}: cannot read ({exc.strerror or exc})")) from None
    try:
        st = os.fstat(fd)
        _refuse_not_regular(st.st_mode, path, kind, error)
        _refuse_size(st.st_size, path, kind, error)
        with os.fdopen(fd, "rb", closefd=False) as f:
            # a file growing as it is read: still capped
            data = f.read(MAX_FILE_BYTES[kind] + 1 if head is None else head)
    except OSError as exc:
        raise error(one_line(f"{path}: cannot read ({exc.strerror or exc})")) from None
    finally:
        os.close(fd)
    _refuse_size(len(data), path, kind, error)
    return data


def load_yaml(
    path: str | os.PathLike, error: type[DataFileError] = DataFileError, kind: str = "YAML"
) -> Any:
    """Parse a YAML file of `kind` (a key of `MAX_FILE_BYTES`) read by `read_bounded`;
    unreadable files and syntax errors raise `error` naming file and line."""
    path = Path(path)
    data = read_bounded(path, kind, error)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: byte {exc.start}: not UTF-8 text") from None
    return parse_yaml(text, str(path), error)


def parse_yaml(text: str, source: str, error: type[DataFileError] = DataFileError) -> Any:
    """Parse YAML text with `StrictLoader`; every problem raises `error` in one line naming
    `source` and the line and column (or the key path of a duplicate key)."""
    try:
        loader = StrictLoader(text)
        try:
            return loader.get_single_data()
        finally:
            loader.dispose()
    except _YamlProblem as exc:
        mark = exc.mark
        where = f"line {mark.line + 1} column {mark.column + 1}: " if mark is not None else ""
        raise error(one_line(f"{source}: {where}{exc.problem}")) from None
    except yaml.reader.ReaderError as exc:
        char = f"U+{exc.character:04X}" if isinstance(exc.character, int) else "a byte"
        position = exc.position
        if _BASE_LOADER is not yaml.SafeLoader:  # libyaml counts bytes of the UTF-8 text
            position = len(text.encode("utf-8")[:position].decode("utf-8", "ignore"))
        raise error(
            one_line(
                f"{source}: {_line_column(text, position)}: character {char} is not "
                f"allowed in YAML text"
            )
        ) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f"line {mark.line + 1} column {mark.column + 1}" if mark else "?"
        if exc.problem == _LIBYAML_TOO_DEEP:
            raise error(f"{source}: {where}: nested more than {MAX_NESTING} levels deep") from None
        raise error(one_line(f"{source}: {where}: not valid YAML ({exc.problem})")) from None
    except yaml.YAMLError as exc:
        raise error(one_line(f"{source}: not valid YAML ({exc})")) from None
    except RecursionError:
        raise error(f"{source}: nested too deep for the YAML parser") from None


class OutputError(DataFileError):
    """An output path that cannot be written (a file where a folder must be, no permission)."""


def write_atomic(path: str | os.PathLike, text: str) -> None:
    """Write a text file (UTF-8) so that readers see the old or the new content, never a torn one."""
    write_atomic_bytes(path, text.encode("utf-8"))


def write_atomic_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write `data` to `path` through a temporary file in the same folder and `os.replace`.

    A new file gets the mode `open()` would give it (0o666 minus the umask; `mkstemp` alone
    would make it 0600, unreadable by the rest of the lab); a replaced file keeps its mode.
    Raises `OutputError` naming the path when it cannot be written."""
    path = Path(path)
    try:
        mode = path.stat().st_mode & 0o7777
    except OSError:
        mode = 0o666 & ~current_umask()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({_why(exc, path)})") from None
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), mode)
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OutputError(f"{path}: cannot write ({_why(exc, path)})") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def output_dir(path: str | os.PathLike, what: str = "output folder") -> Path:
    """`path` as a folder that can be written (made if missing), else `OutputError` in one line
    naming it: for options like `--runs-dir`, checked before anything is created inside."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{path}: is a file, expected a folder ({what})")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{path}: cannot make the {what} ({_why(exc, path)})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputError(f"{path}: cannot write into the {what} (permission denied)")
    return path


def _why(exc: OSError, path: Path) -> str:
    """The reason of an OSError in words, naming the part of `path` that is in the way."""
    if isinstance(exc, (NotADirectoryError, FileExistsError)):
        for parent in path.parents:
            if parent.exists() and not parent.is_dir():
                return f"{parent} is a file, not a folder"
    return exc.strerror or str(exc)


def current_umask() -> int:
    """The process's umask, read without changing it (Linux: /proc/self/status); elsewhere the
    classic set-and-restore."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
