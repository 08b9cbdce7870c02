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

from tests.tools.import_graph import imported_project_modules, module_name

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


# Inside runtime/: each subsystem may import only what lies below it. Localization (images to
# fixes) knows nothing of how robots are driven or recorded; records follow the event stream and
# never drive a robot; execution drives robots and may read the localizer seam and the journal's
# records (what a resume starts from), never the recorder or pictures.
RUNTIME_SUBSYSTEMS = {
    "runtime/localization": {"runtime.execution", "runtime.records", "runtime.commands"},
    "runtime/records": {
        "runtime.execution.executive",
        "runtime.execution.fleet_link",
        "runtime.execution.grasp_settle",
        "runtime.execution.preflight",
        "runtime.execution.remote_stop",
        "runtime.execution.robot_worker",
        "runtime.execution.stopping",
        "runtime.execution.reconnection",
        "runtime.commands",
        "runtime.session",
    },
    "runtime/execution": {
        "runtime.records.recorder",
        "runtime.records.review",
        "runtime.records.review_picture",
        "runtime.records.drawing",
        "runtime.records.camera_views",
        "runtime.commands",
        "runtime.session",
        "runtime.closed_loop",
    },
}


def _forbidden(module: str, forbidden: set[str]) -> bool:
    return any(module == f or module.startswith(f + ".") for f in forbidden)


@pytest.mark.parametrize("subsystem", sorted(RUNTIME_SUBSYSTEMS))
def test_runtime_subsystems_import_only_what_lies_below_them(subsystem):
    forbidden = RUNTIME_SUBSYSTEMS[subsystem]
    known = {module_name(p) for p in (ROOT / "runtime").rglob("*.py")}
    for path in (ROOT / subsystem).rglob("*.py"):  # type-only imports aside: they never run
        bad = sorted(m for m in imported_project_modules(path, known) if _forbidden(m, forbidden))
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_runtime_keeps_at_most_twelve_modules_at_its_top():
    top = sorted(p.name for p in (ROOT / "runtime").glob("*.py"))
    assert len(top) <= 12, f"runtime/ has {len(top)} modules directly in it: {top}"


def test_the_layer_rule_sees_a_forbidden_import():
    assert _forbidden("runtime.execution.fleet_link", RUNTIME_SUBSYSTEMS["runtime/records"])
    assert not _forbidden("runtime.execution.uncertainty", RUNTIME_SUBSYSTEMS["runtime/records"])
