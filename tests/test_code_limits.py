"""Limits the package code keeps, so a newcomer can read it: no module over 700 lines, no function
over 90 lines or with more than 10 parameters (self and cls aside), and no import cycle between
modules (imports inside functions count; those under `if TYPE_CHECKING:` do not, they never run).
Tests and benchmarks aside."""

from __future__ import annotations

import ast
from pathlib import Path

from tests.tools.import_graph import find_cycle, imported_project_modules, module_name

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("plans", "drivers", "calibration", "runtime")
MAX_MODULE_LINES = 700
MAX_FUNCTION_LINES = 90
MAX_PARAMETERS = 10


def package_files() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def functions(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield node


def parameter_count(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    a = fn.args
    names = [p.arg for p in a.posonlyargs + a.args + a.kwonlyargs]
    names += [p.arg for p in (a.vararg, a.kwarg) if p is not None]
    return len([n for n in names if n not in ("self", "cls")])


def test_no_module_is_longer_than_the_limit():
    long = {
        str(p.relative_to(ROOT)): n
        for p in package_files()
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES
    }
    assert not long, f"modules over {MAX_MODULE_LINES} lines: {long}"


def test_no_function_is_longer_than_the_limit():
    long = {}
    for p in package_files():
        for fn in functions(ast.parse(p.read_text(encoding="utf-8"))):
            n = fn.end_lineno - fn.lineno + 1
            if n > MAX_FUNCTION_LINES:
                long[f"{p.relative_to(ROOT)}:{fn.lineno} {fn.name}"] = n
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {long}"


def test_no_function_takes_more_parameters_than_the_limit():
    wide = {}
    for p in package_files():
        for fn in functions(ast.parse(p.read_text(encoding="utf-8"))):
            if (n := parameter_count(fn)) > MAX_PARAMETERS:
                wide[f"{p.relative_to(ROOT)}:{fn.lineno} {fn.name}"] = n
    assert not wide, f"functions with more than {MAX_PARAMETERS} parameters: {wide}"


def test_find_cycle_sees_a_cycle_and_no_false_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_no_import_cycle_between_modules():
    files = package_files()
    known = {module_name(p) for p in files}
    graph = {module_name(p): imported_project_modules(p, known) for p in files}
    # a package's __init__ importing its own modules is how a package re-exports; it is no cycle
    for pkg in [m for m in graph if (ROOT / m.replace(".", "/") / "__init__.py").exists()]:
        graph[pkg] = {m for m in graph[pkg] if not m.startswith(pkg + ".")}
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)
