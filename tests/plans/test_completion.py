"""`micad plan` plans whenever a plan can be found: where Algorithm 1 gets stuck the object path
is re-planned locally with more clearance (reported), the plan it then makes is certified, and
when nothing works the error names the place and the obstacle."""

from __future__ import annotations

from pathlib import Path

import pytest

from plans.algorithm1 import StepBlocked
from plans.completion import _why_not
from plans.path import PlanningError
from plans.planner import make_plan
from plans.scene import load_scene
from plans.verify import verify_plan

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "plans" / "scenes"
#: With this little clearance the lab path passes chair-2 too closely for the robots' discs.
TIGHT_CLEARANCE_M = 0.02


@pytest.fixture(scope="module")
def lab():
    return load_scene(SCENES / "lab.yaml")


def test_a_tight_clearance_leaves_algorithm_1_stuck_without_re_planning(lab):
    with pytest.raises(StepBlocked) as err:
        make_plan(lab, clearance_m=TIGHT_CLEARANCE_M, complete=False)
    assert 0 < err.value.t < 1


@pytest.fixture(scope="module")
def replanned(lab):
    return make_plan(lab, clearance_m=TIGHT_CLEARANCE_M)


def test_where_algorithm_1_gets_stuck_the_path_is_re_planned_locally_and_certified(replanned):
    plan, report = replanned
    assert report["strategy"].startswith("local clearance")
    assert len(report["attempts"]) >= 2 and "CLEAR fails" in report["attempts"][0]
    options = plan.planner["options"]
    assert options["clearance_m"] == TIGHT_CLEARANCE_M
    assert options["strategy"] == report["strategy"] and options["attempts"] >= 2
    cert = verify_plan(plan, workers=2)
    assert cert.certified, cert.reason


def test_the_re_planning_is_deterministic(lab, replanned):
    again = make_plan(lab, clearance_m=TIGHT_CLEARANCE_M)[0]
    assert again.path == replanned[0].path and again.steps == replanned[0].steps


def test_the_final_error_names_the_obstacle_and_the_place(lab):
    chair = next(o for o in lab.obstacles if o.name == "chair-2")
    x = max(v[0] for v in chair.vertices) + 0.6  # just right of the chair
    y = sum(v[1] for v in chair.vertices) / len(chair.vertices)
    blocked = StepBlocked("CLEAR fails", 0.4, (x, y, 0.0))
    text = _why_not(lab, blocked, 12, {})
    assert "chair-2" in text and f"({x:.3f}, {y:.3f}, 0.000)" in text and "12 attempts" in text
    assert "path" in _why_not(lab, PlanningError("no path"), 3, {"discs": 0.0})
