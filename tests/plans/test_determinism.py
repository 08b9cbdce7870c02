"""Same scene and seed -> the same plan, by construction: OMPL is seeded before it draws any
random number (plans.seeded_ompl), in this process, after other plans, and in a fresh one.

The scene needs planned detours both for the object (a crate on the straight line) and for the
robots' approach (a fence between their start and the object)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from plans.plan import content_hash, load_plan, plan_content
from plans.planner import make_plan
from plans.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]

DETOUR_SCENE = """\
format: micad-scene/1
name: detour
robot_radius: 0.2
object:
  name: triangle
  vertices: [[-0.5, -0.288675], [0.5, -0.288675], [0.0, 0.57735]]
workspace: [0.0, 0.0, 9.0, 6.0]
obstacles:
  - {name: fence, vertices: [[1.0, 0.9], [1.2, 0.9], [1.2, 5.1], [1.0, 5.1]]}
  - {name: crate, vertices: [[4.2, 2.4], [4.8, 2.4], [4.8, 3.6], [4.2, 3.6]]}
start: [2.6, 3.0, 0.0]
goal: [7.0, 3.0, 1.5708]
robots_start: [[0.4, 2.0], [0.4, 3.0], [0.4, 4.0]]
"""


def hash_without_timestamps(plan) -> str:
    content = plan_content(plan)
    content["planner"] = {
        k: v for k, v in content["planner"].items() if k not in ("created", "timings_s")
    }
    return content_hash(content)


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    f = tmp_path_factory.mktemp("detour") / "detour.yaml"
    f.write_text(DETOUR_SCENE)
    return f


@pytest.fixture(scope="module")
def first_plan(scene_file):
    return make_plan(load_scene(scene_file), seed=0)[0]


def test_the_scene_needs_planned_detours_for_object_and_approach(first_plan):
    assert len(first_plan.path) > 2  # not the straight segment
    approach = [s for s in first_plan.steps if s.kind == "approach"]
    # straight approaches would give one step per robot after the start step
    assert len(approach) > 1 + 3


def test_same_seed_gives_identical_steps_in_one_process_after_other_seeds(scene_file, first_plan):
    scene = load_scene(scene_file)
    other = make_plan(scene, seed=1)[0]
    again = make_plan(scene, seed=0)[0]
    assert again.path == first_plan.path
    assert again.steps == first_plan.steps
    assert hash_without_timestamps(again) == hash_without_timestamps(first_plan)
    assert other.path != first_plan.path  # the seed matters, so the equality above means something


def test_same_seed_gives_identical_steps_in_a_fresh_process_without_ompl_seed_errors(
    scene_file, first_plan, tmp_path
):
    out = tmp_path / "plan.yaml"
    proc = subprocess.run(
        [sys.executable, "-m", "runtime.cli", "plan", str(scene_file), "-o", str(out), "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Random number generation" not in proc.stderr
    assert "seed" not in proc.stderr.lower()
    other = load_plan(out)
    assert other.steps == first_plan.steps
    assert hash_without_timestamps(other) == hash_without_timestamps(first_plan)
