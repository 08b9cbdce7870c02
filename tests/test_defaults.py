"""Each default is defined once: the Scout's own (port, baud, wheel order, motion limits) in
drivers/scout/defaults.py, and the driver, the bridge, the fleet file and the command line take
them from there."""

from __future__ import annotations

import inspect
import io
import tokenize
from pathlib import Path

import pytest

from drivers.scout import defaults
from drivers.scout.bridge import ScoutBridge
from drivers.scout.client import ScoutClient, normalise_url
from runtime.config import Limits, default_fleet, load_fleet

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("plans", "drivers", "calibration", "runtime")


def _number_literals(path: Path) -> set[str]:
    tokens = tokenize.generate_tokens(io.StringIO(path.read_text(encoding="utf-8")).readline)
    return {tok.string for tok in tokens if tok.type == tokenize.NUMBER}


@pytest.mark.parametrize("value", [defaults.TCP_PORT, defaults.BAUD])
def test_the_scouts_port_and_baud_are_written_in_one_place(value):
    written = [
        str(path.relative_to(ROOT))
        for layer in LAYERS
        for path in (ROOT / layer).rglob("*.py")
        if str(value) in _number_literals(path)
    ]
    assert written == ["drivers/scout/defaults.py"]


def test_the_built_in_fleet_drives_with_the_scouts_defaults():
    for robot in default_fleet().robots:
        assert robot.wheel_order == defaults.WHEEL_ORDER and robot.baud == defaults.BAUD
        assert robot.limits == Limits(
            defaults.SPEED_MPS,
            defaults.ACCEL_MPS2,
            defaults.TURN_SPEED_RADPS,
            defaults.TURN_ACCEL_RADPS2,
        )


def test_a_fleet_file_that_leaves_settings_out_gets_the_same_defaults(tmp_path):
    fleet = tmp_path / "fleet.yaml"
    fleet.write_text(
        "format: micad-fleet/1\nrobots:\n"
        + "".join(f"  - {{id: r{i}, url: /dev/ttyUSB{i}}}\n" for i in range(3)),
        encoding="utf-8",
    )
    for robot, built_in in zip(load_fleet(fleet).robots, default_fleet().robots, strict=True):
        settings = ("wheel_order", "baud", "limits", "track_width_m", "odometry")
        assert [getattr(robot, s) for s in settings] == [getattr(built_in, s) for s in settings]


def test_the_client_and_the_bridge_default_to_the_same_constants():
    client = inspect.signature(ScoutClient).parameters
    assert client["baud"].default == defaults.BAUD
    assert client["wheel_order"].default == defaults.WHEEL_ORDER
    limits = inspect.signature(ScoutClient.set_limits).parameters
    assert (limits["speed_mps"].default, limits["accel_mps2"].default) == (
        defaults.SPEED_MPS,
        defaults.ACCEL_MPS2,
    )
    bridge = inspect.signature(ScoutBridge).parameters
    assert (bridge["baud"].default, bridge["port"].default) == (defaults.BAUD, defaults.TCP_PORT)
    assert normalise_url("socket://robot") == f"socket://robot:{defaults.TCP_PORT}"
