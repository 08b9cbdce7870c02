"""The margin against the steps it costs: a smaller margin never needs more steps along the same
path, a margin beyond the disc is reported rather than planned, the warning names the cost, and
`micad plan --fleet` takes the margin from the fleet's odometry model."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from plans.margins import margin_table, margin_warning, steps_for_margins
from plans.micad import scene_micads
from plans.modified import modified_object
from plans.path import plan_object_path
from plans.plan import load_plan, object_path
from plans.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "plans" / "scenes"


@pytest.fixture(scope="module")
def open_case():
    scene = load_scene(SCENES / "open.yaml")
    micads = scene_micads(scene)
    path = plan_object_path(scene, modified_object(scene, micads), seed=0)
    return scene, micads, path


def test_a_smaller_margin_never_needs_more_steps_along_the_same_path(open_case):
    scene, micads, path = open_case
    rows = steps_for_margins(scene, micads, path, (0.002, 0.01, 0.04))
    steps = [r.steps for r in rows]
    assert all(isinstance(n, int) for n in steps)
    assert steps[0] <= steps[1] < steps[2]


def test_a_margin_beyond_the_disc_is_reported_not_planned(open_case):
    scene, micads, path = open_case
    (row,) = steps_for_margins(scene, micads, path, (micads.radius_m * 1.01,))
    assert row.steps is None and "not below r" in row.note
    text = margin_table([row], path.length_m, 0.01)
    assert "not below r" in text


def test_warning_names_the_share_of_the_radius_and_the_steps_it_costs():
    text = margin_warning(0.01, 0.0124, 1759, 800)
    assert "81%" in text and "1759" in text and "800" in text
    assert margin_warning(0.006, 0.0124, 900, 900) == ""


def test_plan_cli_takes_the_margin_from_the_fleet_odometry(tmp_path):
    fleet = tmp_path / "fleet.yaml"
    fleet.write_text(
        "format: micad-fleet/1\n"
        "robots:\n"
        "  - {id: a, url: sim}\n  - {id: b, url: sim}\n  - {id: c, url: sim}\n"
        "odometry: {growth_per_m: 0.02, growth_per_rad: 0.002, growth_per_step_m: 0.001}\n"
    )
    out = tmp_path / "plan.yaml"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "runtime.cli",
            "plan",
            str(SCENES / "open.yaml"),
            "-o",
            str(out),
            "--fleet",
            str(fleet),
            "--margins",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    from runtime.config import load_fleet

    r = scene_micads(load_scene(SCENES / "open.yaml")).radius_m
    # no rig: one step of odometry growth, the longest in-disc drive (2 r) after a half turn
    model = load_fleet(fleet).robots[0].odometry
    assert model.growth_per_m == 0.02  # the fleet's model, not the built-in one
    expected = model.growth_m(2 * r, math.pi)
    assert load_plan(out).margin_m == pytest.approx(expected, rel=1e-9)
    assert "margin (mm)" in proc.stdout and "<- this plan" in proc.stdout
    assert "no rig" in proc.stderr


def test_plan_cli_adds_the_localizer_bound_of_the_rig(tmp_path):
    from calibration.rig import load_rig
    from runtime.config import default_fleet
    from runtime.localization.fix_bound import BoundParams
    from runtime.localization.led_localizer import DEFAULT_LOCALIZER

    rig_file = ROOT / "plans" / "rigs" / "open.yaml"
    out = tmp_path / "plan.yaml"
    proc = subprocess.run(
        [sys.executable, "-m", "runtime.cli", "plan", str(SCENES / "open.yaml"), "-o", str(out)]
        + ["--rig", str(rig_file), "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    rig = load_rig(rig_file, require_pose=False)
    rms = max(
        float((c.calibration.floor or {}).get("rms_m", DEFAULT_LOCALIZER.unknown_cal_rms_m))
        for c in rig.cameras
    )
    b = BoundParams()
    r = scene_micads(load_scene(SCENES / "open.yaml")).radius_m
    odometry = max(x.odometry.growth_m(2 * r, math.pi) for x in default_fleet().robots)
    expected = b.cal_factor * rms + b.floor_m + 0.001 + odometry
    assert load_plan(out).margin_m == pytest.approx(expected, rel=1e-9)
    assert "localizer" in proc.stderr


def test_a_known_step_count_is_the_count_a_fresh_run_gives():
    plan = load_plan(Path(__file__).resolve().parents[2] / "plans" / "examples" / "open.yaml")
    pushes = sum(1 for s in plan.steps if s.kind == "push")
    path = object_path(plan)
    fresh = steps_for_margins(plan.scene, plan.micads, path, [plan.margin_m])
    reused = steps_for_margins(
        plan.scene, plan.micads, path, [plan.margin_m], known={plan.margin_m: pushes}
    )
    assert fresh[0].steps == reused[0].steps == pushes


def test_the_rigs_led_height_and_lean_tolerances_widen_the_derived_margin():
    import dataclasses

    from calibration.rig import load_rig
    from runtime.commands.plan import execution_margin_m
    from runtime.config import default_fleet
    from runtime.localization.lab_tolerance import worst_tolerance_m

    exact = load_rig(ROOT / "plans" / "rigs" / "open.yaml")  # the simulator's LEDs: 0 tolerance
    loose = dataclasses.replace(
        exact,
        patterns=tuple(
            dataclasses.replace(p, height_tolerance_m=0.005, lean_tolerance_rad=0.0)
            for p in exact.patterns
        ),
    )
    r = scene_micads(load_scene(SCENES / "open.yaml")).radius_m
    fleet = default_fleet()
    widened = (
        execution_margin_m(fleet, loose, r).margin_m - execution_margin_m(fleet, exact, r).margin_m
    )
    assert widened == pytest.approx(worst_tolerance_m(loose), rel=1e-12)
    # 5 mm of LED height seen from above at the corners of a wide lens: well above 1 mm
    assert widened > 0.001
