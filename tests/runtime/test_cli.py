"""The command line behaves as users expect: --version, --help, and bad arguments as one-line
usage errors with exit status 2 (never a traceback)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def micad(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "runtime.cli", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )


def test_version_prints_the_package_version():
    proc = micad("--version")
    assert proc.returncode == 0 and proc.stdout.startswith("micad ")


@pytest.mark.parametrize(
    "command",
    ["micads", "plan", "verify", "show", "run", "review", "sim", "scout", "scout-bridge", "demo"],
)
def test_every_command_has_help(command):
    proc = micad(command, "--help")
    assert proc.returncode == 0 and "usage: micad " + command in proc.stdout


@pytest.mark.parametrize(
    "args",
    [
        ["plan", "plans/scenes/open.yaml", "-o", "x.yaml", "--seed", "-3"],
        ["plan", "plans/scenes/open.yaml", "-o", "x.yaml", "--time-limit", "0"],
        ["plan", "plans/scenes/open.yaml", "-o", "x.yaml", "--margin", "nan"],
        ["run", "plans/examples/open.yaml", "--seed", "-1"],
        ["sim", "plans/scenes/open.yaml", "--seed", "x"],
        ["scout", "ping", "socket://127.0.0.1:9", "--count", "0"],
        ["show", "plans/examples/open.yaml", "--png", "x.png", "--every", "0"],
        ["nosuchcommand"],
    ],
    ids=lambda a: " ".join(a[:1] + a[-2:]),
)
def test_bad_arguments_are_a_usage_error_with_status_2(args, tmp_path):
    proc = micad(*args)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("micad")


def test_margin_the_discs_cannot_hold_is_bad_input(tmp_path):
    proc = micad(
        "plan", "plans/scenes/open.yaml", "-o", str(tmp_path / "p.yaml"), "--margin", "0.5"
    )
    assert proc.returncode == 2 and "margin" in proc.stderr and not (tmp_path / "p.yaml").exists()


# --- fast start ----------------------------------------------------------------------------

HEAVY = ("numpy", "scipy", "shapely", "cv2", "rerun", "plans.plan")


#: Command modules other helpers are still making light (listed in the issue-10 report).
def imported_after(code: str) -> list[str]:
    probe = f"import sys; {code}; print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    proc = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.split()


def test_version_imports_no_command_and_nothing_heavy():
    code = (
        "import io, contextlib; from runtime.cli import main; "
        "contextlib.redirect_stdout(io.StringIO()).__enter__(); main(['--version']); "
        "assert not [m for m in sys.modules if m.startswith('runtime.commands.')]"
    )
    assert imported_after(code) == []


def _command_modules() -> list[str]:
    from runtime.cli import command_modules

    return command_modules()


@pytest.mark.parametrize("module", _command_modules())
def test_command_modules_import_nothing_heavy_at_module_level(module):
    assert imported_after(f"import runtime.commands.{module}") == []


def test_only_the_command_asked_for_is_imported():
    from runtime.cli import requested_module

    assert requested_module(["scout-bridge", "--serial", "/dev/x"]) == "scout_bridge"
    assert requested_module(["fleet", "check", "f.yaml"]) == "fleet"
    assert requested_module(["--help"]) is None and requested_module([]) is None
    assert requested_module(["nosuchcommand"]) is None
    assert requested_module(["-h", "run"]) is None  # help for everything


@pytest.mark.parametrize("at", ["command_modules", "build_parser"])
def test_a_ctrl_c_while_the_command_is_found_or_imported_is_one_line_and_status_130(
    at, monkeypatch, capsys
):
    """SIGINT raises KeyboardInterrupt wherever the main thread is; here at the two places the
    CLI's start spends its time (listing the commands, importing the one asked for)."""
    import runtime.cli as cli

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, at, interrupted)
    assert cli.main(["plan", "--help"]) == cli.ExitStatus.INTERRUPTED == 130
    assert capsys.readouterr().err == "micad: interrupted\n"


def test_full_help_still_lists_every_command():
    proc = micad("--help")
    assert proc.returncode == 0
    for command in ("fleet", "scout-bridge", "run", "plan", "show"):
        assert command in proc.stdout


# --- progress lines ------------------------------------------------------------------------


class _Stream:
    def __init__(self, tty: bool):
        self.tty, self.text = tty, ""

    def isatty(self) -> bool:
        return self.tty

    def write(self, s: str) -> None:
        self.text += s

    def flush(self) -> None:
        pass


@pytest.mark.parametrize("tty", [True, False])
def test_progress_redraws_with_carriage_returns_only_on_a_terminal(tty):
    from runtime.run_output import ProgressBar

    stream = _Stream(tty)
    bar = ProgressBar(stream)
    for done in range(1, 6):
        bar.update(done, 5, 0, float(done))
    bar.finish()
    if tty:
        assert stream.text.count("\r") == 5 and stream.text.endswith("\n")
    else:  # a log file gets whole lines: no carriage return anywhere
        assert "\r" not in stream.text
        lines = stream.text.splitlines()
        assert lines and all(line.startswith("step ") for line in lines)
        assert lines[-1].startswith("step 5/5")


# --- bad output paths and sizes: one line, exit 2, nothing left behind -------------------


def test_an_absurd_picture_scale_is_refused_before_allocating(tmp_path):
    out = tmp_path / "x.png"
    proc = micad("show", "plans/examples/open.yaml", "--png", str(out), "--px-per-m", "10000")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("micad: error: --px-per-m 10000: the picture would be ")
    assert not out.exists()


def test_a_plan_written_through_a_file_is_one_line_naming_it(tmp_path):
    blocker = tmp_path / "FILE"
    blocker.write_text("x")
    proc = micad("plan", "plans/scenes/open.yaml", "-o", str(blocker / "x.yaml"))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == (
        f"micad: error: {blocker / 'x.yaml'}: cannot write ({blocker} is a file, not a folder)"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["FILE"]


def test_a_plan_given_to_micad_plan_is_named_a_plan_with_what_to_run():
    proc = micad("plan", "plans/examples/open.yaml", "-o", "never.yaml")
    assert proc.returncode == 2
    assert "this is a plan file (micad-plan/1), not a scene file (micad-scene/1)" in proc.stderr
    assert "micad run|verify|show plans/examples/open.yaml" in proc.stderr
    assert not (ROOT / "never.yaml").exists()


def test_a_scene_given_where_a_plan_is_expected_is_named_a_scene():
    proc = micad("verify", "plans/scenes/open.yaml")
    assert proc.returncode == 2
    assert "this is a scene file (micad-scene/1), not a plan file" in proc.stderr


# --- the object's error, only when it means something --------------------------------------


def test_object_error_is_against_the_goal_the_last_step_or_absent():
    from plans.plan import load_plan
    from runtime.records.final_error import format_object_error, object_error

    plan = load_plan(ROOT / "plans" / "examples" / "open.yaml")
    gx, gy, gt = plan.scene.goal
    done = object_error("completed", (gx + 0.03, gy - 0.04, gt + 0.1), plan, len(plan.steps))
    assert done == {
        "against": "goal",
        "object_final_error_m": 0.05,
        "object_final_error_rad": pytest.approx(0.1),
    }
    assert format_object_error(done).endswith("from the goal")
    sx, sy, st = plan.steps[4].object
    paused = object_error("paused", (sx, sy + 0.02, st), plan, 5)
    assert paused["against"] == "step 4" and paused["object_error_m"] == 0.02
    assert "object_final_error_m" not in paused
    assert "at step 4 (the last completed; the run did not finish)" in format_object_error(paused)
    assert object_error("failed", (0.0, 0.0, 0.0), plan, 0) is None  # did nothing: no 0.0000
    assert format_object_error(None) is None
