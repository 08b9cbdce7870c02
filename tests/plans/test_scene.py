"""Scene files: the examples load; every kind of wrong input is named by file and key path."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from plans.scene import SceneError, load_scene, scene_from_dict

SCENES = Path(__file__).resolve().parents[2] / "plans" / "scenes"
GOOD = yaml.safe_load((SCENES / "lab.yaml").read_text())


@pytest.mark.parametrize("name", ["lab", "open", "corridor"])
def test_example_scenes_load_with_ccw_polygons(name):
    scene = load_scene(SCENES / f"{name}.yaml")
    assert scene.name == name
    assert scene.robot_radius_m == pytest.approx(0.2)
    for poly in (scene.object, *scene.obstacles):
        v = poly.array()
        area = 0.5 * sum(v[i - 1][0] * v[i][1] - v[i][0] * v[i - 1][1] for i in range(len(v)))
        assert area > 0


def test_scene_round_trips_through_its_dict_form():
    scene = load_scene(SCENES / "lab.yaml")
    assert scene_from_dict(scene.to_dict(), "again") == scene


def test_clockwise_polygon_is_accepted_and_made_counter_clockwise():
    data = copy.deepcopy(GOOD)
    data["object"]["vertices"] = list(reversed(data["object"]["vertices"]))
    scene = scene_from_dict(data, "cw.yaml")
    ref = scene_from_dict(GOOD, "ccw.yaml")
    assert set(scene.object.vertices) == set(ref.object.vertices)
    v = scene.object.array()
    assert (v[1][0] - v[0][0]) * (v[2][1] - v[1][1]) - (v[1][1] - v[0][1]) * (v[2][0] - v[1][0]) > 0


def _with(path: str, value):
    data = copy.deepcopy(GOOD)
    keys = path.split(".")
    target = data
    for k in keys[:-1]:
        target = target[int(k)] if k.isdigit() else target[k]
    last = keys[-1]
    if value is KeyError:
        del target[int(last) if last.isdigit() else last]
    elif last.isdigit():
        target[int(last)] = value
    else:
        target[last] = value
    return data


BAD = [
    ("format", "micad-scene/2", "format", "micad-scene/1"),
    ("name", KeyError, "name", "missing"),
    ("colour", "red", "colour", "unknown key"),
    ("robot_radius", 0.0, "robot_radius", "> 0"),
    ("robot_radius", -1, "robot_radius", "> 0"),
    ("robot_radius", "big", "robot_radius", "number"),
    ("robot_radius", True, "robot_radius", "number"),
    ("robot_radius", float("nan"), "robot_radius", "finite"),
    ("robot_radius", float("inf"), "robot_radius", "finite"),
    ("object.vertices", [[0, 0], [1, 0]], "object.vertices", "at least 3"),
    ("object.vertices", [[0, 0], [1, 0], [1, 0], [0, 1]], "object.vertices[2]", "repeats"),
    ("object.vertices", [[0, 0], [0.5, 0], [1, 0], [0, 1]], "object.vertices[1]", "collinear"),
    ("object.vertices", [[0, 0], [1, 0], [0.2, 0.2], [0, 1]], "object.vertices", "convex"),
    ("object.vertices", [[0, 0], [1, 1], [1, 0], [0, 1]], "object.vertices", "intersects itself"),
    ("object.vertices", [[0, 0], [1, "x"], [0, 1]], "object.vertices[1][1]", "number"),
    ("object.vertices", [[0, 0], [1, 0, 3], [0, 1]], "object.vertices[1]", "2 items"),
    ("object.name", KeyError, "object.name", "missing"),
    ("workspace", [0, 0, 14], "workspace", "4 items"),
    ("workspace", [14, 0, 0, 8], "workspace", "xmin < xmax"),
    (
        "obstacles.2.vertices",
        [[0, 0], [1, 1], [1, 0], [0, 1]],
        "obstacles[2].vertices",
        "intersects itself",
    ),
    ("obstacles.2.vertices.1", [3.7, float("nan")], "obstacles[2].vertices[1][1]", "finite"),
    ("obstacles.1.name", "pillar-1", "obstacles[1].name", "twice"),
    ("obstacles", {"a": 1}, "obstacles", "list"),
    ("start", [1.6, 1.6], "start", "3 items"),
    ("start", [100.0, 1.6, 0.0], "start", "inside the workspace"),
    ("goal", [12.6, -1.0, 0.0], "goal", "inside the workspace"),
    ("robots_start", [[0.6, 0.6], [2.6, 0.6]], "robots_start", "3 items"),
    ("robots_start.1", [-5, 0.6], "robots_start[1]", "outside the workspace"),
    ("object.height_m", 0.0, "object.height_m", "> 0"),
    ("obstacles.3.height_m", "tall", "obstacles[3].height_m", "number"),
]


@pytest.mark.parametrize("path,value,where,expected", BAD, ids=[f"{b[0]}-{b[3]}" for b in BAD])
def test_bad_scene_field_is_named_with_its_key_path(path, value, where, expected):
    with pytest.raises(SceneError) as err:
        scene_from_dict(_with(path, value), "bad.yaml")
    message = str(err.value)
    assert message.startswith(f"bad.yaml: {where}:"), message
    assert expected in message
    assert "\n" not in message


def test_heights_default_when_absent_and_round_trip_when_given():
    from plans.scene import DEFAULT_OBJECT_HEIGHT_M, DEFAULT_OBSTACLE_HEIGHT_M

    plain = scene_from_dict(GOOD, "lab.yaml")
    assert plain.object_height_m == DEFAULT_OBJECT_HEIGHT_M == 0.3
    assert plain.obstacle_heights_m() == (DEFAULT_OBSTACLE_HEIGHT_M,) * len(plain.obstacles)
    assert (
        "height_m" not in plain.to_dict()["object"]
    )  # plans of height-less scenes keep their hash
    data = _with("obstacles.1.height_m", 2.5)
    data["object"]["height_m"] = 0.6
    tall = scene_from_dict(data, "tall.yaml")
    assert tall.object_height_m == 0.6
    assert tall.obstacle_heights_m()[1] == 2.5
    assert tall.obstacle_heights_m()[0] == DEFAULT_OBSTACLE_HEIGHT_M
    assert scene_from_dict(tall.to_dict(), "again") == tall


def test_yaml_syntax_error_names_the_line(tmp_path):
    f = tmp_path / "broken.yaml"
    f.write_text("format: micad-scene/1\nname: [unclosed\n")
    with pytest.raises(SceneError, match=r"broken.yaml: line \d+ column \d+: not valid YAML"):
        load_scene(f)


def test_missing_and_empty_files_are_scene_errors(tmp_path):
    with pytest.raises(SceneError, match="no such file"):
        load_scene(tmp_path / "nope.yaml")
    (tmp_path / "empty.yaml").write_text("")
    with pytest.raises(SceneError, match="empty"):
        load_scene(tmp_path / "empty.yaml")


def test_cli_reports_a_bad_scene_in_one_line_with_exit_status_2(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(_with("robot_radius", -0.2)))
    proc = subprocess.run(
        [sys.executable, "-m", "runtime.cli", "micads", str(f)], capture_output=True, text=True
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "robot_radius" in lines[0] and "Traceback" not in proc.stderr


UNIT_MISTAKES = [
    ("goal.2", 90.0, "goal[2]", "degrees?"),
    ("start.2", -7.0, "start[2]", "degrees?"),
    ("robot_radius", 200.0, "robot_radius", "millimetres?"),
]


@pytest.mark.parametrize("path,value,where,hint", UNIT_MISTAKES, ids=[u[0] for u in UNIT_MISTAKES])
def test_values_in_the_wrong_unit_are_refused_with_a_hint(path, value, where, hint):
    with pytest.raises(SceneError) as err:
        scene_from_dict(_with(path, value), "bad.yaml")
    message = str(err.value)
    assert message.startswith(f"bad.yaml: {where}:") and hint in message, message


def test_a_full_turn_and_a_one_metre_robot_are_still_accepted():
    scene = scene_from_dict(_with("robot_radius", 1.0), "ok.yaml")
    assert scene.robot_radius_m == 1.0
    goal = list(GOOD["goal"][:2]) + [-6.28]
    assert scene_from_dict(_with("goal", goal), "ok.yaml").goal[2] == -6.28


def test_a_plan_given_as_a_scene_is_named_a_plan_with_what_takes_it(tmp_path):
    plan = Path(__file__).resolve().parents[2] / "plans" / "examples" / "open.yaml"
    with pytest.raises(SceneError) as err:
        load_scene(plan)
    message = str(err.value)
    assert message.startswith(f"{plan}: format: this is a plan file (micad-plan/1), not a scene")
    assert f"micad run|verify|show {plan}" in message
