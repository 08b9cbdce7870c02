"""The fleet file: defaults, a full file, and bad files that each name their key path."""

from __future__ import annotations

import textwrap

import pytest
import yaml

from runtime.config import (
    DEFAULT_FLEET_YAML,
    FleetError,
    default_fleet,
    fleet_from_dict,
    fleet_to_dict,
    load_fleet,
)

FULL = """\
format: micad-fleet/1
robots:
  - id: left
    url: /dev/ttyUSB0
    baud: 9600
    wheel_order: left-first
    track_width_m: 0.34
    limits: {speed_mps: 0.5, accel_mps2: 0.4, turn_speed_radps: 1.5, turn_accel_radps2: 2.0}
    odometry: {growth_per_m: 0.05}
  - id: middle
    url: socket://192.168.1.20:65001
  - id: right
    url: socket://scout-3.lab:65001
defaults:
  track_width_m: 0.35
  limits: {speed_mps: 0.25}
odometry: {growth_per_m: 0.03, growth_per_rad: 0.01, growth_per_step_m: 0.001, initial_m: 0.002}
gating: {budget_m: 0.02, hard_cap_m: 0.05, fix_timeout_s: 0.5}
timeouts: {reply_s: 0.5, connect_s: 3, motion_slack_s: 1.5, heartbeat_s: 0.1, watchdog_s: 1}
"""


def write(tmp_path, text: str):
    p = tmp_path / "fleet.yaml"
    p.write_text(textwrap.dedent(text), encoding="utf-8")
    return p


def test_default_fleet_is_three_simulated_scouts_with_budget_from_plan():
    f = default_fleet()
    assert f.ids == ("scout-1", "scout-2", "scout-3")
    assert f.is_sim
    assert all(
        r.wheel_order == "right-first" and r.track_width_m == pytest.approx(0.345) for r in f.robots
    )
    assert f.gating.budget_m is None
    assert f.budget_for(0.01) == 0.01
    assert f.timeouts.watchdog_s > f.timeouts.heartbeat_s + f.timeouts.reply_s


def test_full_file_reads_every_setting_with_robot_over_defaults_over_builtin(tmp_path):
    f = load_fleet(write(tmp_path, FULL))
    left, middle, right = f.robots
    assert (left.id, left.url, left.baud, left.wheel_order) == (
        "left",
        "/dev/ttyUSB0",
        9600,
        "left-first",
    )
    assert left.is_serial and not left.is_sim
    assert left.track_width_m == 0.34 and middle.track_width_m == 0.35
    assert left.limits.speed_mps == 0.5 and left.limits.turn_accel_radps2 == 2.0
    # middle: speed from `defaults`, the rest built in
    assert middle.limits.speed_mps == 0.25 and middle.limits.accel_mps2 == 0.3
    assert middle.wheel_order == "right-first"
    # odometry: the robot's override over the fleet-wide model, key by key
    assert left.odometry.growth_per_m == 0.05 and left.odometry.growth_per_rad == 0.01
    assert right.odometry.growth_per_m == 0.03 and right.odometry.initial_m == 0.002
    assert (
        f.gating.budget_m == 0.02 and f.gating.hard_cap_m == 0.05 and f.gating.fix_timeout_s == 0.5
    )
    assert f.timeouts.reply_s == 0.5 and f.timeouts.watchdog_s == 1
    assert f.robot("right").url == "socket://scout-3.lab:65001"
    assert f.budget_for(0.01) == 0.02  # an explicit budget ignores the plan's margin


def test_fleet_written_out_reads_back_equal(tmp_path):
    for fleet in (default_fleet(), load_fleet(write(tmp_path, FULL))):
        p = tmp_path / "again.yaml"
        p.write_text(yaml.safe_dump(fleet_to_dict(fleet)), encoding="utf-8")
        assert load_fleet(p) == fleet


def test_budget_from_plan_margin_above_hard_cap_is_refused():
    data = yaml.safe_load(DEFAULT_FLEET_YAML)
    data["gating"]["hard_cap_m"] = 0.005
    fleet = fleet_from_dict(data, "f.yaml")
    with pytest.raises(
        FleetError, match=r"f.yaml: gating.hard_cap_m: .*below the budget 0.01"
    ) as e:
        fleet.budget_for(0.01)
    assert e.value.exit_code == 2


def _with(change) -> dict:
    data = yaml.safe_load(FULL)
    change(data)
    return data


def _set(path: str, value):
    def change(d):
        keys = path.split(".")
        node = d
        for k in keys[:-1]:
            node = node[int(k)] if k.isdigit() else node.setdefault(k, {})
        last = keys[-1]
        if value is DELETE:
            del node[int(last) if last.isdigit() else last]
        elif last.isdigit():
            node[int(last)] = value
        else:
            node[last] = value

    return change


DELETE = object()

BAD = [
    # (change, expected fragment of the message)
    (_set("format", "micad-fleet/2"), r"format: expected 'micad-fleet/1'"),
    (_set("robots", []), r"robots: expected a list of 3 items, got 0"),
    (
        lambda d: d["robots"].append({"id": "four", "url": "sim"}),
        r"robots: expected a list of 3 items, got 4",
    ),
    (_set("robots.1.id", "left"), r"robots\[1\].id: id 'left' is used by robots\[0\] too"),
    (_set("robots.1.id", "has space"), r"robots\[1\].id: expected letters, digits"),
    (_set("robots.1.id", 7), r"robots\[1\].id: expected a non-empty string, got an integer"),
    (_set("robots.1.url", DELETE), r"robots\[1\].url: missing required key"),
    (_set("robots.1.url", "http://scout"), r"robots\[1\].url: expected `sim`, a serial device"),
    (_set("robots.1.url", "socket://host"), r"robots\[1\].url: expected socket://host:port"),
    (_set("robots.1.url", "socket://host:0"), r"robots\[1\].url: expected socket://host:port"),
    (_set("robots.1.url", "socket://host:99999"), r"robots\[1\].url: expected socket://host:port"),
    (_set("robots.1.url", "socket://:65001"), r"robots\[1\].url: expected socket://host:port"),
    (
        _set("robots.1.url", "socket://h:1/x?y"),
        r"robots\[1\].url: expected socket://host:port and nothing else",
    ),
    (
        _set("robots.2.url", "socket://192.168.1.20:65001"),
        r"robots\[2\].url: 'socket://192.168.1.20:65001' is used by robots\[1\] too",
    ),
    (_set("robots.2.url", "sim"), r"robots\[2\].url: expected all robots `sim` or none"),
    (_set("robots.1.baud", 9600), r"robots\[1\].baud: applies to serial devices only"),
    (
        _set("robots.0.baud", 115200),
        r"robots\[0\].baud: expected one of \[4800, 9600, 19200, 38400\]",
    ),
    (_set("robots.0.wheel_order", "right"), r"robots\[0\].wheel_order: expected one of"),
    (_set("robots.0.track_width_m", 0), r"robots\[0\].track_width_m: expected a number > 0"),
    (
        _set("robots.0.track_width_m", 345),
        r"robots\[0\].track_width_m: expected a wheel track in metres",
    ),
    (_set("defaults.track_width_m", -1), r"defaults.track_width_m: expected a number > 0"),
    (_set("robots.0.limits.speed_mps", 0), r"robots\[0\].limits.speed_mps: expected a number > 0"),
    (
        _set("robots.0.limits.speed_mps", 300),
        r"robots\[0\].limits.speed_mps: expected at most 1.0 m/s",
    ),
    (
        _set("robots.0.limits.accel_mps2", -0.1),
        r"robots\[0\].limits.accel_mps2: expected a number > 0",
    ),
    (
        _set("robots.0.limits.turn_speed_radps", 90),
        r"robots\[0\].limits.turn_speed_radps: expected at most .* degrees",
    ),
    (
        _set("robots.0.limits.turn_accel_radps2", "fast"),
        r"robots\[0\].limits.turn_accel_radps2: expected a number, got a string",
    ),
    (_set("robots.0.limits.jerk", 1), r"robots\[0\].limits.jerk: unknown key"),
    (_set("defaults.limits.speed_mps", 0), r"defaults.limits.speed_mps: expected a number > 0"),
    (_set("robots.0.colour", "red"), r"robots\[0\].colour: unknown key"),
    (
        _set("robots.0.odometry.growth_per_m", -0.1),
        r"robots\[0\].odometry.growth_per_m: expected a number >= 0",
    ),
    (
        _set("odometry.growth_per_rad", float("nan")),
        r"odometry.growth_per_rad: expected a finite number",
    ),
    (_set("odometry.growth", 0.1), r"odometry.growth: unknown key"),
    (_set("defaults.odometry", {}), r"defaults.odometry: set the fleet-wide error model"),
    (_set("gating.budget_m", "margin"), r"gating.budget_m: expected a number of metres or 'plan'"),
    (_set("gating.budget_m", 0), r"gating.budget_m: expected a number > 0"),
    (_set("gating.hard_cap_m", 0.01), r"gating.hard_cap_m: expected at least budget_m \(0.02 m\)"),
    (_set("gating.hard_cap_m", True), r"gating.hard_cap_m: expected a number, got a boolean"),
    (_set("gating.fix_timeout_s", 0), r"gating.fix_timeout_s: expected a number > 0"),
    (_set("timeouts.reply_s", 0), r"timeouts.reply_s: expected a number > 0"),
    (_set("timeouts.heartbeat_s", -1), r"timeouts.heartbeat_s: expected a number > 0"),
    (_set("timeouts.watchdog_s", 0.5), r"timeouts.watchdog_s: expected an integer"),
    (_set("timeouts.watchdog_s", 300), r"timeouts.watchdog_s: expected whole seconds in 1..255"),
    (_set("timeouts.watchdog_s", 1), None),  # fine: 1 > 0.1 + 0.5
    (
        lambda d: d["timeouts"].update(watchdog_s=1, reply_s=1.0),
        r"timeouts.watchdog_s: expected more than heartbeat_s \+ reply_s",
    ),
    (_set("cameras", []), r"fleet.yaml: cameras: unknown key"),
    (_set("gating", [1]), r"gating: expected a mapping"),
]


@pytest.mark.parametrize("change,message", BAD, ids=[m or "ok" for _, m in BAD])
def test_bad_fleet_file_names_key_path_and_expectation(tmp_path, change, message):
    p = write(tmp_path, yaml.safe_dump(_with(change)))
    if message is None:
        load_fleet(p)
        return
    with pytest.raises(FleetError, match=message) as e:
        load_fleet(p)
    assert e.value.exit_code == 2
    assert str(e.value).startswith(str(p))
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(
    "text,message",
    [
        ("", r"empty; expected a micad-fleet/1 mapping"),
        ("[1, 2]", r"expected a mapping with keys"),
        ("format: micad-fleet/1\nrobots: [\n", r"line \d+ column \d+: not valid YAML"),
        ("format: micad-fleet/1\n", r"robots: missing required key"),
    ],
)
def test_unreadable_fleet_file_is_one_line_error(tmp_path, text, message):
    with pytest.raises(FleetError, match=message):
        load_fleet(write(tmp_path, text))


def test_missing_fleet_file_is_named(tmp_path):
    with pytest.raises(FleetError, match=r"nope.yaml: no such file"):
        load_fleet(tmp_path / "nope.yaml")


def test_windows_com_port_and_minimal_robots_are_accepted():
    f = fleet_from_dict(
        {
            "format": "micad-fleet/1",
            "robots": [
                {"id": "a", "url": "COM3"},
                {"id": "b", "url": "COM4", "baud": 38400},
                {"id": "c", "url": "/dev/ttyS1"},
            ],
        },
        "x",
    )
    assert [r.baud for r in f.robots] == [38400, 38400, 38400]
    assert not f.is_sim and all(r.is_serial for r in f.robots)
