"""rerun's allocator returns freed memory at once in a micad process (runtime/records/rerun_allocator.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

PROBE = (
    "import os, sys; import runtime.records.recorder; "
    "print(os.environ.get('MIMALLOC_PURGE_DELAY'), 'rerun_bindings' in sys.modules)"
)


def _probe(env: dict[str, str]) -> str:
    proc = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, cwd=ROOT, env=env, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip()


def test_the_option_is_set_before_the_recorder_loads_rerun():
    env = {k: v for k, v in os.environ.items() if k != "MIMALLOC_PURGE_DELAY"}
    assert _probe(env) == "0 True"


def test_an_operators_own_choice_is_kept():
    assert _probe({**os.environ, "MIMALLOC_PURGE_DELAY": "25"}) == "25 True"
