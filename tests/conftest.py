"""Two tiers. The fast tier (`make test-fast`) is the unit tests: no subprocess, no simulator,
no network, no real-time wait; `make test` (CI) runs everything. A test module belongs to the
full tier only when it is listed in FULL_TIER; in the fast tier a test that starts a subprocess
fails at once, so a module that starts needing one is moved here, not silently slowed down."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
#: Modules that start a simulator, the CLI or a subprocess, serve sockets or wait in real time.
FULL_TIER = {
    "drivers/test_admission.py",
    "drivers/test_bridge.py",
    "drivers/test_cli_commands.py",
    "drivers/test_client_sim.py",
    "drivers/test_fault_relay.py",
    "drivers/test_ir_camera.py",
    "drivers/test_protocol.py",
    "calibration/test_calibration_files.py",
    "calibration/test_calibration_routine.py",
    "plans/test_determinism.py",
    "plans/test_margins.py",
    "plans/test_micad.py",
    "plans/test_modified.py",
    "plans/test_path.py",
    "plans/test_plan_file.py",
    "plans/test_planner.py",
    "plans/test_scene.py",
    "runtime/test_cli.py",
    "runtime/test_closed_loop.py",
    "runtime/test_config.py",
    "runtime/test_events.py",
    "runtime/test_executive.py",
    "runtime/test_exit_status.py",
    "runtime/test_faults.py",
    "runtime/test_fleet_cli.py",
    "runtime/test_fleet_link.py",
    "runtime/test_gating.py",
    "runtime/test_grasp.py",
    "runtime/test_guarantee.py",
    "runtime/test_journal.py",
    "runtime/test_led_localizer.py",
    "runtime/test_localize_cli.py",
    "runtime/test_plan_json_stdout.py",
    "runtime/test_preflight.py",
    "runtime/test_review.py",
    "runtime/test_review_png.py",
    "runtime/test_run_cli.py",
    "runtime/test_show.py",
    "runtime/test_vocabulary.py",
    "test_fields.py",
}
FAST = os.environ.get("MICAD_TEST_TIER") == "fast"


def pytest_configure(config):
    config.addinivalue_line("markers", "full: the full tier only (simulator, CLI, subprocess)")


def pytest_collection_modifyitems(config, items):
    for item in items:
        rel = Path(str(item.fspath)).resolve().relative_to(HERE).as_posix()
        if rel in FULL_TIER:
            item.add_marker(pytest.mark.full)


@pytest.fixture(autouse=FAST)
def _no_subprocess_in_the_fast_tier(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the fast tier starts no subprocess: list the module in FULL_TIER")

    monkeypatch.setattr(subprocess.Popen, "__init__", refuse)
