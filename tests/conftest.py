"""Two tiers. The fast tier (`make test-fast`) is the unit tests: no subprocess, no simulator,
no network, no real-time wait; `make test` (CI) runs everything. A test module is in the fast
tier only when it is listed in FAST_TIER (a new module is in the full tier until it is shown to
be fast); in the fast tier a test that starts a subprocess fails at once, so a listed module
that starts needing one is taken off the list, not silently slowed down."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
#: Modules of pure computation: geometry, parsing, image processing on rendered images.
FAST_TIER = {
    "calibration/test_image_header.py",
    "drivers/camera/test_camera_frames_folder.py",
    "drivers/camera/test_camera_rigs.py",
    "drivers/test_calibrated_rig.py",
    "drivers/test_stream_parser.py",
    "drivers/test_world.py",
    "plans/test_slack.py",
    "runtime/test_blobs.py",
    "runtime/test_calibration_scale.py",
    "runtime/test_drawing.py",
    "runtime/test_led_fix_bound.py",
    "runtime/test_led_matching.py",
    "test_code_limits.py",
    "test_defaults.py",
    "test_layers.py",
}
FAST = os.environ.get("MICAD_TEST_TIER") == "fast"
#: Modules whose tests run at real time (robots on the wire, camera streams, a browser, signals
#: timed against a running process): one after another on one worker of `pytest -n`
#: (`--dist loadgroup`), so two of them never share the cores; every other module runs whole
#: on one worker (its module fixtures are made once).
REAL_TIME = {
    "drivers/camera/test_camera_serving.py",
    "runtime/test_cameras_come_back.py",
    "runtime/test_faults.py",
    "runtime/test_grounded.py",
    "runtime/test_live_view_browser.py",
    "runtime/test_run_cli.py",
    "runtime/test_sigint_inherited_ignored.py",
    "runtime/test_takeover.py",
    "runtime/test_web_viewer.py",
}


def pytest_configure(config):
    config.addinivalue_line("markers", "full: the full tier only (simulator, CLI, subprocess)")
    config.addinivalue_line("markers", "xdist_group(name): tests pytest -n runs on one worker")
    missing = sorted(m for m in FAST_TIER | REAL_TIME if not (HERE / m).is_file())
    if missing:  # a renamed module would silently leave its tier
        raise pytest.UsageError(f"tests/conftest.py names test modules that are gone: {missing}")


def pytest_collection_modifyitems(config, items):
    for item in items:
        rel = Path(str(item.fspath)).resolve().relative_to(HERE).as_posix()
        if rel not in FAST_TIER:
            item.add_marker(pytest.mark.full)
        item.add_marker(pytest.mark.xdist_group("real-time" if rel in REAL_TIME else rel))


@pytest.fixture(autouse=FAST)
def _no_subprocess_in_the_fast_tier(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the fast tier starts no subprocess: take the module off FAST_TIER")

    monkeypatch.setattr(subprocess.Popen, "__init__", refuse)
