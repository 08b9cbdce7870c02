"""Layers point down: plans and drivers/scout import nothing else of the project, calibration only
the generic file helpers (plans.fields), drivers/camera calibration, drivers/sim plans and
calibration (it renders through the cameras' models), and the planner imports no OpenCV, rerun
or robot code.

plans/fields.py (the loader and atomic writers every layer uses) imports nothing of the project,
planner included: it sits in plans/ only because plans is the lowest layer. Commands
(runtime/commands/) are the top: nothing imports one, and none imports another; what two
commands share lives in a module below them (the run session, runtime/session.py, for `run`,
`demo`, the benchmarks and the tests)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROJECT = {"plans", "drivers", "calibration", "runtime"}
ALLOWED = {
    "plans": {"plans"},
    "calibration": {"calibration", "plans"},
    "drivers/scout": {"drivers"},
    "drivers/camera": {"drivers", "calibration", "plans"},
    "drivers/sim": {"drivers", "plans", "calibration"},
    "runtime": PROJECT,
}
FORBIDDEN_IN_PLANNER = {"cv2", "rerun", "serial", "pymunk"}


def imported_roots(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    roots = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
    return roots


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    mods = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            mods.add(node.module)
    return mods


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_layer_imports_only_what_lies_below_it(layer):
    for path in (ROOT / layer).rglob("*.py"):
        project = imported_roots(path) & PROJECT
        assert project <= ALLOWED[layer], (
            f"{path.relative_to(ROOT)} imports {sorted(project - ALLOWED[layer])}"
        )
        if layer in ("calibration", "drivers/camera"):  # plans only for its file helpers
            modules = imported_modules(path)
            assert {m for m in modules if m.split(".")[0] == "plans"} <= {"plans.fields"}, (
                f"{path.relative_to(ROOT)} imports planner code"
            )
        if layer == "drivers/scout":
            text = path.read_text(encoding="utf-8")
            assert "drivers.sim" not in text, f"{path.relative_to(ROOT)} reaches into the simulator"


def test_planner_imports_no_opencv_rerun_or_robot_code():
    for path in (ROOT / "plans").rglob("*.py"):
        bad = imported_roots(path) & FORBIDDEN_IN_PLANNER
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_the_file_helpers_import_nothing_of_the_project():
    assert imported_roots(ROOT / "plans" / "fields.py") & PROJECT == set()


def _imports_a_command(path: Path) -> list[str]:
    return sorted(m for m in imported_modules(path) if m.startswith("runtime.commands."))


def test_no_command_imports_another_command():
    for path in (ROOT / "runtime" / "commands").glob("*.py"):
        assert _imports_a_command(path) == [], f"{path.relative_to(ROOT)} imports a command"


@pytest.mark.parametrize("folder", ["runtime", "benchmarks"])
def test_nothing_but_the_command_line_imports_a_command(folder):
    for path in (ROOT / folder).rglob("*.py"):
        if path.parent.name == "commands":
            continue
        assert _imports_a_command(path) == [], f"{path.relative_to(ROOT)} imports a command"
