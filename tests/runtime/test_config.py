"""The fleet file: defaults, a full file, and bad files that each name their key path."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import pytest
import yaml

from runtime.cli import exit_status
from runtime.config import (
    DEFAULT_FLEET_YAML,
    FleetError,
    canonical_address,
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
    assert exit_status(e.value) == 2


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
        r"robots\[0\].track_width_m: expected 0.1 to 1 m \(a wheel track in metres",
    ),
    (_set("defaults.track_width_m", -1), r"defaults.track_width_m: expected a number > 0"),
    (_set("robots.0.limits.speed_mps", 0), r"robots\[0\].limits.speed_mps: expected a number > 0"),
    (
        _set("robots.0.limits.speed_mps", 300),
        r"robots\[0\].limits.speed_mps: expected 0.01 to 1 m/s",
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
    assert exit_status(e.value) == 2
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


# -- raw bad files: what YAML itself can hide (duplicate keys, nesting, NUL), wrong containers,
# ids and urls that only look right, one robot under two spellings of its address -------------

ROBOTS = """\
robots:
  - {id: a, url: "socket://127.0.0.1:47511"}
  - {id: b, url: "socket://127.0.0.1:47512"}
  - {id: c, url: "socket://127.0.0.1:47513"}
"""
HEAD = "format: micad-fleet/1\n"
OK_TEXT = HEAD + ROBOTS


def _robots(a: str, b: str, c: str = "socket://127.0.0.1:47513") -> str:
    return (
        HEAD
        + f"robots:\n  - {{id: a, url: '{a}'}}\n  - {{id: b, url: '{b}'}}\n"
        + (f"  - {{id: c, url: '{c}'}}\n")
    )


def _same_robot(first: str, second: str):
    return (
        _robots(first, second),
        rf"robots\[1\].url: '{re.escape(second)}' is used by robots\[0\] too "
        rf"\(as '{re.escape(first)}': one address\)",
    )


DEEP_LIST = "[" * 3000 + "]" * 3000
BAD_TEXT = {
    # YAML that reads differently from how it looks
    "duplicate-top-key": (OK_TEXT + ROBOTS, r"robots: key given on lines 2 and 6"),
    "duplicate-format": (HEAD + "format: micad-fleet/2\n" + ROBOTS, r"format: key given on lines"),
    "duplicate-robot-key": (
        OK_TEXT.replace("{id: b,", "{id: b, id: z,"),
        r"robots\[1\].id: key given twice on line 4",
    ),
    "duplicate-nested-key": (
        OK_TEXT + "defaults:\n  limits:\n    speed_mps: 0.2\n    speed_mps: 0.4\n",
        r"defaults.limits.speed_mps: key given on lines 8 and 9",
    ),
    "duplicate-bool-key": (OK_TEXT + "gating:\n  yes: 1\n  true: 2\n", r"gating.True: key given"),
    "deep-list": (HEAD + "robots: " + DEEP_LIST + "\n", r"nested more than 64 levels deep"),
    "deep-mapping": (
        HEAD + "defaults: " + "{a: " * 3000 + "1" + "}" * 3000 + "\n",
        r"nested more than 64 levels deep",
    ),
    "deep-block-list": (HEAD + "robots:\n" + "- " * 3000 + "x\n", r"nested more than 64 levels"),
    "nul-in-value": (OK_TEXT + "rig: a\x00b\n", r"line 6 column 7: character U\+0000 is not"),
    "nul-in-comment": (OK_TEXT + "# \x00\n", r"line 6 column 3: character U\+0000"),
    "bell-character": (OK_TEXT.replace("id: a", "id: a\x07"), r"character U\+0007"),
    "two-documents": (
        OK_TEXT + "---\n" + OK_TEXT,
        r"not valid YAML \(but found another document\)",
    ),
    "undefined-alias": (OK_TEXT + "defaults: *nothing\n", r"found undefined alias"),
    "python-tag": (
        OK_TEXT + "defaults: !!python/object/apply:os.system [true]\n",
        r"not valid YAML \(could not determine a constructor",
    ),
    "tab-indent": (OK_TEXT + "gating:\n\thard_cap_m: 0.1\n", r"not valid YAML"),
    # containers of the wrong type are not "empty"
    "defaults-list": (OK_TEXT + "defaults: []\n", r"defaults: expected a mapping.*got a list"),
    "defaults-false": (OK_TEXT + "defaults: false\n", r"defaults: expected a mapping.*boolean"),
    "defaults-zero": (OK_TEXT + "defaults: 0\n", r"defaults: expected a mapping.*an integer"),
    "defaults-string": (OK_TEXT + "defaults: ''\n", r"defaults: expected a mapping.*a string"),
    "gating-list": (OK_TEXT + "gating: []\n", r"gating: expected a mapping.*got a list"),
    "timeouts-false": (OK_TEXT + "timeouts: false\n", r"timeouts: expected a mapping"),
    "odometry-zero": (OK_TEXT + "odometry: 0\n", r"odometry: expected a mapping"),
    "robot-limits-list": (
        OK_TEXT.replace("{id: a,", "{limits: [], id: a,"),
        r"robots\[0\].limits: expected a mapping",
    ),
    "robot-odometry-false": (
        OK_TEXT.replace("{id: a,", "{odometry: false, id: a,"),
        r"robots\[0\].odometry: expected a mapping",
    ),
    "robots-null": (HEAD + "robots:\n", r"robots: expected a list, got nothing"),
    "robots-mapping": (HEAD + "robots: {a: 1}\n", r"robots: expected a list, got a mapping"),
    "robot-is-number": (HEAD + "robots: [1, 2, 3]\n", r"robots\[0\]: expected a mapping"),
    # ids and urls that only look right
    "id-trailing-newline": (
        OK_TEXT.replace("{id: a,", '{id: "a\\n",'),
        r"robots\[0\].id: expected letters, digits, .* got 'a\\n'",
    ),
    "id-block-scalar": (
        HEAD + "robots:\n  - id: |\n      a\n    url: sim\n  - {id: b, url: sim}\n"
        "  - {id: c, url: sim}\n",
        r"robots\[0\].id: expected letters, digits",
    ),
    "serial-trailing-newline": (
        _robots("/dev/ttyUSB0\n", "/dev/ttyUSB1", "/dev/ttyUSB2").replace(
            "'/dev/ttyUSB0\n'", '"/dev/ttyUSB0\\n"'
        ),
        r"robots\[0\].url: expected `sim`, .* without spaces",
    ),
    "url-trailing-newline": (
        OK_TEXT.replace('"socket://127.0.0.1:47511"', '"socket://127.0.0.1:47511\\n"'),
        r"robots\[0\].url: .*without spaces or control characters",
    ),
    "url-unbalanced-bracket": (
        _robots("socket://[::1", "socket://[::1]:47512"),
        r"robots\[0\].url: expected socket://host:port with a port in 1..65535, got "
        r"'socket://\[::1'",
    ),
    "url-ipv6-no-port": (_robots("socket://[::1]", "socket://[::1]:2"), r"robots\[0\].url"),
    "url-port-not-number": (_robots("socket://h:x1", "socket://h:2"), r"robots\[0\].url"),
    "url-bad-host-char": (_robots("socket://h*st:1", "socket://h:2"), r"expected a host name"),
    "url-space": (_robots("socket://127.0.0.1 :1", "socket://h:2"), r"without spaces"),
    # one robot, two spellings
    "same-address-127.1": _same_robot("socket://127.0.0.1:47511", "socket://127.1:47511"),
    "same-address-localhost": _same_robot("socket://localhost:47511", "socket://127.0.0.1:47511"),
    "same-address-port-zero": _same_robot("socket://127.0.0.1:47511", "socket://127.0.0.1:047511"),
    "same-address-ipv6-loopback": _same_robot("socket://[::1]:47511", "socket://localhost:47511"),
    "same-address-mapped": _same_robot(
        "socket://10.0.0.12:65001", "socket://[::ffff:10.0.0.12]:65001"
    ),
    "same-address-hex": _same_robot("socket://10.0.0.12:65001", "socket://0xa.0.0.12:65001"),
    "same-address-integer": _same_robot("socket://127.0.0.1:47511", "socket://2130706433:47511"),
    "same-address-octal": _same_robot("socket://10.0.0.8:65001", "socket://012.0.0.010:65001"),
    "same-address-ipv6-zeros": _same_robot(
        "socket://[fd00::12]:65001", "socket://[fd00:0:0:0:0:0:0:12]:65001"
    ),
    "same-address-name-case": _same_robot(
        "socket://scout-3.lab:65001", "socket://SCOUT-3.lab.:65001"
    ),
    "same-address-any": _same_robot("socket://0.0.0.0:47511", "socket://127.0.0.1:47511"),
    "same-serial-device": _same_robot("/dev/ttyUSB0", "/dev/../dev/ttyUSB0"),
    # the rig key
    "rig-list": (OK_TEXT + "rig: []\n", r"rig: expected a non-empty string, got a list"),
    "rig-empty": (OK_TEXT + "rig: ''\n", r"rig: expected a non-empty string"),
    "rig-number": (OK_TEXT + "rig: 5\n", r"rig: expected a non-empty string, got an integer"),
    "rig-nul-escape": (OK_TEXT + 'rig: "a\\0b.yaml"\n', r"rig: expected the path of a micad-rig/1"),
    "rig-trailing-space": (OK_TEXT + 'rig: "lab.yaml "\n', r"rig: expected the path"),
}


@pytest.mark.parametrize("text,message", BAD_TEXT.values(), ids=BAD_TEXT.keys())
def test_raw_bad_fleet_file_is_one_line_naming_file_and_what_was_expected(tmp_path, text, message):
    p = tmp_path / "fleet.yaml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(FleetError, match=message) as e:
        load_fleet(p)
    assert exit_status(e.value) == 2
    assert str(e.value).startswith(f"{p}: ")
    assert "\n" not in str(e.value) and "\x00" not in str(e.value)


def test_bad_fleet_corpus_has_at_least_40_files():
    assert len(BAD) + len(BAD_TEXT) >= 40 and len(BAD_TEXT) >= 40


def test_non_utf8_fleet_file_is_one_line(tmp_path):
    p = tmp_path / "fleet.yaml"
    p.write_bytes(OK_TEXT.encode() + b"# \xff\xfe\n")
    with pytest.raises(FleetError, match=r"byte \d+: not UTF-8 text"):
        load_fleet(p)


@pytest.mark.parametrize(
    "urls",
    [
        ("socket://127.0.0.1:47511", "socket://127.0.0.2:47512", "socket://localhost:47513"),
        ("socket://10.0.0.11:65001", "socket://10.0.0.12:65001", "socket://10.0.0.13:65001"),
        ("socket://[::1]:1", "socket://[::1]:2", "socket://[fe80::1%eth0]:1"),
        ("/dev/ttyUSB0", "/dev/ttyUSB1", "COM3"),
    ],
)
def test_distinct_addresses_are_accepted(urls):
    f = fleet_from_dict(
        {
            "format": "micad-fleet/1",
            "robots": [{"id": f"r{i}", "url": u} for i, u in enumerate(urls)],
        },
        "x",
    )
    assert tuple(r.url for r in f.robots) == urls


def test_canonical_address_joins_every_spelling_of_one_host():
    one = {
        canonical_address(u)
        for u in (
            "socket://127.0.0.1:47511",
            "socket://127.1:47511",
            "socket://localhost:47511",
            "socket://LOCALHOST.:47511",
            "socket://[::1]:47511",
            "socket://[::ffff:127.0.0.1]:47511",
            "socket://0177.0.0.1:047511",
            "socket://2130706433:47511",
        )
    }
    assert len(one) == 1
    assert canonical_address("socket://10.0.0.1:1") != canonical_address("socket://10.0.0.2:1")


def test_empty_sections_written_as_a_bare_key_are_defaults(tmp_path):
    f = load_fleet(write(tmp_path, OK_TEXT + "defaults:\ngating:\ntimeouts:\nodometry:\n"))
    assert f.robots[0].track_width_m == pytest.approx(0.345) and f.rig_path is None


def test_yaml_merge_keys_may_override_what_they_merge(tmp_path):
    text = (
        OK_TEXT + "defaults:\n  limits: {<<: {speed_mps: 0.2, accel_mps2: 0.2}, speed_mps: 0.25}\n"
    )
    f = load_fleet(write(tmp_path, text))
    assert f.robots[0].limits.speed_mps == 0.25 and f.robots[0].limits.accel_mps2 == 0.2


def test_rig_path_is_relative_to_the_fleet_file_and_survives_writing_out(tmp_path):
    (tmp_path / "fleets").mkdir()
    p = tmp_path / "fleets" / "fleet.yaml"
    p.write_text(OK_TEXT + "rig: ../rigs/lab.yaml\n", encoding="utf-8")
    f = load_fleet(p)
    assert f.rig_path.resolve() == (tmp_path / "rigs" / "lab.yaml").resolve()
    again = tmp_path / "again.yaml"
    again.write_text(yaml.safe_dump(fleet_to_dict(f)), encoding="utf-8")
    assert load_fleet(again).rig_path.resolve() == f.rig_path.resolve()


def test_shipped_lab_example_fleet_reads_with_its_rig_path():
    p = Path(__file__).resolve().parents[2] / "plans" / "fleets" / "lab-example.yaml"
    f = load_fleet(p)
    assert [r.url for r in f.robots] == [f"socket://127.0.0.1:{65001 + i}" for i in range(3)]
    assert f.rig_path.resolve() == (p.parent.parent / "rigs" / "lab.yaml").resolve()


def test_shipped_lab_example_fleet_has_the_error_model_the_lab_plan_is_certified_with():
    # An operator copying the example must be able to run the lab plan: a cruder odometry model
    # there made its large in-place turns use up the slack, and the run paused at step 7.
    p = Path(__file__).resolve().parents[2] / "plans" / "fleets" / "lab-example.yaml"
    example, built_in = load_fleet(p), default_fleet()
    assert [r.odometry for r in example.robots] == [r.odometry for r in built_in.robots]
    assert example.timeouts.heartbeat_s == built_in.timeouts.heartbeat_s
