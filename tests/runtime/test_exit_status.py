"""Exit statuses come from one table in runtime/cli.py: exception type -> status, run state ->
status; library exceptions carry none, and a user error is one line on stderr."""

from __future__ import annotations

import ast
import importlib
import signal
from pathlib import Path
from types import SimpleNamespace

import pytest

from runtime.cli import EXIT_STATUS, ExitStatus, exit_status, main, run_status

ROOT = Path(__file__).resolve().parents[2]
PLAN = ROOT / "plans" / "examples" / "open.yaml"
LAYERS = ("plans", "drivers", "calibration", "runtime")


def resolve(name: str) -> type:
    module, _, qualname = name.rpartition(".")
    return getattr(importlib.import_module(module), qualname)


@pytest.mark.parametrize("name", sorted(EXIT_STATUS))
def test_every_name_in_the_table_is_an_exception_type(name):
    cls = resolve(name)
    assert isinstance(cls, type) and issubclass(cls, Exception)
    assert f"{cls.__module__}.{cls.__qualname__}" == name


#: Each user error the program raises, and the status its command line exits with.
STATUSES = {
    "plans.fields.DataFileError": 2,
    "plans.fields.OutputError": 2,
    "plans.scene.SceneError": 2,
    "plans.plan.PlanError": 2,
    "plans.micad.MicadError": 2,
    "plans.modified.ModifiedObjectError": 2,
    "plans.algorithm1.MarginError": 2,
    "plans.path.PlanningError": 3,
    "plans.algorithm1.StepBlocked": 3,
    "calibration.errors.CalibrationError": 2,
    "calibration.rig.RigError": 2,
    "calibration.led_patterns.PatternError": 2,
    "drivers.scout.errors.ScoutError": 3,
    "drivers.scout.errors.LinkLost": 3,
    "drivers.scout.errors.ReplyTimeout": 3,
    "drivers.scout.errors.CommandRejected": 3,
    "drivers.scout.errors.MotionTimeout": 3,
    "drivers.scout.errors.ProtocolError": 2,
    "drivers.scout.errors.CommandRangeError": 2,
    "drivers.scout.errors.SettingsError": 2,
    "drivers.sim.fleet.SimError": 2,
    "drivers.camera.errors.CameraError": 2,
    "drivers.camera.errors.CameraTimeout": 2,
    "drivers.camera.frames_folder.FramesError": 2,
    "runtime.config.FleetError": 2,
    "runtime.execution.preflight.PreflightError": 2,
    "runtime.records.journal.JournalError": 2,
    "runtime.records.review.ReviewError": 2,
    "runtime.records.drawing.DrawingError": 2,
    "runtime.arguments.UsageError": 2,
    "runtime.commands.scout.RobotBusy": 2,
}


@pytest.mark.parametrize("name, status", sorted(STATUSES.items()))
def test_each_user_error_maps_to_its_exit_status(name, status):
    cls = resolve(name)
    exc = cls.__new__(cls)  # statuses depend on the type alone, not on how it was made
    assert exit_status(exc) == status


@pytest.mark.parametrize("exc", [ValueError("x"), KeyError("k"), RuntimeError("r"), OSError(5)])
def test_an_error_that_is_not_a_user_error_has_no_status_so_its_traceback_shows(exc):
    assert exit_status(exc) is None


def _result(state: str, sig: int | None = None):
    return SimpleNamespace(state=state, signal=sig)


def test_a_run_exits_by_how_it_ended():
    assert run_status(_result("completed")) == ExitStatus.OK == 0
    assert run_status(_result("paused")) == run_status(_result("failed")) == 1
    assert run_status(_result("canceled", signal.SIGINT)) == 130
    assert run_status(_result("canceled", signal.SIGTERM)) == 143
    assert run_status(_result("canceled")) == 1


def test_no_exception_class_of_the_program_carries_an_exit_code():
    offenders = []
    for layer in LAYERS:
        for path in (ROOT / layer).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ClassDef):
                    for item in node.body:
                        targets = item.targets if isinstance(item, ast.Assign) else []
                        if any(isinstance(t, ast.Name) and t.id == "exit_code" for t in targets):
                            offenders.append(f"{path.relative_to(ROOT)}: {node.name}")
    assert offenders == []


def _one_line_error(capsys, argv: list[str], status: int) -> str:
    assert main(argv) == status
    out = capsys.readouterr()
    lines = out.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("micad: error: "), out.err
    assert "Traceback" not in out.err and out.out == ""
    return lines[0]


def test_a_missing_plan_exits_2_with_one_line(capsys, tmp_path):
    line = _one_line_error(capsys, ["run", str(tmp_path / "nothing.yaml")], 2)
    assert "nothing.yaml" in line
    assert not (tmp_path / "runs").exists()


def test_a_bad_argument_exits_2_with_one_line_naming_it(capsys, tmp_path):
    argv = ["run", str(PLAN), "--speed", "fast", "--runs-dir", str(tmp_path / "runs")]
    line = _one_line_error(capsys, argv, 2)
    assert "--speed 'fast'" in line and not (tmp_path / "runs").exists()


def test_an_argument_the_fleet_cannot_take_exits_2_with_one_line(capsys, tmp_path):
    fleet = tmp_path / "sim-fleet.yaml"
    fleet.write_text(
        "format: micad-fleet/1\nrobots:\n"
        + "".join(f"  - {{id: scout-{i}, url: sim}}\n" for i in (1, 2, 3)),
        encoding="utf-8",
    )
    line = _one_line_error(capsys, ["fleet", "stop", str(fleet)], 2)
    assert "`sim`" in line
