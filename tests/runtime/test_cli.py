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
