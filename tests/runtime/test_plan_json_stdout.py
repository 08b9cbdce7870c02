"""`micad plan --json` prints pure JSON on stdout even when the approach needs OMPL for a detour:
OMPL runs in a forked child and writes its log lines to the C++ streams (file descriptors 1 and
2) behind Python's back, so this is checked on the real process's stdout."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from shapely.geometry import LineString, Polygon

from plans.plan import load_plan
from plans.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]

#: A robot starts behind a wall between it and the object: its straight way in is blocked.
DETOUR_SCENE = """\
format: micad-scene/1
name: detour
robot_radius: 0.2
object:
  name: triangle
  vertices: [[-0.5, -0.288675], [0.5, -0.288675], [0.0, 0.57735]]
workspace: [0.0, 0.0, 8.0, 5.0]
obstacles:
  - name: wall
    vertices: [[6.0, 1.0], [6.2, 1.0], [6.2, 4.0], [6.0, 4.0]]
start: [2.5, 2.5, 0.0]
goal: [4.0, 2.5, 0.0]
robots_start: [[1.0, 1.0], [7.2, 2.5], [1.0, 4.0]]
"""


def test_plan_json_on_a_scene_whose_approach_needs_a_detour_is_pure_json(tmp_path):
    scene_file = tmp_path / "detour.yaml"
    scene_file.write_text(DETOUR_SCENE)
    out = tmp_path / "plan.yaml"
    done = subprocess.run(
        [sys.executable, "-m", "runtime.cli", "plan", str(scene_file), "-o", str(out), "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)  # nothing but the JSON document: no OMPL "Info:" lines
    assert done.stdout.strip().startswith("{") and done.stdout.count("\n") <= 1
    assert "Info:" not in done.stderr and "Debug:" not in done.stderr  # quiet by default
    # the scene really needed the detour: the straight way from robot 1's start to where it
    # first stands at the object crosses the wall, and its approach goes round it instead
    scene, plan = load_scene(scene_file), load_plan(out)
    wall = Polygon(scene.obstacles[0].vertices)
    first_push = next(i for i, s in enumerate(plan.steps) if s.kind != "approach")
    start, contact = scene.robots_start[1], plan.steps[first_push - 1].robots[1]
    assert LineString([start, contact]).intersects(wall)
    way = [s.robots[1] for s in plan.steps[:first_push]]
    assert not any(LineString([a, b]).intersects(wall) for a, b in zip(way, way[1:]))
    assert len({tuple(p) for p in way}) > 2  # more than one straight segment
    assert report["steps"] == len(plan.steps)
