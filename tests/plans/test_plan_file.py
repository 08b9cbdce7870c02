"""Plan files: what save_plan writes, load_plan reads back exactly; anything else is refused by name."""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from plans.geometry import to_world
from plans.micad import MicadMethod, Micads
from plans.path import ObjectPath, rotation_radius_m
from plans.plan import (
    PLAN_FORMAT,
    Plan,
    PlanError,
    Step,
    content_hash,
    load_plan,
    object_path,
    plan_from_dict,
    plan_to_dict,
    save_plan,
)
from plans.scene import load_scene
from runtime.cli import exit_status

SCENES = Path(__file__).resolve().parents[2] / "plans" / "scenes"


def hand_micads(scene, radius_m=0.08) -> Micads:
    """Discs touching grown edges 0, 1, 2 at their midpoints (the triangle's true MICaD layout)."""
    v = scene.object.array()
    centers, contacts = [], []
    for i in range(3):
        a, b = v[i], v[(i + 1) % len(v)]
        d = (b - a) / np.linalg.norm(b - a)
        out = np.array([d[1], -d[0]])
        g = (a + b) / 2 + scene.robot_radius_m * out
        contacts.append(tuple(map(float, g)))
        centers.append(tuple(map(float, g + radius_m * out)))
    return Micads(
        edges=(0, 1, 2),
        radius_m=radius_m,
        centers=tuple(centers),
        contacts=tuple(contacts),
        normal_point=(0.0, 0.0),
        method=MicadMethod.DOUBLE_CONTACT,
    )


def hand_plan(scene=None, n_push=4) -> Plan:
    """A small but well-formed plan: approach from robots_start, n pushes, the grasp."""
    scene = scene or load_scene(SCENES / "lab.yaml")
    micads = hand_micads(scene)
    waypoints = [scene.start, (6.0, 4.6, 0.8), scene.goal]
    p = ObjectPath.from_waypoints(waypoints, rotation_radius_m(scene))

    def grasp_at(t):
        q = p.pose(t)
        return tuple(tuple(map(float, w)) for w in to_world(q, np.asarray(micads.contacts)))

    steps = [
        Step(0.0, tuple(map(float, p.pose(0.0))), tuple(scene.robots_start), "approach"),
        Step(0.0, tuple(map(float, p.pose(0.0))), grasp_at(0.0), "approach"),
    ]
    for t in np.linspace(0, 1, n_push + 1)[1:]:
        steps.append(Step(float(t), tuple(map(float, p.pose(t))), grasp_at(t), "push"))
    steps.append(Step(1.0, tuple(map(float, p.pose(1.0))), grasp_at(1.0), "grasp"))
    return Plan(
        scene=scene,
        micads=micads,
        margin_m=0.01,
        path=tuple(tuple(map(float, w)) for w in p.waypoints),
        steps=tuple(steps),
        planner={
            "version": "0.1.0",
            "seed": 7,
            "created": "2026-12-14T10:00:00+00:00",
            "timings_s": {"micads": 0.2, "path": 0.31},
            "options": {"form": "discs"},
        },
    )


@pytest.fixture(scope="module")
def plan() -> Plan:
    return hand_plan()


def test_round_trip_gives_back_the_same_plan(plan, tmp_path):
    out = tmp_path / "plan.yaml"
    written = save_plan(plan, out)
    loaded = load_plan(out)
    assert loaded == written
    assert dataclasses.replace(loaded, hash="") == plan
    assert loaded.source == str(out)
    assert loaded.hash == plan_to_dict(plan)["hash"]
    assert yaml.safe_load(out.read_text()) == plan_to_dict(loaded)


def test_file_starts_with_the_format_and_hash_is_sha256_hex(plan, tmp_path):
    out = tmp_path / "plan.yaml"
    save_plan(plan, out)
    data = yaml.safe_load(out.read_text())
    assert data["format"] == PLAN_FORMAT and list(data)[0] == "format" and list(data)[-1] == "hash"
    assert re.fullmatch(r"[0-9a-f]{64}", data["hash"])


def test_saving_is_deterministic(plan, tmp_path):
    save_plan(plan, tmp_path / "a.yaml")
    save_plan(plan, tmp_path / "b.yaml")
    assert (tmp_path / "a.yaml").read_bytes() == (tmp_path / "b.yaml").read_bytes()


def test_tampered_robot_target_is_caught_by_the_hash(plan, tmp_path):
    out = tmp_path / "plan.yaml"
    save_plan(plan, out)
    data = yaml.safe_load(out.read_text())
    data["steps"][3]["robots"][1][0] += 0.001
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(PlanError, match=rf"{out}: hash: does not match the content"):
        load_plan(out)


def test_same_numbers_written_differently_keep_the_hash(plan, tmp_path):
    out = tmp_path / "plan.yaml"
    save_plan(plan, out)
    text = out.read_text().replace("margin_m: 0.01", "margin_m: 1.0e-2")
    assert "1.0e-2" in text
    out.write_text(text)
    assert load_plan(out).margin_m == 0.01


def test_object_path_rebuilds_p_of_t_from_the_file(plan, tmp_path):
    loaded = save_plan(plan, tmp_path / "plan.yaml")
    p = object_path(loaded)
    for s in loaded.steps:
        np.testing.assert_allclose(p.pose(s.t), s.object, atol=1e-12)


def _set(data, keys, value):
    node = data
    for k in keys[:-1]:
        node = node[k]
    if value is DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value


DELETE = object()
N = len(hand_plan().steps)  # steps of the fixture plan: 2 approach, 4 push, 1 grasp


def _retime(data, i, t):
    """Move step i to parameter t, keeping its object consistent with the path."""
    scene = load_scene(SCENES / "lab.yaml")
    p = ObjectPath.from_waypoints(data["path"], rotation_radius_m(scene))
    data["steps"][i]["t"] = t
    data["steps"][i]["object"] = [float(v) for v in p.pose(t)]


CASES = [
    # (id, edit(data), expected key path, expected words)
    ("format", lambda d: _set(d, ["format"], "micad-plan/2"), "format", "expected 'micad-plan/1'"),
    ("unknown-key", lambda d: _set(d, ["extra"], 1), "extra", "unknown key"),
    ("missing-steps", lambda d: _set(d, ["steps"], DELETE), "steps", "missing required key"),
    ("units", lambda d: _set(d, ["units", "length"], "mm"), "units.length", "expected 'm'"),
    ("seed-missing", lambda d: _set(d, ["planner", "seed"], DELETE), "planner.seed", "missing"),
    ("seed-negative", lambda d: _set(d, ["planner", "seed"], -1), "planner.seed", ">= 0"),
    ("seed-float", lambda d: _set(d, ["planner", "seed"], 1.5), "planner.seed", "integer"),
    ("version", lambda d: _set(d, ["planner", "version"], 3), "planner.version", "string"),
    (
        "created",
        lambda d: _set(d, ["planner", "created"], "yesterday"),
        "planner.created",
        "ISO-8601",
    ),
    (
        "timing",
        lambda d: _set(d, ["planner", "timings_s", "path"], -1.0),
        "planner.timings_s.path",
        ">= 0",
    ),
    (
        "timings-list",
        lambda d: _set(d, ["planner", "timings_s"], [1]),
        "planner.timings_s",
        "mapping",
    ),
    (
        "option",
        lambda d: _set(d, ["planner", "options", "form"], [1]),
        "planner.options.form",
        "string, number",
    ),
    ("scene-radius", lambda d: _set(d, ["scene", "robot_radius"], 0), "scene.robot_radius", "> 0"),
    (
        "scene-vertex",
        lambda d: _set(d, ["scene", "obstacles", 0, "vertices", 1, 0], "a"),
        "scene.obstacles[0].vertices[1][0]",
        "number",
    ),
    ("edges-length", lambda d: _set(d, ["micads", "edges"], [0, 1]), "micads.edges", "3 items"),
    ("edges-range", lambda d: _set(d, ["micads", "edges", 2], 7), "micads.edges[2]", "below 3"),
    (
        "edges-repeat",
        lambda d: _set(d, ["micads", "edges"], [0, 0, 1]),
        "micads.edges",
        "three different",
    ),
    ("radius", lambda d: _set(d, ["micads", "radius_m"], 0.0), "micads.radius_m", "> 0"),
    ("method", lambda d: _set(d, ["micads", "method"], "magic"), "micads.method", "one of"),
    ("center", lambda d: _set(d, ["micads", "centers", 1], [1.0]), "micads.centers[1]", "2 items"),
    (
        "contact-nan",
        lambda d: _set(d, ["micads", "contacts", 2, 1], math.nan),
        "micads.contacts[2][1]",
        "finite",
    ),
    (
        "normal-point",
        lambda d: _set(d, ["micads", "normal_point"], True),
        "micads.normal_point",
        "list",
    ),
    ("margin-negative", lambda d: _set(d, ["margin_m"], -0.1), "margin_m", ">= 0"),
    (
        "margin-too-big",
        lambda d: _set(d, ["margin_m"], 0.5),
        "margin_m",
        "smaller than the MICaD radius",
    ),
    ("path-short", lambda d: _set(d, ["path"], [[1.6, 1.6, 0.0]]), "path", "at least 2"),
    ("path-pose", lambda d: _set(d, ["path", 1], [1.0, 2.0]), "path[1]", "3 items"),
    ("path-inf", lambda d: _set(d, ["path", 1, 2], math.inf), "path[1][2]", "finite"),
    ("path-start", lambda d: _set(d, ["path", 0, 0], 1.7), "path[0]", "scene's start"),
    ("path-goal", lambda d: _set(d, ["path", 2, 2], 1.0), "path[2]", "scene's goal"),
    ("steps-one", lambda d: _set(d, ["steps"], d["steps"][:1]), "steps", "at least 2"),
    ("step-not-mapping", lambda d: _set(d, ["steps", 2], [0.5]), "steps[2]", "mapping"),
    (
        "step-kind-missing",
        lambda d: _set(d, ["steps", 2, "kind"], DELETE),
        "steps[2].kind",
        "missing",
    ),
    ("step-t-range", lambda d: _set(d, ["steps", 3, "t"], 1.5), "steps[3].t", "[0, 1]"),
    ("step-t-order", lambda d: _retime(d, 3, 0.1), "steps[3].t", "non-decreasing"),
    ("step-t-bool", lambda d: _set(d, ["steps", 3, "t"], True), "steps[3].t", "number"),
    (
        "step-object",
        lambda d: _set(d, ["steps", 3, "object", 1], 0.0),
        "steps[3].object",
        "from the path",
    ),
    (
        "step-robots-two",
        lambda d: _set(d, ["steps", 3, "robots"], d["steps"][3]["robots"][:2]),
        "steps[3].robots",
        "3 items",
    ),
    (
        "step-robot-outside",
        lambda d: _set(d, ["steps", 3, "robots", 2], [20.0, 1.0]),
        "steps[3].robots[2]",
        "outside the workspace",
    ),
    ("step-kind", lambda d: _set(d, ["steps", 3, "kind"], "jump"), "steps[3].kind", "one of"),
    (
        "first-not-approach",
        lambda d: _set(d, ["steps", 0, "kind"], "push"),
        "steps[0].kind",
        "first step to be an approach",
    ),
    (
        "approach-late",
        lambda d: _set(d, ["steps", 4, "kind"], "approach"),
        "steps[4].kind",
        "approach steps only at the start",
    ),
    (
        "approach-moving",
        lambda d: _retime(d, 1, 0.0) or _set(d, ["steps", 2, "kind"], "approach"),
        "steps[2].t",
        "t = 0",
    ),
    (
        "grasp-early",
        lambda d: _set(d, ["steps", 3, "kind"], "grasp"),
        "steps[3].kind",
        "grasp only as the last",
    ),
    (
        "last-not-grasp",
        lambda d: _set(d, ["steps", N - 1, "kind"], "push"),
        f"steps[{N - 1}].kind",
        "grasp at t = 1",
    ),
    ("hash-format", lambda d: _set(d, ["hash"], "abc"), "hash", "64 lowercase hex"),
]


@pytest.mark.parametrize("edit, where, words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_every_wrong_field_is_refused_with_its_key_path(plan, edit, where, words):
    data = copy.deepcopy(plan_to_dict(plan))
    edit(data)
    if where != "hash":
        data["hash"] = "0" * 64  # the field check must fire before (and without) the hash check
    with pytest.raises(PlanError) as info:
        plan_from_dict(data, "bad.yaml", check_hash=False)
    msg = str(info.value)
    assert msg.startswith(f"bad.yaml: {where}: "), msg
    assert words in msg, msg
    assert exit_status(info.value) == 2


@pytest.mark.parametrize(
    "text, words",
    [
        ("", "empty"),
        ("format: [unclosed\n", "not valid YAML"),
        ("- 1\n- 2\n", "expected a mapping"),
    ],
)
def test_unreadable_files_are_plan_errors(tmp_path, text, words):
    f = tmp_path / "p.yaml"
    f.write_text(text)
    with pytest.raises(PlanError, match=words):
        load_plan(f)


def test_missing_file_is_a_plan_error(tmp_path):
    with pytest.raises(PlanError, match="no such file"):
        load_plan(tmp_path / "nope.yaml")


def test_invalid_plan_is_not_written_and_the_old_file_survives(plan, tmp_path):
    out = tmp_path / "plan.yaml"
    save_plan(plan, out)
    before = out.read_bytes()
    s = plan.steps[3]
    broken = dataclasses.replace(
        plan, steps=plan.steps[:3] + (dataclasses.replace(s, t=math.nan),) + plan.steps[4:]
    )
    with pytest.raises(PlanError, match=r"steps\[3\]\.t: expected a finite number"):
        save_plan(broken, out)
    assert out.read_bytes() == before
    assert os.listdir(tmp_path) == ["plan.yaml"]


def test_failing_serialisation_leaves_the_old_file_intact(plan, tmp_path, monkeypatch):
    out = tmp_path / "plan.yaml"
    save_plan(plan, out)
    before = out.read_bytes()

    def explode(*args, **kwargs):
        raise yaml.representer.RepresenterError("cannot represent")

    monkeypatch.setattr(yaml, "dump", explode)  # what save_plan writes with
    with pytest.raises(yaml.representer.RepresenterError):
        save_plan(dataclasses.replace(plan, margin_m=0.02), out)
    assert out.read_bytes() == before
    assert os.listdir(tmp_path) == ["plan.yaml"]


def test_hash_ignores_the_hash_key_and_covers_everything_else(plan):
    data = plan_to_dict(plan)
    assert content_hash(data) == data["hash"]
    other = copy.deepcopy(data)
    other["scene"]["obstacles"][0]["name"] = "pillar-x"
    assert content_hash(other) != data["hash"]


def test_integers_where_floats_belong_still_give_a_loadable_file(plan, tmp_path):
    scene = dataclasses.replace(plan.scene, workspace=(0, 0, 14, 8), robot_radius_m=1 / 5)
    out = tmp_path / "plan.yaml"
    save_plan(dataclasses.replace(plan, scene=scene, margin_m=0), out)
    loaded = load_plan(out)
    assert loaded.scene.workspace == (0.0, 0.0, 14.0, 8.0) and loaded.margin_m == 0.0
