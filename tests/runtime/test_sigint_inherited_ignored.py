"""`micad run` takes SIGINT itself from its first line (runtime/execution/run_sigint.py): started
with SIGINT ignored, as a shell's background job or `nohup` starts it, a Ctrl-C (or
`kill -INT`) that comes before the executive drives still stops the run: exit 130, no run
folder, no robot moved, every robot standing still. On the wire, at real time over TCP
(`micad sim`, tests/tools/wire_sim.py), with scout-3 reached through a relay that says when the
run first connects to it (the pre-flight). The handler's exception is caught as a Ctrl-C
everywhere, yet a `python -m` process that caught it exits 130 even when it left code run from a
string (a dataclass's `__init__` being built), and a Ctrl-C inside a block that must not be
cut (a new run folder and its inputs) is taken at the block's end."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys

import pytest

from runtime.execution.run_sigint import RunInterrupted, sigint_deferred, take_sigint
from tests.tools.fault_relay import ThreadedRelay
from tests.tools.wire_sim import IDS, ROOT, WireLab, cli, micad_command

PLAN = ROOT / "plans" / "examples" / "open.yaml"

pytestmark = pytest.mark.timeout(300)


def _sigint_ignored() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def test_a_run_started_with_sigint_ignored_stops_on_an_early_ctrl_c_and_nothing_moves(tmp_path):
    with WireLab(tmp_path / "lab", speed=2.0) as lab:
        port = int(lab.urls["scout-3"].rsplit(":", 1)[1])
        with ThreadedRelay("127.0.0.1", port) as relay:
            fleet = tmp_path / "fleet.yaml"
            fleet.write_text(lab.fleet.read_text().replace(lab.urls["scout-3"], relay.url))
            before = lab.fresh_truth()
            runs = tmp_path / "runs"
            args = [*lab.run_args(PLAN, runs)]
            args[args.index("--fleet") + 1] = str(fleet)
            proc = subprocess.Popen(
                [*micad_command(), *args],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                cwd=ROOT,
                preexec_fn=_sigint_ignored,
            )
            try:
                assert relay.relay.connected.wait(120), "the run never connected to scout-3"
                proc.send_signal(signal.SIGINT)  # during the pre-flight: before anything moves
                out, err = proc.communicate(timeout=60)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.communicate()
        assert proc.returncode == 130, err[-2000:]
        assert not runs.exists() or not any(runs.iterdir())  # no run folder
        after = lab.fresh_truth()
        for rid in IDS:
            assert math.dist(before[rid][:2], after[rid][:2]) < 0.002, rid
            state = cli(["scout", "state", lab.urls[rid]])
            assert "moving no" in state.stdout, state.stdout + state.stderr


CAUGHT_AFTER_EXEC = """
import signal, sys
from runtime.execution.run_sigint import take_sigint
take_sigint()
try:
    exec("signal.raise_signal(signal.SIGINT)")
except KeyboardInterrupt:
    sys.exit(130)
"""


def test_a_ctrl_c_caught_after_it_left_code_run_from_a_string_exits_130_not_by_sigint(tmp_path):
    (tmp_path / "caught_after_exec.py").write_text(CAUGHT_AFTER_EXEC)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(tmp_path)]))
    done = subprocess.run(
        [sys.executable, "-m", "caught_after_exec"], capture_output=True, text=True, env=env
    )
    assert done.returncode == 130, done.stderr  # a plain KeyboardInterrupt: -2 (CPython 3.11)


def test_a_ctrl_c_inside_a_block_that_must_not_be_cut_is_taken_at_its_end():
    previous = signal.getsignal(signal.SIGINT)
    reached_the_end = False
    try:
        take_sigint()
        with pytest.raises(RunInterrupted), sigint_deferred():
            signal.raise_signal(signal.SIGINT)
            reached_the_end = True
    finally:
        signal.signal(signal.SIGINT, previous)
    assert reached_the_end
