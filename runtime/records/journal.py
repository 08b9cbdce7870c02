"""The run folder and its journal: what lets an interrupted run resume at the last completed step.

Each run gets a folder `<root>/<UTC timestamp>-<plan name>/` (root `runs/` by default) holding

- `journal.jsonl`: JSON lines (format `micad-journal/1`). Line 1 is the header (plan name and
  hash, robot ids, creation time); then per step a `start` record when its motions are sent and a
  `step` record when it is completed (step index, time, each robot's belief: pose and disc
  radius), and a `resume` record each time the run is resumed. A `start` without its `step`
  says the robots may have moved part or all of that step when the run stopped. An `inputs`
  record after the header and after each `resume` names the session's fleet, rig and robots
  (runtime/records/session_inputs.py; the copies are in `session-N/`). A `stopped` record after
  a `start` says where the robots stood when the run stopped during that step (their odometry
  once still, the discs grown by the part driven): a resume starts that step from there. A `beliefs`
  record (after the step it names) replaces that step's beliefs: the executive asks for one when
  it pauses before a step after fixes or an in-place turn changed what it believes, so that a
  resume starts from there. During a run the records come from the executive's event stream
  (`follow`: StepMoving, StepCompleted, BeliefsSaved; runtime/events.py).
  Every record is flushed and fsync'ed before `record_step` returns, so a record that exists was
  completed; a process killed mid-write leaves at most a torn last line, which is ignored.
- `plan.yaml`: a copy of the plan file the run was started with.
- `recording.rrd`: the rerun recording (written by `runtime/records/recorder.py`; `Journal` only names it).
  Each resume records to a new file (`recording-2.rrd`, `recording-3.rrd`, ...) so that nothing
  recorded before is overwritten; `recording_files(run_dir)` lists them in order.

One process at a time may hold a journal open (an advisory lock on POSIX).
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from plans.fields import (
    MAX_LINE_BYTES,
    DataFileError,
    FieldReader,
    key_path,
    one_line,
    read_bounded,
    write_atomic,
)
from runtime.events import BeliefsSaved, EventStream, StepCompleted, StepMoving, StepStopped
from runtime.execution.uncertainty import Belief
from runtime.records.session_inputs import SessionInputs, read_inputs

try:  # POSIX only; on other systems two processes are not kept from sharing a run folder
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

JOURNAL_FORMAT = "micad-journal/1"
JOURNAL_NAME = "journal.jsonl"
PLAN_COPY_NAME = "plan.yaml"
RECORDING_NAME = "recording.rrd"
DEFAULT_ROOT = "runs"
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")
_NOTES = ("wall_time", "reason")
_RECORDING_FILE = re.compile(r"^recording(?:-([0-9]+))?\.rrd$")


class JournalError(DataFileError):
    """A run folder that cannot be resumed; the message names the file, line and problem."""


@dataclass(frozen=True)
class JournalHeader:
    plan_name: str
    plan_hash: str
    robots: tuple[str, ...]
    created: str  # ISO-8601, UTC


@dataclass(frozen=True)
class StepRecord:
    """One completed step: `step` is the plan's step index, `time_s` seconds since the run began
    (executive clock), `beliefs` one per robot in the header's order, `extra` whatever else the
    executive saved (JSON values)."""

    step: int
    time_s: float
    beliefs: tuple[Belief, ...]
    wall_time: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)

    def belief(self, robot_id: str) -> Belief:
        for b in self.beliefs:
            if b.robot_id == robot_id:
                return b
        raise KeyError(robot_id)


@dataclass(frozen=True)
class JournalContents:
    """What a journal file holds. `torn_bytes` > 0 when the last line was cut short (ignored);
    `good_length` is the byte length of the complete lines."""

    path: Path
    header: JournalHeader
    steps: tuple[StepRecord, ...]
    resumes: int
    good_length: int
    torn_bytes: int
    in_progress: int | None = None  # a step started and not completed (the last `start`)
    elapsed_s: float = 0.0  # the run clock at the latest record (s): where a resume goes on
    inputs: tuple[SessionInputs, ...] = ()  # the sessions' inputs, in order (older runs: none)
    #: Where the robots stood when the run stopped during step `in_progress` (None: not said).
    stopped: tuple[Belief, ...] | None = None

    @property
    def last(self) -> StepRecord | None:
        return self.steps[-1] if self.steps else None


def run_dir_name(plan_name: str, now: datetime) -> str:
    """`20250101T120000Z-open`: UTC timestamp, then the plan name made safe for file names."""
    stamp = now.astimezone(UTC).strftime("%Y%m%dT%H%M%SZ")
    safe = _UNSAFE.sub("-", plan_name).strip("-.") or "plan"
    return f"{stamp}-{safe}"


class Journal:
    """An open run folder; `create` starts a run, `open_resume` continues one.

    `last` is the last completed step (None before the first); `in_progress` a step whose motions
    were sent but which was not completed (after a resume: the robots may be anywhere along it).
    `record_start` / `record_step` append the next records.
    """

    def __init__(
        self,
        run_dir: Path,
        header: JournalHeader,
        last: StepRecord | None,
        fd: int,
        session: int = 1,
        in_progress: int | None = None,
        elapsed_s: float = 0.0,
    ) -> None:
        self.run_dir = run_dir
        self.header = header
        self.last = last
        self.in_progress = in_progress
        # The run's clock (s since it began) at its latest record: a resumed session's recording
        # continues from here, so the `time` line goes forward across sessions.
        self.elapsed_s = float(elapsed_s)
        self.session = session  # 1 for the first run, k + 1 after the k-th resume
        self._fd: int | None = fd

    # -- paths ---------------------------------------------------------------------------------
    @property
    def path(self) -> Path:
        return self.run_dir / JOURNAL_NAME

    @property
    def plan_copy(self) -> Path:
        return self.run_dir / PLAN_COPY_NAME

    @property
    def recording_path(self) -> Path:
        """Where this session records: `recording.rrd`, then `recording-2.rrd` after a resume..."""
        return self.run_dir / recording_name(self.session)

    # -- opening -------------------------------------------------------------------------------
    @classmethod
    def create(
        cls,
        plan_file: str | os.PathLike,
        *,
        plan_name: str,
        plan_hash: str,
        robot_ids: Iterable[str],
        root: str | os.PathLike = DEFAULT_ROOT,
        now: datetime | None = None,
    ) -> Journal:
        """Make a new run folder under `root` with a copy of `plan_file` and the journal header."""
        now = now or datetime.now(UTC)
        header = JournalHeader(
            plan_name=plan_name,
            plan_hash=plan_hash,
            robots=tuple(robot_ids),
            created=now.astimezone(UTC).isoformat(),
        )
        if len(set(header.robots)) != len(header.robots) or not header.robots:
            raise ValueError(f"robot ids must be distinct and non-empty, got {header.robots}")
        try:
            with open(
                plan_file, encoding="utf-8", newline=""
            ) as f:  # verbatim, line endings included
                plan_text = f.read()
        except (OSError, UnicodeDecodeError) as exc:
            raise JournalError(
                f"{plan_file}: cannot copy the plan into the run folder ({exc})"
            ) from None
        run_dir = _new_dir(Path(root), run_dir_name(plan_name, now))
        write_atomic(run_dir / PLAN_COPY_NAME, plan_text)
        fd = os.open(
            run_dir / JOURNAL_NAME, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_APPEND, 0o644
        )
        journal = cls(run_dir, header, None, fd)
        journal._lock()
        journal._append(
            {
                "kind": "run",
                "format": JOURNAL_FORMAT,
                "plan_name": plan_name,
                "plan_hash": plan_hash,
                "robots": list(header.robots),
                "created": header.created,
                "plan_file": PLAN_COPY_NAME,
            }
        )
        _fsync_dir(run_dir)
        return journal

    @classmethod
    def open_resume(
        cls, run_dir: str | os.PathLike, *, plan_hash: str, robot_ids: Iterable[str] | None = None
    ) -> Journal:
        """Reopen `run_dir` to continue it. `last` is the last completed step and its beliefs.

        Raises JournalError when the journal is missing, corrupt before its last line, made for a
        plan with another hash, or (when `robot_ids` is given) for other robots. A torn last line is
        cut off so that the next record starts on a line of its own.
        """
        contents = check_resume(run_dir, plan_hash=plan_hash, robot_ids=robot_ids)
        h = contents.header
        fd = os.open(contents.path, os.O_WRONLY | os.O_APPEND)
        journal = cls(
            Path(run_dir),
            h,
            contents.last,
            fd,
            session=contents.resumes + 2,
            in_progress=contents.in_progress,
            elapsed_s=contents.elapsed_s,
        )
        try:
            journal._lock()
            if contents.torn_bytes:
                os.ftruncate(fd, contents.good_length)
                os.fsync(fd)
            journal._append(
                {
                    "kind": "resume",
                    "after_step": None if contents.last is None else contents.last.step,
                    "in_progress": contents.in_progress,
                    "wall_time": _now_iso(),
                    "torn_bytes_dropped": contents.torn_bytes,
                }
            )
        except BaseException:
            journal.close()
            raise
        return journal

    # -- writing -------------------------------------------------------------------------------
    def next_step(self, first: int = 0) -> int:
        """The step to do next: the one after the last completed, or `first`."""
        return first if self.last is None else self.last.step + 1

    def record_start(self, step: int, time_s: float) -> None:
        """Step `step`'s motions are about to be sent (durable before returning)."""
        if self.last is not None and step != self.last.step + 1:
            raise ValueError(
                f"step {step} does not follow the last completed step {self.last.step}"
            )
        if not math.isfinite(time_s):
            raise ValueError(f"non-finite time {time_s}")
        self._append(
            {"kind": "start", "step": int(step), "time_s": float(time_s), "wall_time": _now_iso()}
        )
        self.in_progress = int(step)
        self.elapsed_s = max(self.elapsed_s, float(time_s))

    def record_stopped(self, step: int, beliefs: Iterable[Belief], time_s: float, reason: str):
        """The run stopped during step `step` (the one in progress) with the robots at
        `beliefs` (durable before returning)."""
        beliefs = tuple(beliefs)
        if step != self.in_progress or tuple(b.robot_id for b in beliefs) != self.header.robots:
            raise ValueError(f"stopped in step {step}: not the step in progress or other robots")
        self._append(
            {
                "kind": "stopped",
                "step": int(step),
                "time_s": float(time_s),
                "wall_time": _now_iso(),
                "reason": str(reason),
                "beliefs": _beliefs_dict(beliefs),
            }
        )
        self.elapsed_s = max(self.elapsed_s, float(time_s))

    def record_inputs(self, inputs: SessionInputs) -> None:
        """What this session runs with (durable before returning)."""
        self._append({"kind": "inputs", **inputs.to_json(), "wall_time": _now_iso()})

    def record_end(self, time_s: float, state: str) -> None:
        """This session is over in `state` at `time_s` (run clock): a resume continues the
        clock from here rather than from the last completed step."""
        if not math.isfinite(time_s):
            raise ValueError(f"non-finite time {time_s}")
        self._append(
            {"kind": "end", "time_s": float(time_s), "state": str(state), "wall_time": _now_iso()}
        )
        self.elapsed_s = max(self.elapsed_s, float(time_s))

    def record_step(
        self,
        step: int,
        beliefs: Iterable[Belief],
        time_s: float,
        extra: Mapping[str, Any] | None = None,
    ) -> StepRecord:
        """Append the record of completed step `step` and make it durable (flush + fsync) before
        returning. Steps must follow each other (`last.step + 1`)."""
        beliefs = tuple(beliefs)
        ids = tuple(b.robot_id for b in beliefs)
        if ids != self.header.robots:
            raise ValueError(
                f"beliefs are for robots {ids}, the journal is for {self.header.robots}"
            )
        if self.last is not None and step != self.last.step + 1:
            raise ValueError(
                f"step {step} does not follow the last completed step {self.last.step}"
            )
        values = [time_s] + [v for b in beliefs for v in (b.x_m, b.y_m, b.heading_rad, b.radius_m)]
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"non-finite value in step {step}: {beliefs}, time {time_s}")
        record = StepRecord(
            step=int(step),
            time_s=float(time_s),
            beliefs=beliefs,
            wall_time=_now_iso(),
            extra=dict(extra or {}),
        )
        line: dict[str, Any] = {
            "kind": "step",
            "step": record.step,
            "time_s": record.time_s,
            "wall_time": record.wall_time,
            "beliefs": _beliefs_dict(beliefs),
        }
        if record.extra:
            line["extra"] = record.extra
        self._append(line)
        self.last = record
        self.in_progress = None
        self.elapsed_s = max(self.elapsed_s, record.time_s)
        return record

    def record_beliefs(
        self, after_step: int, beliefs: Iterable[Belief], time_s: float, reason: str = ""
    ) -> StepRecord:
        """The robots now stand at `beliefs` (fixes or turns since completed step `after_step`,
        which must be the last one); durable before returning. Returns the updated last step."""
        beliefs = tuple(beliefs)
        if self.last is None or after_step != self.last.step:
            raise ValueError(f"beliefs after step {after_step}: not the last completed step")
        if tuple(b.robot_id for b in beliefs) != self.header.robots:
            raise ValueError(f"beliefs are for other robots than {self.header.robots}")
        values = [time_s] + [v for b in beliefs for v in (b.x_m, b.y_m, b.heading_rad, b.radius_m)]
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"non-finite value in beliefs after step {after_step}: {beliefs}")
        self._append(
            {
                "kind": "beliefs",
                "after_step": int(after_step),
                "time_s": float(time_s),
                "wall_time": _now_iso(),
                "reason": str(reason),
                "beliefs": _beliefs_dict(beliefs),
            }
        )
        self.last = replace(self.last, beliefs=beliefs)
        self.elapsed_s = max(self.elapsed_s, float(time_s))
        return self.last

    def follow(self, events: EventStream) -> None:
        """Keep the records `events` carries (runtime/events.py): StepMoving -> `start`,
        StepCompleted -> `step`, BeliefsSaved -> `beliefs`, each durable before the event's
        publisher goes on."""
        events.subscribe(lambda e: self.record_start(e.step, e.time_s), StepMoving)
        events.subscribe(
            lambda e: self.record_step(e.step, e.beliefs, e.time_s, extra=e.extra), StepCompleted
        )
        events.subscribe(
            lambda e: self.record_beliefs(e.after_step, e.beliefs, e.time_s, e.reason),
            BeliefsSaved,
        )
        events.subscribe(
            lambda e: self.record_stopped(e.step, e.beliefs, e.time_s, e.reason), StepStopped
        )

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # also releases the lock
            self._fd = None

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _append(self, obj: Mapping[str, Any]) -> None:
        if self._fd is None:
            raise ValueError("journal is closed")
        data = (json.dumps(obj, allow_nan=False, separators=(",", ":")) + "\n").encode("utf-8")
        view = memoryview(data)
        while view:  # O_APPEND: each write lands at the end; a short write continues the same line
            n = os.write(self._fd, view)
            view = view[n:]
        os.fsync(self._fd)

    def _lock(self) -> None:
        if fcntl is None or self._fd is None:
            return
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.close()
            raise JournalError(f"{self.path}: in use by another micad run; stop it first") from None


def check_resume(
    run_dir: str | os.PathLike, *, plan_hash: str, robot_ids: Iterable[str] | None = None
) -> JournalContents:
    """The journal of `run_dir`, read without changing it, refused (JournalError) when it was
    made for a plan with another hash or (when `robot_ids` is given) for other robots."""
    contents = read_journal(run_dir)
    h = contents.header
    if h.plan_hash != plan_hash:
        raise JournalError(
            f"{contents.path}: the run was made for plan {h.plan_name!r} with hash {h.plan_hash[:16]}..., "
            f"not for this plan (hash {plan_hash[:16]}...); resume with the plan it was started with "
            f"({Path(run_dir) / PLAN_COPY_NAME})"
        )
    if robot_ids is not None and tuple(robot_ids) != h.robots:
        raise JournalError(
            f"{contents.path}: the run was made for robots {list(h.robots)}, "
            f"not {list(robot_ids)}; use the fleet it was started with"
        )
    return contents


def read_journal(run_dir: str | os.PathLike) -> JournalContents:
    """Read and validate a run folder's journal without changing it."""
    path = Path(run_dir) / JOURNAL_NAME
    if not Path(run_dir).is_dir():
        raise JournalError(f"{run_dir}: no such run folder")
    if not os.path.lexists(path):
        raise JournalError(
            f"{path}: no journal in this folder; expected a run folder made by micad run"
        )
    data = read_bounded(path, "journal", JournalError)  # a FIFO or /dev/zero: one line, no hang
    good_length = data.rfind(b"\n") + 1
    lines = data[:good_length].split(b"\n")[:-1]
    if not lines:
        raise JournalError(
            f"{path}: no complete header line (the run was stopped before it began); "
            f"start a new run instead"
        )
    records = _Records(_read_header(path, lines[0]))
    for n, raw in enumerate(lines[1:], start=2):
        r = FieldReader(f"{path}: line {n}", JournalError)
        records.take(r, _parse_line(r, raw))
    return JournalContents(
        path=path,
        header=records.header,
        steps=tuple(records.steps),
        resumes=records.resumes,
        good_length=good_length,
        torn_bytes=len(data) - good_length,
        in_progress=records.in_progress,
        elapsed_s=records.elapsed,
        inputs=tuple(records.inputs),
        stopped=records.stopped,
    )


class _Records:
    """The journal's records after its header, taken in order (`read_journal`)."""

    KINDS = ("start", "step", "resume", "beliefs", "end", "inputs", "stopped")

    def __init__(self, header: JournalHeader):
        self.header = header
        self.steps: list[StepRecord] = []
        self.resumes = 0
        self.in_progress: int | None = None
        self.elapsed = 0.0
        self.inputs: list[SessionInputs] = []
        self.stopped: tuple[Belief, ...] | None = None

    def take(self, r: FieldReader, obj: dict) -> None:
        kind = r.string(obj.get("kind"), "kind", choices=self.KINDS)
        if kind == "inputs":
            self.inputs.append(read_inputs(r, obj))
        elif kind == "resume":
            self.resumes += 1
        elif kind == "end":
            r.mapping(obj, "", required=("kind", "time_s"), optional=("state", "wall_time"))
        elif kind == "stopped":
            r.mapping(obj, "", required=("kind", "step", "time_s", "beliefs"), optional=_NOTES)
            if r.integer(obj["step"], "step", minimum=0) != self.in_progress:
                r.fail("step", f"expected the step in progress ({self.in_progress})")
            self.stopped = _read_beliefs(r, obj["beliefs"], self.header)
        elif kind == "beliefs":
            r.mapping(
                obj, "", required=("kind", "after_step", "time_s", "beliefs"), optional=_NOTES
            )
            after = r.integer(obj["after_step"], "after_step", minimum=0)
            if not self.steps or after != self.steps[-1].step:
                r.fail("after_step", f"expected the last completed step, got {after}")
            beliefs = _read_beliefs(r, obj["beliefs"], self.header)
            self.steps[-1] = replace(self.steps[-1], beliefs=beliefs)
        elif kind == "start":
            r.mapping(obj, "", required=("kind", "step", "time_s"), optional=("wall_time",))
            self.in_progress, self.stopped = self._next(r, obj["step"]), None
        else:
            rec = _read_step(r, obj, self.header)
            self._next(r, rec.step)
            self.steps.append(rec)
            self.in_progress, self.stopped = None, None
        if "time_s" in obj and kind not in ("inputs", "resume"):
            self.elapsed = max(self.elapsed, r.number(obj["time_s"], "time_s"))

    def _next(self, r: FieldReader, value: Any) -> int:
        """`value` as the step after the last completed one."""
        step = r.integer(value, "step", minimum=0)
        if self.steps and step != self.steps[-1].step + 1:
            last = self.steps[-1].step
            r.fail("step", f"expected step {last + 1} after step {last}, got {step}")
        return step


def recording_name(session: int) -> str:
    return (
        RECORDING_NAME
        if session == 1
        else f"{Path(RECORDING_NAME).stem}-{session}{Path(RECORDING_NAME).suffix}"
    )


def recording_files(run_dir: str | os.PathLike) -> list[Path]:
    """The run folder's recordings in the order they were made (first run, then each resume)."""
    sessions = []
    for p in Path(run_dir).glob("recording*.rrd"):
        m = _RECORDING_FILE.match(p.name)
        if m:
            sessions.append((int(m.group(1) or 1), p))
    return [p for _, p in sorted(sessions)]


def _parse_line(r: FieldReader, raw: bytes) -> dict:
    if len(raw) > MAX_LINE_BYTES["journal"]:
        r.fail(
            "",
            f"a line of {len(raw)} bytes (at most {MAX_LINE_BYTES['journal']}); the journal is damaged",
        )
    try:
        obj = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError, or a 5000-digit number
        r.fail("", f"not a JSON record ({one_line(str(exc))}); the journal is damaged")
    except RecursionError:
        r.fail("", "not a JSON record (nested too deeply); the journal is damaged")
    if not isinstance(obj, dict):
        r.fail("", "expected a JSON object")
    return obj


def _read_header(path: Path, raw: bytes) -> JournalHeader:
    r = FieldReader(f"{path}: line 1", JournalError)
    obj = _parse_line(r, raw)
    d = r.mapping(
        obj,
        "",
        required=("kind", "format", "plan_name", "plan_hash", "robots", "created"),
        optional=("plan_file",),
    )
    if d["kind"] != "run" or d["format"] != JOURNAL_FORMAT:
        r.fail(
            "format",
            f"expected a {JOURNAL_FORMAT} header, got kind {d['kind']!r}, format {d['format']!r}",
        )
    robots = tuple(
        r.string(x, key_path("robots", i))
        for i, x in enumerate(r.sequence(d["robots"], "robots", min_length=1))
    )
    if not isinstance(d["plan_hash"], str):
        r.fail("plan_hash", "expected a string")
    return JournalHeader(
        plan_name=r.string(d["plan_name"], "plan_name"),
        plan_hash=d["plan_hash"],
        robots=robots,
        created=r.string(d["created"], "created"),
    )


def _read_step(r: FieldReader, obj: dict, header: JournalHeader) -> StepRecord:
    d = r.mapping(
        obj, "", required=("kind", "step", "time_s", "beliefs"), optional=("wall_time", "extra")
    )
    step = r.integer(d["step"], "step", minimum=0)
    time_s = r.number(d["time_s"], "time_s")
    beliefs = _read_beliefs(r, d["beliefs"], header)
    extra = d.get("extra") or {}
    if not isinstance(extra, dict):
        r.fail("extra", "expected a mapping")
    wall = d.get("wall_time") or ""
    return StepRecord(
        step=step, time_s=time_s, beliefs=tuple(beliefs), wall_time=str(wall), extra=extra
    )


def _beliefs_dict(beliefs: Iterable[Belief]) -> dict[str, dict[str, float]]:
    return {
        b.robot_id: {
            "x_m": b.x_m,
            "y_m": b.y_m,
            "heading_rad": b.heading_rad,
            "radius_m": b.radius_m,
            "heading_bound_rad": b.heading_bound_rad,
        }
        for b in beliefs
    }


def _read_beliefs(r: FieldReader, value: Any, header: JournalHeader) -> tuple[Belief, ...]:
    bd = r.mapping(value, "beliefs", required=header.robots)
    beliefs = []
    for rid in header.robots:
        p = key_path("beliefs", rid)
        b = r.mapping(
            bd[rid],
            p,
            required=("x_m", "y_m", "heading_rad", "radius_m"),
            optional=("heading_bound_rad",),
        )
        beliefs.append(
            Belief(
                rid,
                r.number(b["x_m"], key_path(p, "x_m")),
                r.number(b["y_m"], key_path(p, "y_m")),
                r.number(b["heading_rad"], key_path(p, "heading_rad")),
                r.number(b["radius_m"], key_path(p, "radius_m"), non_negative=True),
                r.number(
                    b.get("heading_bound_rad", 0.0),
                    key_path(p, "heading_bound_rad"),
                    non_negative=True,
                ),
            )
        )
    return tuple(beliefs)


def _new_dir(root: Path, name: str) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    for n in range(1, 1000):  # two runs started in the same second get -2, -3, ...
        candidate = root / (name if n == 1 else f"{name}-{n}")
        try:
            candidate.mkdir()
        except FileExistsError:
            continue
        _fsync_dir(root)
        return candidate
    raise JournalError(f"{root}: cannot make a run folder named {name} (too many runs this second)")


def _fsync_dir(path: Path) -> None:
    # Makes the new directory entries themselves durable (not only the files' contents).
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows cannot open directories
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _now_iso() -> str:
    return datetime.now(UTC).isoformat()
