"""`micad show` draws a plan file as a PNG of the promised size, and refuses broken plans."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from plans.geometry import to_world
from plans.micad import MicadMethod, Micads
from plans.path import ObjectPath, rotation_radius_m
from plans.plan import Plan, Step, save_plan
from plans.scene import load_scene
from runtime.cli import main
from runtime.commands.show import AUTO_SIZE_PX, BOTTOM_PX, LEFT_PX, TOP_PX, render_plan

SCENES = Path(__file__).resolve().parents[2] / "plans" / "scenes"


def small_plan(n_push: int = 6) -> Plan:
    """The lab scene, a two-segment path, robots at the grasp positions at every step."""
    scene = load_scene(SCENES / "lab.yaml")
    v = scene.object.array()
    contacts, centers = [], []
    for i in range(3):  # discs on edges 0, 1, 2, touching the grown edges at their midpoints
        d = (v[(i + 1) % 3] - v[i]) / np.linalg.norm(v[(i + 1) % 3] - v[i])
        out = np.array([d[1], -d[0]])
        g = (v[i] + v[(i + 1) % 3]) / 2 + scene.robot_radius_m * out
        contacts.append(tuple(map(float, g)))
        centers.append(tuple(map(float, g + 0.08 * out)))
    micads = Micads(
        (0, 1, 2), 0.08, tuple(centers), tuple(contacts), (0.0, 0.0), MicadMethod.DOUBLE_CONTACT
    )
    p = ObjectPath.from_waypoints(
        [scene.start, (6.0, 4.6, 0.8), scene.goal], rotation_radius_m(scene)
    )

    def step(t, kind):
        q = p.pose(t)
        robots = tuple(tuple(map(float, w)) for w in to_world(q, np.asarray(contacts)))
        return Step(float(t), tuple(map(float, q)), robots, kind)

    steps = [
        Step(0.0, tuple(scene.start), tuple(scene.robots_start), "approach"),
        step(0.0, "approach"),
    ]
    steps += [step(t, "push") for t in np.linspace(0, 1, n_push + 1)[1:]]
    steps.append(step(1.0, "grasp"))
    return Plan(
        scene,
        micads,
        0.01,
        tuple(tuple(map(float, w)) for w in p.waypoints),
        tuple(steps),
        {"version": "test", "seed": 0, "created": "2026-12-14T10:00:00+00:00", "timings_s": {}},
    )


@pytest.fixture()
def plan_file(tmp_path) -> Path:
    out = tmp_path / "plan.yaml"
    save_plan(small_plan(), out)
    return out


def test_show_writes_a_png_of_the_workspace_at_the_given_scale(plan_file, tmp_path, capsys):
    png = tmp_path / "plan.png"
    assert (
        main(["show", str(plan_file), "--png", str(png), "--px-per-m", "50", "--every", "2"]) == 0
    )
    img = cv2.imread(str(png), cv2.IMREAD_COLOR)
    canvas, _ = render_plan(small_plan(), every=2, px_per_m=50)
    right = canvas.margins_px[2]  # as wide as the legend needs
    # lab workspace: 14 m x 8 m, plus the margins of title, axes and legend
    assert img.shape == (8 * 50 + TOP_PX + BOTTOM_PX + 1, 14 * 50 + LEFT_PX + right + 1, 3)
    assert "wrote" in capsys.readouterr().out

    def px(x, y):
        return img[int(round(TOP_PX + (8 - y) * 50)), int(round(LEFT_PX + x * 50))]

    assert tuple(px(12.5, 0.3)) == (170, 170, 170)  # inside the desk: obstacle grey
    assert tuple(px(2.5, 7.0)) == (255, 255, 255)  # empty floor stays white
    assert tuple(px(12.6, 6.6)) != (255, 255, 255)  # the object drawn at the goal


def test_default_scale_makes_the_longest_side_the_auto_size(plan_file, tmp_path):
    png = tmp_path / "auto.png"
    assert main(["show", str(plan_file), "--png", str(png)]) == 0
    img = cv2.imread(str(png))
    canvas, _ = render_plan(small_plan())
    assert img.shape[1] == AUTO_SIZE_PX + LEFT_PX + canvas.margins_px[2] + 1


def test_every_k_controls_how_many_objects_are_drawn():
    plan = small_plan(n_push=6)
    _, every_one = render_plan(plan, every=1, px_per_m=20)
    _, every_three = render_plan(plan, every=3, px_per_m=20)
    assert every_one == 1 + 6 + 1  # g(0), every push, the grasp
    assert every_three == 1 + 2 + 1  # g(0), pushes 3 and 6, the grasp


def test_broken_plan_file_exits_2_and_writes_nothing(plan_file, tmp_path, capsys):
    text = plan_file.read_text().replace("kind: grasp", "kind: hold")
    plan_file.write_text(text)
    png = tmp_path / "broken.png"
    assert main(["show", str(plan_file), "--png", str(png)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"micad: error: {plan_file}: steps[") and "kind" in err
    assert len(err.strip().splitlines()) == 1
    assert not png.exists()


def test_every_must_be_positive(plan_file, tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["show", str(plan_file), "--png", str(tmp_path / "x.png"), "--every", "0"])
    assert info.value.code == 2
