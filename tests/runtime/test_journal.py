"""The run folder and journal: durable step records, resume, torn lines, wrong plans."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import textwrap
from datetime import UTC, datetime
from pathlib import Path

import pytest

from runtime.cli import exit_status
from runtime.execution.uncertainty import Belief
from runtime.records.journal import (
    JOURNAL_NAME,
    Journal,
    JournalError,
    read_journal,
    recording_files,
    run_dir_name,
)

IDS = ("scout-1", "scout-2", "scout-3")
HASH = "ab" * 32
NOW = datetime(2025, 3, 4, 5, 6, 7, tzinfo=UTC)
ROOT = Path(__file__).resolve().parents[2]


def beliefs(step: int) -> list[Belief]:
    """A deterministic belief per step, so a record read back can be checked against its step."""
    return [
        Belief(rid, 0.1 * step + i, 2.0 - 0.01 * step, 0.001 * step * (i + 1), 0.0005 * step)
        for i, rid in enumerate(IDS)
    ]


@pytest.fixture
def plan_file(tmp_path):
    p = tmp_path / "open.plan.yaml"
    p.write_bytes(b"format: micad-plan/1\r\nname: open\n# \xc3\xa9\n")
    return p


def new_journal(tmp_path, plan_file, **kw) -> Journal:
    return Journal.create(
        plan_file,
        plan_name="open",
        plan_hash=HASH,
        robot_ids=IDS,
        root=tmp_path / "runs",
        now=NOW,
        **kw,
    )


def test_run_folder_is_named_by_utc_time_and_plan_and_holds_the_plan_copy(tmp_path, plan_file):
    with new_journal(tmp_path, plan_file) as j:
        assert j.run_dir == tmp_path / "runs" / "20250304T050607Z-open"
        assert j.plan_copy.read_bytes() == plan_file.read_bytes()  # verbatim, CRLF included
        assert j.recording_path == j.run_dir / "recording.rrd"
        header = json.loads(j.path.read_text().splitlines()[0])
        assert header["plan_hash"] == HASH and header["robots"] == list(IDS)
    assert run_dir_name("my plan/v2", NOW) == "20250304T050607Z-my-plan-v2"


def test_two_runs_in_the_same_second_get_distinct_folders(tmp_path, plan_file):
    a, b = new_journal(tmp_path, plan_file), new_journal(tmp_path, plan_file)
    assert a.run_dir != b.run_dir and b.run_dir.name.endswith("-2")
    a.close(), b.close()


def test_recorded_steps_read_back_exactly(tmp_path, plan_file):
    with new_journal(tmp_path, plan_file) as j:
        for k in range(5):
            j.record_step(k, beliefs(k), time_s=1.5 * k, extra={"state": "underway"})
    c = read_journal(j.run_dir)
    assert [s.step for s in c.steps] == list(range(5))
    assert c.last.beliefs == tuple(beliefs(4)) and c.last.time_s == 6.0
    assert c.last.extra == {"state": "underway"} and c.torn_bytes == 0
    assert c.last.belief("scout-2") == beliefs(4)[1]


def test_resume_continues_after_the_last_completed_step_with_its_beliefs(tmp_path, plan_file):
    with new_journal(tmp_path, plan_file) as j:
        for k in range(3):
            j.record_step(k, beliefs(k), time_s=k)
    with Journal.open_resume(j.run_dir, plan_hash=HASH, robot_ids=IDS) as r:
        assert r.last.step == 2 and r.last.beliefs == tuple(beliefs(2))
        assert r.recording_path.name == "recording-2.rrd"  # the first recording is kept
        with pytest.raises(ValueError, match="does not follow"):
            r.record_step(2, beliefs(2), time_s=9)  # a step repeated is a bug
        r.record_step(3, beliefs(3), time_s=3)
    with Journal.open_resume(j.run_dir, plan_hash=HASH) as r:
        assert r.last.step == 3 and r.recording_path.name == "recording-3.rrd"
    c = read_journal(j.run_dir)
    assert [s.step for s in c.steps] == [0, 1, 2, 3] and c.resumes == 2


def test_a_resume_continues_the_run_clock_from_where_the_last_session_ended(tmp_path, plan_file):
    # A session that ends long after its last completed step (a pause while fixes were asked,
    # a stop) must not make the next session's clock start back at that step's time.
    with new_journal(tmp_path, plan_file) as j:
        j.record_step(0, beliefs(0), time_s=1.0)
        j.record_beliefs(0, beliefs(1), time_s=4.0, reason="fixes before step 1")
        j.record_end(9.5, "paused")
    with Journal.open_resume(j.run_dir, plan_hash=HASH) as r:
        assert r.elapsed_s == 9.5 and r.last.time_s == 1.0
        r.record_start(1, 10.0)
    with Journal.open_resume(j.run_dir, plan_hash=HASH) as r:  # killed mid-step: its start
        assert r.elapsed_s == 10.0
    assert read_journal(j.run_dir).elapsed_s == 10.0


def test_resume_before_any_step_has_no_last(tmp_path, plan_file):
    j = new_journal(tmp_path, plan_file)
    j.close()
    with Journal.open_resume(j.run_dir, plan_hash=HASH) as r:
        assert r.last is None
        r.record_step(0, beliefs(0), time_s=0)


def test_a_step_started_and_not_completed_is_reported_in_progress_across_resumes(
    tmp_path, plan_file
):
    with new_journal(tmp_path, plan_file) as j:
        j.record_start(0, time_s=0.0)
        j.record_step(0, beliefs(0), time_s=1.0)
        assert j.in_progress is None
        j.record_start(1, time_s=1.0)  # the run dies during step 1
        with pytest.raises(ValueError, match="does not follow"):
            j.record_start(3, time_s=1.0)
    with Journal.open_resume(j.run_dir, plan_hash=HASH) as r:
        assert r.last.step == 0 and r.in_progress == 1 and r.next_step() == 1
    with Journal.open_resume(j.run_dir, plan_hash=HASH) as r:  # still unknown after a second resume
        assert r.in_progress == 1
        r.record_start(1, time_s=5.0)
        r.record_step(1, beliefs(1), time_s=6.0)
    c = read_journal(j.run_dir)
    assert c.in_progress is None and c.last.step == 1


def test_torn_last_line_is_ignored_and_cut_before_appending(tmp_path, plan_file):
    with new_journal(tmp_path, plan_file) as j:
        for k in range(3):
            j.record_step(k, beliefs(k), time_s=k)
    whole = j.path.read_bytes()
    line = json.dumps({"kind": "step", "step": 3, "time_s": 3.0}).encode()
    for cut in (1, len(line) // 2, len(line)):  # every way a kill can tear the next record
        j.path.write_bytes(whole + line[:cut])
        c = read_journal(j.run_dir)
        assert c.last.step == 2 and c.torn_bytes == cut
    with Journal.open_resume(j.run_dir, plan_hash=HASH) as r:
        assert r.last.step == 2
        r.record_step(3, beliefs(3), time_s=3)
    c = read_journal(j.run_dir)
    assert [s.step for s in c.steps] == [0, 1, 2, 3] and c.torn_bytes == 0


def test_journal_of_another_plan_is_refused(tmp_path, plan_file):
    j = new_journal(tmp_path, plan_file)
    j.close()
    with pytest.raises(
        JournalError, match=r"made for plan 'open' with hash abab.*resume with the plan"
    ) as e:
        Journal.open_resume(j.run_dir, plan_hash="cd" * 32)
    assert exit_status(e.value) == 2
    with pytest.raises(JournalError, match=r"made for robots"):
        Journal.open_resume(j.run_dir, plan_hash=HASH, robot_ids=("a", "b", "c"))


def test_a_run_folder_in_use_cannot_be_resumed_twice(tmp_path, plan_file):
    j = new_journal(tmp_path, plan_file)
    with pytest.raises(JournalError, match="in use by another micad run"):
        Journal.open_resume(j.run_dir, plan_hash=HASH)
    j.close()
    Journal.open_resume(j.run_dir, plan_hash=HASH).close()


@pytest.mark.parametrize(
    "content,message",
    [
        (None, r"no journal in this folder"),
        (b"", r"no complete header line"),
        (b'{"kind": "run", "format": "micad-jou', r"no complete header line"),
        (b"not json\n", r"line 1: not a JSON record"),
        (
            b'{"kind": "run", "format": "other/1", "plan_name": "p", "plan_hash": "h", "robots": ["a"], '
            b'"created": "t"}\n',
            r"line 1: format: expected a micad-journal/1 header",
        ),
    ],
)
def test_unusable_journal_is_one_line_error(tmp_path, content, message):
    d = tmp_path / "run"
    d.mkdir()
    if content is not None:
        (d / JOURNAL_NAME).write_bytes(content)
    with pytest.raises(JournalError, match=message) as e:
        Journal.open_resume(d, plan_hash=HASH)
    assert "\n" not in str(e.value)


HEADER = (
    b'{"kind": "run", "format": "micad-journal/1", "plan_name": "p", "plan_hash": "h", '
    b'"robots": ["a"], "created": "t"}\n'
)


@pytest.mark.parametrize(
    "line,message",
    [
        (b"[" * 200_000 + b"\n", r"line 2: a line of 200000 bytes \(at most 65536\)"),
        (b"[" * 20_000 + b"\n", r"line 2: not a JSON record \(nested too deeply\)"),
        (b'{"kind": "step", "step": ' + b"9" * 5000 + b"}\n", r"line 2: not a JSON record"),
    ],
    ids=["long-line", "deep-nesting", "5000-digit-number"],
)
def test_a_hostile_journal_line_is_one_line_error(tmp_path, line, message):
    d = tmp_path / "run"
    d.mkdir()
    (d / JOURNAL_NAME).write_bytes(HEADER + line)
    with pytest.raises(JournalError, match=message) as e:
        read_journal(d)
    assert "\n" not in str(e.value) and len(str(e.value)) < 400


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_a_journal_that_is_not_a_regular_file_is_refused_without_reading_it(tmp_path, kind):
    d = tmp_path / "run"
    d.mkdir()
    if kind == "fifo":
        os.mkfifo(d / JOURNAL_NAME)  # opening it to read would wait for a writer forever
    else:
        os.symlink("/dev/zero", d / JOURNAL_NAME)  # reading it would never end
    with pytest.raises(JournalError, match=JOURNAL_NAME) as e:
        read_journal(d)
    assert "\n" not in str(e.value)


def test_missing_run_folder_is_named(tmp_path):
    with pytest.raises(JournalError, match=r"nowhere: no such run folder"):
        read_journal(tmp_path / "nowhere")


def test_damage_before_the_last_line_is_an_error_not_a_silent_skip(tmp_path, plan_file):
    with new_journal(tmp_path, plan_file) as j:
        for k in range(3):
            j.record_step(k, beliefs(k), time_s=k)
    lines = j.path.read_bytes().split(b"\n")
    lines[2] = lines[2][:10]  # step 1 damaged, step 2 intact after it
    j.path.write_bytes(b"\n".join(lines))
    with pytest.raises(JournalError, match=r"line 3: not a JSON record"):
        read_journal(j.run_dir)
    # and a skipped step is caught as well
    with new_journal(tmp_path, plan_file) as j2:
        j2.record_step(0, beliefs(0), time_s=0)
    rec = json.loads(j2.path.read_text().splitlines()[1])
    rec["step"] = 5
    with open(j2.path, "a") as f:
        f.write(json.dumps(rec) + "\n")
    with pytest.raises(JournalError, match=r"line 3: step: expected step 1 after step 0, got 5"):
        read_journal(j2.run_dir)


def test_bad_belief_in_a_record_names_its_key(tmp_path, plan_file):
    with new_journal(tmp_path, plan_file) as j:
        j.record_step(0, beliefs(0), time_s=0)
    rec = json.loads(j.path.read_text().splitlines()[1])
    rec["step"] = 1
    rec["beliefs"]["scout-2"]["radius_m"] = -1
    with open(j.path, "a") as f:
        f.write(json.dumps(rec) + "\n")
    with pytest.raises(
        JournalError, match=r"line 3: beliefs.scout-2.radius_m: expected a number >= 0"
    ):
        read_journal(j.run_dir)


def test_recording_step_checks_robots_and_finite_values(tmp_path, plan_file):
    with new_journal(tmp_path, plan_file) as j:
        with pytest.raises(ValueError, match="robots"):
            j.record_step(0, beliefs(0)[:2], time_s=0)
        bad = beliefs(0)
        bad[0] = Belief("scout-1", float("inf"), 0, 0, 0)
        with pytest.raises(ValueError, match="non-finite"):
            j.record_step(0, bad, time_s=0)
        assert read_journal(j.run_dir).steps == ()


def test_recording_files_are_listed_in_session_order(tmp_path):
    for name in ("recording-10.rrd", "recording.rrd", "recording-2.rrd", "other.rrd"):
        (tmp_path / name).write_bytes(b"")
    assert [p.name for p in recording_files(tmp_path)] == [
        "recording.rrd",
        "recording-2.rrd",
        "recording-10.rrd",
    ]


WRITER = textwrap.dedent("""
    import sys
    from pathlib import Path
    sys.path.insert(0, sys.argv[1])
    from runtime.records.journal import Journal
    from runtime.execution.uncertainty import Belief
    IDS = ("scout-1", "scout-2", "scout-3")
    run_dir, padding = Path(sys.argv[2]), int(sys.argv[3])
    j = Journal.open_resume(run_dir, plan_hash=sys.argv[4])
    k = 0 if j.last is None else j.last.step + 1
    while True:
        b = [Belief(rid, 0.1 * k + i, 2.0 - 0.01 * k, 0.001 * k * (i + 1), 0.0005 * k) for i, rid in enumerate(IDS)]
        j.record_start(k, time_s=float(k))
        j.record_step(k, b, time_s=float(k), extra={"pad": "x" * padding})
        print(k, flush=True)  # after the fsync: step k is durable
        k += 1
""")


# Small records and 20 kB ones (several pages per write). On Linux a SIGKILL does not split one
# write(2) of a regular file, so real kills leave whole lines; torn lines (disk full, power loss)
# are covered by test_torn_last_line_is_ignored_and_cut_before_appending.
@pytest.mark.parametrize("padding", [0, 20000])
def test_writer_killed_with_sigkill_resumes_with_no_step_skipped_or_repeated(
    tmp_path, plan_file, padding
):
    j = new_journal(tmp_path, plan_file)
    j.close()
    rng = random.Random(padding)
    reported = -1
    for _kill in range(4):
        target = reported + rng.randint(1, 40)
        child = subprocess.Popen(
            [sys.executable, "-c", WRITER, str(ROOT), str(j.run_dir), str(padding), HASH],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            for line in child.stdout:
                reported = int(line)
                if reported >= target:
                    break
            os.kill(child.pid, signal.SIGKILL)  # while it is writing the next records
        finally:
            child.wait(timeout=30)
            child.stdout.close()
        c = read_journal(j.run_dir)  # never a crash, whatever the moment of the kill
        assert c.last.step >= reported  # every step reported durable is there
        assert [s.step for s in c.steps] == list(range(c.last.step + 1))  # none skipped or repeated
        assert c.in_progress in (None, c.last.step + 1)
        for s in c.steps:
            assert s.beliefs == tuple(beliefs(s.step)) and s.time_s == s.step
        reported = c.last.step
    with Journal.open_resume(j.run_dir, plan_hash=HASH) as r:
        assert r.next_step() == reported + 1
        r.record_step(reported + 1, beliefs(reported + 1), time_s=reported + 1.0)
    assert read_journal(j.run_dir).last.step == reported + 1
