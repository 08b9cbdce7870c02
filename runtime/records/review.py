"""Reading a run's recording back: what happened, from the `.rrd` alone.

The recording is read with `rerun.chunk.RrdReader` (entity paths: see `runtime/records/recorder.py`).
A run killed with SIGKILL leaves a file without rerun's footer, possibly with a torn last
message; such a file is first salvaged with the rerun CLI shipped with rerun-sdk
(`rerun rrd merge --continue-on-error`) into a temporary copy, and the review says it was cut short.

A resumed run records each session in a file of its own (`recording.rrd`, `recording-2.rrd`,
...: see `runtime/records/journal.py`), each on its own clock. Read as one run (a run folder), the sessions
are joined end to end so that both timelines only go forward: a session that starts before the
previous one ended (its `time` continues from the last completed step, not from the end of the
pause and the resting truth logged after it) is shifted to start where the previous one ended,
and what a session logged before its first step (at step 0, by recorders that were not told
where the run resumed) is put at the step the previous session ended on. The run's identity
(run, plan name, start) is the first session's: a resume given the run folder's plan copy is
still the run of the plan it was made for.

A run killed within its first moments leaves little: the recorder writes the run's identity (run
name, robots, start time) before anything else, then the plan. A cut-short micad recording
(rerun's application id `micad`) is reviewed with whatever of these it holds, down to nothing
but rerun's file header, and the review says how far the run got (`RunReview.note`); a
recording of another application, or a complete one without micad's properties, is refused.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import pyarrow as pa

from plans.fields import DataFileError
from runtime.records.journal import recording_files
from runtime.records.recorder import APPLICATION_ID, PROPERTIES
from runtime.run_output import format_mm

#: Seconds the salvage of a cut-short recording may take.
SALVAGE_TIMEOUT_S = 120.0
_NS = 1e-9
#: An .rrd file starts with this magic and a 12-byte header in all; nothing more: killed before
#: the first message reached the file.
_RRD_MAGIC = b"RRF"
_RRD_HEADER_BYTES = 12
#: Keys of the recording info (`props[""]`) that review adds itself.
APPLICATION_KEY, HEADER_ONLY_KEY = "application_id", "header_only"


class ReviewError(DataFileError):
    """A recording that cannot be read; the CLI prints it in one line and exits 2."""


@dataclass(frozen=True)
class Row:
    """One logged row of one entity: its timelines (step, time_s; None when static) and values."""

    entity: str
    step: int | None
    time_s: float | None
    values: Mapping[str, Any]
    order: bytes = b""  # rerun's row id: log order


@dataclass(frozen=True)
class RunReview:
    """What a recording says about a run (units: seconds, metres, radians)."""

    path: str
    run_name: str | None
    plan_name: str | None
    plan_hash: str | None
    scene: str | None
    robots: tuple[str, ...]
    steps: int | None
    steps_done: int
    duration_s: float
    state: str | None
    state_changes: tuple[dict[str, Any], ...]
    rejected_fixes: tuple[dict[str, Any], ...]
    warnings: tuple[str, ...]
    max_disc_radius_m: dict[str, float]
    final: dict[str, Any]
    sim_final: dict[str, Any]
    truncated: bool
    fixes: dict[str, int] = field(default_factory=dict)
    smallest_slack_margin_m: float | None = None
    guarantee_held: bool | None = None
    started_utc: str | None = None
    note: str | None = None  # how far a run killed at its very start got (else None)
    step_kinds: dict[str, int] | None = None  # steps of each kind (None: not recorded)
    sessions: int = 1  # recordings read: the first run and each resume
    #: Each session's fleet, rig and robots as the run folder's journal names them (none for a
    #: lone recording or an older run).
    session_inputs: tuple[str, ...] = ()
    running: bool = False  # a `micad run` holds the run folder: the run is still going
    entities: tuple[str, ...] = field(default=(), repr=False)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("entities")
        d["robots"] = list(self.robots)
        d["state_changes"] = list(self.state_changes)
        d["rejected_fixes"] = list(self.rejected_fixes)
        d["warnings"] = list(self.warnings)
        return d


def recording_paths(path: str | os.PathLike) -> list[Path]:
    """The recordings `path` names: the file itself, or every recording of a run folder in order."""
    path = Path(path)
    if path.is_dir():
        found = recording_files(path)
        if not found:
            raise ReviewError(f"{path}: no recording in this folder; expected recording.rrd")
        return found
    if not path.is_file():
        raise ReviewError(f"{path}: no such recording")
    return [path]


def read_rows(path: str | os.PathLike) -> tuple[list[Row], dict[str, dict[str, Any]], bool]:
    """Every row of the recording(s) at `path` in log order, the recording properties by name,
    and whether a file was cut short (never closed: the run was killed)."""
    rows: list[Row] = []
    props: dict[str, dict[str, Any]] = {}
    truncated = False
    for p in recording_paths(path):
        r, pr, cut = _read_one(p)
        rows.extend(_after(rows, r))
        for name, values in pr.items():  # the first session says who the run is
            known = props.setdefault(name, {})
            for key, value in values.items():
                known.setdefault(key, value)
        truncated = truncated or cut
    return rows, props, truncated


def _after(before: list[Row], session: list[Row]) -> list[Row]:
    """`session`'s rows joined after the rows `before` (earlier sessions): shifted in time so it
    starts no earlier than they ended, and no row put before the step they ended on."""
    times = [r.time_s for r in before if r.time_s is not None]
    steps = [r.step for r in before if r.step is not None]
    if not times and not steps:
        return session
    end_s = max(times, default=0.0)
    end_step = max(steps, default=0)
    starts = [r.time_s for r in session if r.time_s is not None]
    shift = max(0.0, end_s - min(starts)) if starts else 0.0
    out = []
    for r in session:
        time_s = None if r.time_s is None else r.time_s + shift
        step = None if r.step is None else max(r.step, end_step)
        out.append(
            r if (time_s, step) == (r.time_s, r.step) else replace(r, time_s=time_s, step=step)
        )
    return out


def _read_one(path: Path) -> tuple[list[Row], dict[str, dict[str, Any]], bool]:
    try:
        rows, props, complete = _read(path)
        return rows, props, not complete
    except (RuntimeError, ValueError, OSError) as first:
        if _header_only(path):  # nothing to salvage: the run was killed as it opened the file
            return [], {"": {HEADER_ONLY_KEY: True}}, True
        with tempfile.TemporaryDirectory(prefix="micad-review-") as tmp:
            salvaged = Path(tmp) / "salvaged.rrd"
            if not _salvage(path, salvaged):
                raise ReviewError(
                    f"{path}: not a readable rerun recording ({_one_line(first)})"
                ) from None
            try:
                rows, props, _ = _read(salvaged)
            except (RuntimeError, ValueError, OSError):
                raise ReviewError(
                    f"{path}: not a readable rerun recording ({_one_line(first)})"
                ) from None
            return rows, props, True


def review_recording(path: str | os.PathLike) -> RunReview:
    """Summarise the run recorded at `path` (a `.rrd` file, or a run folder: all its recordings)."""
    return review_read(path, *read_rows(path))


def review_read(
    path: str | os.PathLike,
    rows: list[Row],
    props: dict[str, dict[str, Any]],
    truncated: bool,
) -> RunReview:
    """The review of rows read from `path` (`read_rows`), with what the run folder's journal
    says of each session's inputs."""
    review = review_rows(path, rows, props, truncated)
    running = truncated and _still_going(path)
    return replace(review, session_inputs=_journal_inputs(path), running=running)


def _still_going(path: str | os.PathLike) -> bool:
    """Whether a `micad run` holds the journal of the run folder at (or holding) `path` (its
    advisory lock, runtime/records/journal.py): a recording not closed yet is then not cut short."""
    from runtime.records.journal import JOURNAL_NAME

    journal = (Path(path) if Path(path).is_dir() else Path(path).parent) / JOURNAL_NAME
    try:
        import fcntl
    except ImportError:  # pragma: no cover - no locks, no way to tell
        return False
    try:
        fd = os.open(journal, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def review_rows(
    path: str | os.PathLike,
    rows: list[Row],
    props: dict[str, dict[str, Any]],
    truncated: bool,
) -> RunReview:
    """The review of what `read_rows(path)` returned (read once, for the text and a picture)."""
    meta = props.get(PROPERTIES)
    info = props.get("", {})
    ours = info.get(APPLICATION_KEY) == APPLICATION_ID or info.get(HEADER_ONLY_KEY)
    if meta is None and not (truncated and ours):
        raise ReviewError(
            f"{path}: not a micad run recording (no `{PROPERTIES}` properties: the plan "
            f"was never logged)"
        )
    meta = dict(meta or {})
    note = None
    if meta.get("plan_name") is None:
        note = (
            "killed as it opened the recording: nothing was written but the file header"
            if info.get(HEADER_ONLY_KEY)
            else "killed before it logged its identity: only rerun's recording header was written"
            if "run_name" not in meta
            else "killed before it logged its plan: only the run's identity was written"
        )
        meta["plan_name"] = _journal_plan_name(path)  # the run folder's journal still knows it
    times = [r.time_s for r in rows if r.time_s is not None]
    state_changes, rejected, warns = _event_lines([r for r in rows if r.entity == "events"])
    done = [
        r.values["steps_done"]
        for r in rows
        if r.entity == "plots/progress" and "steps_done" in r.values
    ]
    radii: dict[str, float] = {}
    for r in rows:
        if r.entity.startswith("plots/disc_radius/") and "Scalars:scalars" in r.values:
            rid = r.entity.rsplit("/", 1)[1]
            radii[rid] = max(radii.get(rid, 0.0), float(r.values["Scalars:scalars"]))
    summary: dict[str, Any] = {}
    for r in rows:  # the last session's summary wins
        if r.entity == "summary":
            summary = dict(r.values)
    sim_final = {k.split(".", 1)[1]: v for k, v in summary.items() if k.startswith("sim.")}
    final = {k: v for k, v in summary.items() if not k.startswith("sim.")}
    state = state_changes[-1]["to"] if state_changes else final.get("state")
    fixes, margins, uncertified = _fixes_and_margins(rows)
    held = final.get("guarantee_held")
    if held is None and (margins or uncertified):
        held = not uncertified
    return RunReview(
        path=str(path),
        run_name=info.get("RecordingInfo:name") or meta.get("run_name"),
        plan_name=meta.get("plan_name"),
        plan_hash=meta.get("plan_hash"),
        scene=meta.get("scene"),
        robots=tuple(meta.get("robots") or ()),
        steps=meta.get("steps"),
        steps_done=int(max(done)) if done else 0,
        duration_s=max(times) if times else 0.0,
        state=state,
        state_changes=state_changes,
        rejected_fixes=rejected,
        warnings=warns,
        max_disc_radius_m=radii,
        final=final,
        sim_final=sim_final,
        truncated=truncated,
        fixes=fixes,
        smallest_slack_margin_m=min(margins) if margins else None,
        guarantee_held=None if held is None else bool(held) and not uncertified,
        started_utc=meta.get("started_utc"),
        note=note,
        step_kinds=_step_kinds(meta),
        sessions=len(recording_paths(path)),
        entities=tuple(sorted({r.entity for r in rows})),
    )


def _event_lines(events: list[Row]) -> tuple[tuple[dict, ...], tuple[dict, ...], tuple[str, ...]]:
    """The state changes, the rejected fixes and the warnings of the event log."""
    state_changes = tuple(
        {
            "step": r.step,
            "time_s": r.time_s,
            "from": r.values.get("from_state") or None,
            "to": r.values.get("to_state"),
            "reason": r.values.get("reason"),
        }
        for r in events
        if r.values.get("kind") == "state"
    )
    rejected = tuple(
        {
            "step": r.step,
            "time_s": r.time_s,
            "robot_id": r.values.get("robot_id"),
            "reason": r.values.get("TextLog:text"),
        }
        for r in events
        if r.values.get("kind") == "fix-rejected"
    )
    warns = tuple(
        f"step {r.step}: {r.values.get('TextLog:text')}"
        for r in events
        if r.values.get("TextLog:level") in ("WARN", "ERROR", "CRITICAL")
        and r.values.get("kind") not in ("fix-rejected", "state")
    )
    return state_changes, rejected, warns


def _fixes_and_margins(rows: list[Row]) -> tuple[dict[str, int], list[float], bool]:
    """Fix requests by status, the slack margins of certified robot-steps with a claim, and
    whether any step moved uncertified."""
    fixes = {"asked": 0, "accepted": 0, "rejected": 0, "none": 0}
    margins, uncertified = [], False
    for r in rows:
        if r.entity.startswith("fixes/") and r.values.get("status") in fixes:
            fixes["asked"] += 1
            fixes[r.values["status"]] += 1
        elif r.entity.startswith("guarantee/") and "margin_m" in r.values:
            decision = r.values.get("decision")
            if decision == "overridden":
                uncertified = True
            elif decision != "pause" and r.values.get("claim") != "none":
                margins.append(float(r.values["margin_m"]))
    return fixes, margins, uncertified


def _step_kinds(meta: Mapping[str, Any]) -> dict[str, int] | None:
    """Steps of each kind from the recorded `step_kinds` (older recordings have none)."""
    kinds = meta.get("step_kinds")
    if not kinds:
        return None
    from plans.step_counts import count_steps

    return dict(count_steps([kinds] if isinstance(kinds, str) else kinds).kinds)


def step_counts(rv: RunReview):
    """The plan's step counts (`plans.step_counts.StepCounts`) as the recording says them, or
    None when it does not say how many steps there are."""
    from plans.step_counts import StepCounts

    if rv.steps is None:
        return None
    return StepCounts.from_json({"steps": rv.steps, "step_kinds": rv.step_kinds})


def _journal_plan_name(path: str | os.PathLike) -> str | None:
    """The plan name in the journal of the run folder at (or holding) `path`, if readable."""
    from runtime.records.journal import JOURNAL_NAME, JournalError, read_journal

    folder = Path(path) if Path(path).is_dir() else Path(path).parent
    if not (folder / JOURNAL_NAME).is_file():
        return None
    try:
        return read_journal(folder).header.plan_name
    except (JournalError, OSError):
        return None


def _journal_inputs(path: str | os.PathLike) -> tuple[str, ...]:
    """`session k: fleet F (robots on the wire), rig R` per session of the run folder at (or
    holding) `path`, from its journal; () when there is none or it says nothing of them."""
    from runtime.records.journal import JOURNAL_NAME, JournalError, read_journal

    folder = Path(path) if Path(path).is_dir() else Path(path).parent
    if not (folder / JOURNAL_NAME).is_file():
        return ()
    try:
        inputs = read_journal(folder).inputs
    except (JournalError, OSError):
        return ()
    return tuple(f"session {i.session}: {i.describe()}" for i in inputs)


def format_review(rv: RunReview) -> str:
    """The review as text for a person."""
    shown = (
        "  (the run is still going: showing what it recorded so far)"
        if rv.running
        else "  (cut short: the run was killed; showing what was saved)"
        if rv.truncated
        else ""
    )
    lines = [f"recording: {rv.path}{shown}"]
    if rv.note:
        lines.append(f"note:      the run was {rv.note}")
    lines.append(
        f"run:       {rv.run_name or '?'}"
        + (f" (started {rv.started_utc})" if rv.started_utc else "")
    )
    lines.append(
        f"plan:      {rv.plan_name or '?'} (scene {rv.scene or '?'}, hash {(rv.plan_hash or '?')[:12]})"
    )
    lines.append(f"robots:    {', '.join(rv.robots) or '?'}")
    if rv.sessions > 1:
        resumes = rv.sessions - 1
        lines.append(
            f"sessions:  {rv.sessions} (the first run and {resumes} resume"
            f"{'s' if resumes > 1 else ''}, joined: step and time only go forward)"
        )
    lines.extend(f"inputs:    {line}" for line in rv.session_inputs)
    counts = step_counts(rv)
    lines.append(
        f"steps:     {counts.progress(rv.steps_done) if counts else f'{rv.steps_done} done'}"
    )
    lines.append(f"duration:  {rv.duration_s:.1f} s")
    lines.append(f"state:     {rv.state or 'unknown (no state logged)'}")
    if rv.max_disc_radius_m:
        lines.append(
            "max disc:  " + ", ".join(f"{k} {v:.4f} m" for k, v in rv.max_disc_radius_m.items())
        )
    if rv.state_changes:
        lines.append("state changes:")
        for c in rv.state_changes:
            lines.append(
                f"  {c['time_s']:8.2f} s  step {c['step']:>4}  {c['from'] or '-'} -> {c['to']}: {c['reason']}"
            )
    if rv.guarantee_held is not None:
        lines.append(
            "guarantee: "
            + ("held at every executed step" if rv.guarantee_held else "NOT held (--no-guarantee)")
        )
    margin = rv.smallest_slack_margin_m
    lines.append(
        "fixes:     "
        + ", ".join(f"{k} {v}" for k, v in rv.fixes.items())
        + "; smallest slack margin "
        + format_mm(margin)
    )
    lines.append(f"rejected fixes: {len(rv.rejected_fixes)}")
    for f in rv.rejected_fixes:
        lines.append(f"  {f['time_s']:8.2f} s  step {f['step']:>4}  {f['reason']}")
    if rv.warnings:
        lines.append(f"warnings: {len(rv.warnings)}")
        lines.extend(f"  {w}" for w in rv.warnings[:20])
        if len(rv.warnings) > 20:
            lines.append(f"  ... and {len(rv.warnings) - 20} more")
    if rv.sim_final:
        lines.append(
            "simulation (ground truth): "
            + ", ".join(f"{k} = {_fmt(v)}" for k, v in rv.sim_final.items())
        )
    elif not rv.final:
        lines.append("final errors: not recorded (the run did not finish)")
    return "\n".join(lines)


def display_available(
    env: Mapping[str, str] | None = None, platform: str | None = None
) -> tuple[bool, str]:
    """(True, "") when a viewer window can be shown here, else (False, why not)."""
    env = os.environ if env is None else env
    platform = sys.platform if platform is None else platform
    if platform.startswith(("win", "darwin")):
        return True, ""
    if env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"):
        return True, ""
    return False, (
        "no display (DISPLAY and WAYLAND_DISPLAY are unset); copy the recording to a machine "
        "with a screen and run `rerun FILE`"
    )


def viewer_command(path: str | os.PathLike) -> list[str]:
    """The command that opens the rerun viewer (shipped with rerun-sdk) on a recording."""
    return [sys.executable, "-m", "rerun_cli", str(path)]


def open_viewer(path: str | os.PathLike) -> subprocess.Popen:
    """Start the viewer on `path`, detached from this process."""
    return subprocess.Popen(
        viewer_command(path),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


# -- reading ------------------------------------------------------------------------------------
def _read(path: Path) -> tuple[list[Row], dict[str, dict[str, Any]], bool]:
    """Rows, properties, and whether the file is complete (rerun writes its footer on close; a
    killed run leaves none)."""
    from rerun.chunk import RrdReader  # imported here: the CLI starts faster without rerun

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no footer" on a cut-short file: we say so ourselves
        reader = RrdReader(path)
        try:
            reader.store()  # needs the footer's manifest
            complete = True
        except (RuntimeError, ValueError):
            complete = False
        rows: list[Row] = []
        props: dict[str, dict[str, Any]] = {}
        apps = [s.application_id for s in reader.recordings() if s.kind == "recording"]
        if apps:  # which application wrote it: identifies a micad recording with no properties
            props[""] = {APPLICATION_KEY: apps[0]}
        for chunk in reader.stream():
            entity = chunk.entity_path.lstrip("/")
            for row in _chunk_rows(entity, chunk.to_record_batch()):
                if entity == "__properties" or entity.startswith("__properties/"):
                    name = entity.partition("/")[2]
                    props.setdefault(name, {}).update(row.values)
                else:
                    rows.append(row)
    rows.sort(key=lambda r: r.order)
    return rows, props, complete


def _chunk_rows(entity: str, batch: pa.RecordBatch) -> Iterator[Row]:
    cols: dict[str, list[Any]] = {}
    index: dict[str, list[Any]] = {}  # timelines, apart: a component may share a timeline's name
    for f, col in zip(batch.schema, batch.columns):
        if pa.types.is_timestamp(col.type) or pa.types.is_duration(col.type):
            col = col.cast(pa.int64())
        kind = (f.metadata or {}).get(b"rerun:kind")
        # components are lists; without rerun's marking, a plain column is a timeline or row id
        timeline = kind in (b"index", b"control") or (kind is None and not _is_list(col.type))
        (index if timeline else cols)[f.name] = col.to_pylist()
    row_ids = index.get("rerun.controls.RowId", [b""] * batch.num_rows)
    steps = index.get("step")
    times = index.get("time")
    for i in range(batch.num_rows):
        values = {}
        for name, data in cols.items():
            v = data[i]
            if v is None:
                continue
            # A batch of one plain value (a number, a text) is that value; batches of points,
            # vectors or strips stay lists.
            single = isinstance(v, list) and len(v) == 1 and not isinstance(v[0], (list, dict))
            values[name] = v[0] if single and name not in _LIST_COMPONENTS else v
        if not values:
            continue
        step = steps[i] if steps is not None else None
        t = times[i] * _NS if times is not None and times[i] is not None else None
        yield Row(entity=entity, step=step, time_s=t, values=values, order=_order(row_ids[i]))


def _is_list(t: pa.DataType) -> bool:
    return pa.types.is_list(t) or pa.types.is_large_list(t) or pa.types.is_fixed_size_list(t)


#: Components that stay lists even with one element (they are lists by meaning).
_LIST_COMPONENTS = frozenset({"robots", "step_kinds"})


def _order(row_id: Any) -> bytes:
    if isinstance(row_id, (bytes, bytearray)):
        return bytes(row_id)
    if isinstance(row_id, dict):  # older layouts: {time_ns, inc}
        return b"".join(int(v).to_bytes(8, "big") for v in row_id.values())
    return b""


def _header_only(path: Path) -> bool:
    """The file holds rerun's header and nothing else (`RRF` magic, 12 bytes)."""
    try:
        with path.open("rb") as f:
            data = f.read(_RRD_HEADER_BYTES + 1)
    except OSError:
        return False
    return len(data) == _RRD_HEADER_BYTES and data.startswith(_RRD_MAGIC)


def _salvage(src: Path, dst: Path) -> bool:
    cmd = [
        sys.executable,
        "-m",
        "rerun_cli",
        "rrd",
        "merge",
        "--continue-on-error",
        str(src),
        "-o",
        str(dst),
    ]
    try:
        done = subprocess.run(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            timeout=SALVAGE_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0 and dst.is_file()


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= 200 else text[:197] + "..."


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)
