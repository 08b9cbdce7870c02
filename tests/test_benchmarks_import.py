"""Every benchmark still runs against today's code: each script under benchmarks/ imports (what
it names from the packages exists) and its argument parser is built, without running it."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPTS = sorted(p for p in BENCHMARKS.glob("*.py"))


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_every_benchmark_imports_against_todays_code(script, monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))  # their helpers (baseline_code, tools/)
    spec = importlib.util.spec_from_file_location(f"benchmark_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)
    spec.loader.exec_module(module)  # not __main__: nothing runs
    assert module.__doc__, f"{script.name}: a benchmark says what it measures"
