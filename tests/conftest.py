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
    "runtime/test_drawing.py",
    "runtime/test_led_fix_bound.py",
    "runtime/test_led_matching.py",
    "test_code_limits.py",
    "test_defaults.py",
    "test_layers.py",
}
FAST = os.environ.get("MICAD_TEST_TIER") == "fast"


def pytest_configure(config):
    config.addinivalue_line("markers", "full: the full tier only (simulator, CLI, subprocess)")


def pytest_collection_modifyitems(config, items):
    for item in items:
        rel = Path(str(item.fspath)).resolve().relative_to(HERE).as_posix()
        if rel not in FAST_TIER:
            item.add_marker(pytest.mark.full)


@pytest.fixture(autouse=FAST)
def _no_subprocess_in_the_fast_tier(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the fast tier starts no subprocess: take the module off FAST_TIER")

    monkeypatch.setattr(subprocess.Popen, "__init__", refuse)
