"""Camera integrity through the real localizer on rendered frame sets: a camera bumped after its
calibration is found moved (from its floor beacons in the first frame set, or from the cameras it
overlaps) and gives no fix; where it is not clear which camera moved, the robot gets none and
beacons are named; LEDs higher than stated, robots that lean and frames spread in time stay
within their bounds when the rig's tolerances say so; mirror ghosts of a hidden robot give no
fix; clean frame sets raise no false alarm; a closed-loop run with a camera bumped mid-run goes
on from the others or pauses safely. The frames come from drivers/sim/lab_faults.py (the lab
rig's seeded calibration error, strays and noise); the localizer's rig is the lab rig as
calibrating those cameras leaves it (drivers/sim/calibrated_rig.py). benchmarks/integrity.py
prints the same rows over more frame sets (1000 clean ones)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from calibration.rig import RigError, load_rig
from drivers.sim.calibrated_rig import calibrated_rig
from drivers.sim.camera_bump import CameraBump, parse_bump
from drivers.sim.lab_faults import FaultyLab, LabFault
from plans.scene import load_scene
from runtime.localization.camera_health import CameraHealth
from runtime.localization.check_coverage import unchecked_floor
from runtime.localization.led_localizer import localize_frame_set, no_fix_reason
from runtime.localization.per_object import PerObject

ROOT = Path(__file__).resolve().parents[2]
LAB = load_rig(ROOT / "plans" / "rigs" / "lab.yaml")
SCENE = load_scene(ROOT / "plans" / "scenes" / "lab.yaml")
RIG = calibrated_rig(LAB, 0)  # what the localizer is told
BARE = dataclasses.replace(RIG, beacons=(), beacons_path=None)
IDS = [p.robot_id for p in LAB.patterns]
#: robots in cam-1/cam-2's overlap, cam-2/cam-3's, and under cam-3 alone (lab rig)
OVERLAP_POSES = [
    {"scout-1": (4.3, 3.0, 0.4), "scout-2": (8.4, 4.4, -1.2), "scout-3": (11.0, 6.6, 2.5)},
    {"scout-1": (4.6, 4.4, 2.0), "scout-2": (8.2, 3.4, 0.7), "scout-3": (12.0, 5.0, -0.5)},
    {"scout-1": (4.9, 3.6, -2.2), "scout-2": (8.0, 4.8, 1.9), "scout-3": (10.6, 4.6, 1.0)},
]
FLOOR_POSES = [
    {"scout-1": (2.2, 1.8, 0.4), "scout-2": (6.5, 4.2, -1.2), "scout-3": (10.2, 5.8, 2.5)},
    {"scout-1": (1.5, 3.2, 2.0), "scout-2": (7.2, 1.9, 0.7), "scout-3": (12.5, 3.0, -0.5)},
    {"scout-1": (3.0, 6.0, -2.2), "scout-2": (5.4, 5.2, 1.9), "scout-3": (10.0, 2.6, 1.0)},
]


def roll(deg: float, tilt: float = 0.0) -> LabFault:
    return LabFault(bump=CameraBump("cam-2", math.radians(deg), math.radians(tilt)))


#: cam-2 knocked out of place after its calibration: rolled 0.3, 1 and 3 deg, tilted 0.5 deg.
BUMPS = pytest.mark.parametrize(
    "fault",
    [roll(0.3), roll(1.0), roll(3.0), roll(0.0, 0.5)],
    ids=["roll0.3", "roll1", "roll3", "tilt0.5"],
)


def localize_run(rig, fault: LabFault, poses_list, sets: int, seed: int = 0, **kw):
    """`sets` frame sets of `fault` through one localizer health: per set (result, truth),
    cycling through `poses_list`."""
    lab = FaultyLab(LAB, SCENE, seed, fault)
    rng = np.random.default_rng([seed, 5])
    health = CameraHealth()
    out = []
    for k in range(sets):
        frames, truth = lab.render(poses_list[k % len(poses_list)], rng, t_s=10.0 + k)
        out.append((localize_frame_set(rig, frames, health=health, **kw), truth, frames))
    return out


def errors(run) -> list[tuple[float, float]]:
    """(error, bound) of every fix of the run, against the truth when its first frame was taken."""
    out = []
    for result, truth, frames in run:
        for rid, f in result.fixes.items():
            cam = next(c for c in f.cameras_used if frames[c].t_s == f.time_s)
            x, y, _ = truth[rid][cam]
            out.append((math.hypot(f.x_m - x, f.y_m - y), f.bound_m))
    return out


def assert_every_fix_within_its_bound(run, least: int = 1) -> None:
    pairs = errors(run)
    assert len(pairs) >= least
    assert all(e <= b for e, b in pairs), [(round(e * 1e3, 2), round(b * 1e3, 2)) for e, b in pairs]


# -- 1. beacons --------------------------------------------------------------------------------
@BUMPS
def test_a_bumped_camera_is_found_moved_by_its_beacons_in_the_first_frame_set(fault):
    run = localize_run(RIG, fault, FLOOR_POSES, 3)
    first = run[0][0]
    assert list(first.newly_moved) == ["cam-2"]
    why = first.newly_moved["cam-2"]
    assert "cam-2" in why and "moved" in why and "beacons" in why and "stated" in why
    assert first.beacons["cam-2"].moved and not first.beacons["cam-1"].moved
    assert all(not r.newly_moved for r, _, _ in run[1:])  # said once
    assert all("cam-2" not in f.cameras_used for r, _, _ in run for f in r.fixes.values())
    assert_every_fix_within_its_bound(run, least=3)


def test_beacon_spots_are_never_taken_for_robot_leds():
    ((result, _, _),) = localize_run(RIG, LabFault(), FLOOR_POSES, 1)
    assert result.fixes and not result.moved
    for cid, view in result.views.items():
        beacons = set(result.beacons[cid].blob_indices)
        assert len(beacons) >= 5  # the beacons were seen ...
        assert beacons.isdisjoint(m.blob_index for m in view.matched)  # ... and never an LED


# -- 2. overlaps -------------------------------------------------------------------------------
@BUMPS
def test_without_beacons_the_middle_camera_disagreeing_on_both_sides_is_moved(fault):
    run = localize_run(BARE, fault, OVERLAP_POSES, 4)
    moved_at = next(k for k, (r, _, _) in enumerate(run) if r.newly_moved)
    assert list(run[moved_at][0].newly_moved) == ["cam-2"]
    assert "disagrees with every camera it overlaps" in run[moved_at][0].newly_moved["cam-2"]
    # never a fix from cam-2 once named, and the overlaps still get fixes from the others
    after = [r for r, _, _ in run[moved_at:]]
    assert all("cam-2" not in f.cameras_used for r in after for f in r.fixes.values())
    assert sum(len(r.fixes) for r in after) >= 2 * len(after)
    assert_every_fix_within_its_bound(run, least=6)


def test_two_cameras_that_disagree_without_beacons_give_that_robot_no_fix_and_name_beacons():
    open_rig = load_rig(ROOT / "plans" / "rigs" / "open.yaml")
    bare = dataclasses.replace(calibrated_rig(open_rig, 0), beacons=(), beacons_path=None)
    lab = FaultyLab(open_rig, None, 0, roll(1.0))
    poses = {"scout-1": (3.0, 2.0, 0.3)}  # in the overlap of the two cameras
    health = CameraHealth()
    result = localize_frame_set(bare, lab.render(poses, np.random.default_rng(1))[0], health=health)
    assert result.fixes == {} and not result.moved  # neither picked
    (why,) = [r for r in result.refused if r.startswith("scout-1")]
    assert "cam-1 and cam-2" in why and "beacons would decide" in why
    assert "beacons would decide" in no_fix_reason(result, "scout-1")
    # with beacons the same frames name cam-2 and the robot gets its fix from cam-1
    beacons = localize_frame_set(
        calibrated_rig(open_rig, 0), lab.render(poses, np.random.default_rng(1))[0]
    )
    assert list(beacons.moved) == ["cam-2"] and beacons.fixes["scout-1"].cameras_used == ("cam-1",)


# -- 3. the physical lab -----------------------------------------------------------------------
def with_tolerances(rig, height_m=None, lean_rad=None):
    return dataclasses.replace(
        rig,
        patterns=tuple(
            dataclasses.replace(
                p,
                height_tolerance_m=p.height_tolerance_m if height_m is None else height_m,
                lean_tolerance_rad=p.lean_tolerance_rad if lean_rad is None else lean_rad,
            )
            for p in rig.patterns
        ),
    )


@pytest.mark.parametrize(
    "fault, rig",
    [
        (LabFault(led_height_offset_m=0.005), with_tolerances(RIG, height_m=0.005)),
        (LabFault(lean_rad=math.radians(0.5)), with_tolerances(RIG, lean_rad=math.radians(0.5))),
    ],
    ids=["leds-5mm-higher", "lean-0.5deg"],
)
def test_leds_higher_and_robots_leaning_within_the_rigs_tolerance_stay_within_their_bounds(
    fault, rig
):
    run = localize_run(rig, fault, FLOOR_POSES + OVERLAP_POSES, 6)
    assert_every_fix_within_its_bound(run, least=12)
    assert all(not r.moved for r, _, _ in run)  # the cameras agree within the tolerances
    # the same frames without the tolerances: bounds too small (the 58 % / 100 % over)
    none = with_tolerances(rig, 0.0, 0.0)
    frames_of = [(frames, truth) for _, truth, frames in run]
    tight = [(localize_frame_set(none, frames), truth, frames) for frames, truth in frames_of]
    assert sum(e > b for e, b in errors(tight)) > 0.3 * len(errors(tight))


def test_frames_spread_in_time_get_the_motion_they_allow_in_their_bound():
    fault = LabFault(frame_spacing_s=0.03, speed_m_s=0.3)
    run = localize_run(RIG, fault, OVERLAP_POSES, 6)
    fused = [f for r, _, _ in run for f in r.fixes.values() if len(f.cameras_used) > 1]
    assert len(fused) >= 6 and all(f.bound_m > 0.009 for f in fused)  # 30 ms x 0.3 m/s
    assert_every_fix_within_its_bound(run, least=12)
    assert all(not r.moved for r, _, _ in run)


def test_scout_defaults_for_led_height_and_lean_apply_when_the_rig_says_nothing(tmp_path):
    text = (ROOT / "plans" / "rigs" / "open.yaml").read_text()
    text = "\n".join(
        line for line in text.splitlines() if "tolerance" not in line and "beacons" not in line
    )
    text = text.replace("calibration: open/", f"calibration: {ROOT}/plans/rigs/open/")
    text = text.replace("  - {id: scout-3,", "  - {id: scout-3, led_height_tolerance_m: 0.004,")
    (tmp_path / "rig.yaml").write_text(text)
    rig = load_rig(tmp_path / "rig.yaml")
    assert rig.beacons == ()
    assert rig.pattern("scout-1").height_tolerance_m == 0.002
    assert rig.pattern("scout-1").lean_tolerance_rad == 0.002
    assert rig.pattern("scout-3").height_tolerance_m == 0.004
    bad = text.replace("led_height_m: 0.45", "led_height_m: 0.45\nlean_tolerance_rad: -1")
    (tmp_path / "bad.yaml").write_text(bad)
    with pytest.raises(RigError, match=r"bad.yaml: lean_tolerance_rad: expected a number >= 0"):
        load_rig(tmp_path / "bad.yaml")
    missing = text.replace("led_height_m: 0.45", "led_height_m: 0.45\nbeacons: nowhere.yaml")
    (tmp_path / "missing.yaml").write_text(missing)
    with pytest.raises(
        RigError, match=r"missing.yaml: beacons: beacons file nowhere.yaml not found"
    ):
        load_rig(tmp_path / "missing.yaml")


# -- 4. ghosts ---------------------------------------------------------------------------------
def test_mirror_ghosts_of_hidden_robots_give_no_fix(monkeypatch):
    run = localize_run(RIG, LabFault(mirror_ghosts=True), FLOOR_POSES + OVERLAP_POSES, 30)
    assert all(r.fixes == {} for r, _, _ in run)
    # without the mirror rule the same ghosts give false fixes from three LEDs
    import runtime.localization.led_localizer as localizer

    monkeypatch.setattr(localizer, "mirror_triples", lambda patterns: {})
    monkeypatch.setattr(localizer, "_PLANES", PerObject(16))  # the rig's tables made anew
    ghosts = localize_run(RIG, LabFault(mirror_ghosts=True), FLOOR_POSES + OVERLAP_POSES, 30)
    assert sum(len(r.fixes) for r, _, _ in ghosts) >= 5
    # the ghosts were there: bright points where the robots' mirror images lie
    assert sum(len(v.blobs) for r, _, _ in run for v in r.views.values()) > 30 * 3 * 8
    mirror = [r for r, _, _ in run for r in r.refused if "mirrored robot" in r]
    assert mirror, "no 3-LED fix was refused as a possible mirror image"


# -- 5. no false alarm -------------------------------------------------------------------------
def test_no_false_moved_alarm_over_clean_frame_sets_of_five_seeds():
    """150 clean frame sets (30 per seed: the calibration error differs per seed); the
    benchmark runs 1000."""
    rng = np.random.default_rng(3)
    n = 0
    for seed in range(5):
        poses = []
        for _ in range(6):
            shift = rng.uniform(-0.3, 0.3, 2)
            pick = (FLOOR_POSES + OVERLAP_POSES)[int(rng.integers(6))]
            poses.append({r: (x + shift[0], y + shift[1], th) for r, (x, y, th) in pick.items()})
        run = localize_run(calibrated_rig(LAB, seed), LabFault(), poses, 30, seed)
        assert all(not r.moved and not r.disputed for r, _, _ in run), seed
        assert_every_fix_within_its_bound(run, least=60)
        n += len(run)
    assert n == 150


def test_the_floor_no_beacon_and_no_overlap_checks_is_said():
    assert unchecked_floor(LAB).area_m2 == 0  # the shipped rig: beacons under every camera
    left = unchecked_floor(BARE)
    assert left.area_m2 > 10 and set(left.by_camera) == {"cam-1", "cam-2", "cam-3"}
    assert "beacons there would check it" in left.describe()


# -- 7. a run with a camera bumped mid-run ---------------------------------------------------
def test_bump_camera_options_are_checked():
    assert parse_bump("cam-2:0.3,-0.5@12") == CameraBump(
        "cam-2", math.radians(0.3), math.radians(-0.5), 12.0
    )
    for bad in ("cam-2:0.3@1", "cam-2:0.3,0.5", "cam-2:x,0@1", "cam-2:1,0@-1"):
        with pytest.raises(ValueError, match="--bump-camera"):
            parse_bump(bad)


def test_a_closed_loop_run_with_a_camera_bumped_mid_run_goes_on_from_the_others(tmp_path):
    from test_closed_loop import (
        assert_accepted_fixes_within_their_bounds,
        assert_every_executed_step_was_certified,
        assert_went_on_or_paused_safely,
        closed_loop_run,
    )

    run = closed_loop_run(tmp_path, bumps=(CameraBump("cam-2", math.radians(1.0), 0.0, 20.0),))
    sets = run.frame_sets()
    moved_at = next(i for i, fs in enumerate(sets) if fs["moved"] == ["cam-2"])
    assert 0 < moved_at < len(sets) - 3  # mid-run
    assert any("cam-2" in f["cameras"] for fs in sets[:moved_at] for f in fs["fixes"].values())
    assert not any("cam-2" in f["cameras"] for fs in sets[moved_at:] for f in fs["fixes"].values())
    said = [r.getMessage() for r in run.warnings if "moved" in r.getMessage()]
    assert len(said) == 1 and said[0].startswith("cam-2 moved since its calibration")
    status = [r for r in run.rows if r.entity == "cameras/cam-2/status"]
    assert len(status) == 1 and "moved" in status[0].values["TextLog:text"]
    assert_went_on_or_paused_safely(run)
    if run.out.summary["state"] == "paused":
        assert "cam-2 moved" in run.out.summary["reason"]
    assert assert_every_executed_step_was_certified(run) > 0
    assert_accepted_fixes_within_their_bounds(run)
    for f in run.localizer_fixes():  # every fix the localizer made, before and after the bump
        err = math.dist((f["x_m"], f["y_m"]), f["truth"][:2])
        assert err <= f["bound_m"] + 1e-5, (f["robot"], err, f["bound_m"])


@pytest.mark.parametrize(
    "args, says",
    [
        (["run", "plans/examples/open.yaml", "--bump-camera", "cam-9:1,0@2"], "no such camera"),
        (
            ["run", "plans/examples/open.yaml", "--open-loop", "--bump-camera", "cam-2:1,0@2"],
            "no rig",
        ),
        (["sim", "plans/scenes/open.yaml", "--bump-camera", "cam-2:1,0@2"], "needs --cameras"),
        (["run", "plans/examples/open.yaml", "--bump-camera", "cam-2:1@2"], "ROLL_DEG,TILT_DEG"),
    ],
    ids=["unknown-camera", "open-loop", "sim-without-cameras", "malformed"],
)
def test_a_bump_that_cannot_apply_is_one_line_exit_2_before_anything_starts(
    args, says, capsys, tmp_path, monkeypatch
):
    from runtime import cli

    monkeypatch.chdir(ROOT)
    try:
        status = cli.main([*args, "--runs-dir", str(tmp_path)] if args[0] == "run" else args)
    except SystemExit as exc:  # argparse's own usage error
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())  # no run folder


def test_the_worst_tolerance_a_rig_adds_is_what_its_image_corners_allow():
    from runtime.localization.lab_tolerance import worst_tolerance_m

    assert worst_tolerance_m(LAB) == 0.0  # the simulated rig declares exact LEDs
    scout = with_tolerances(LAB, 0.002, 0.002)  # the Scout defaults
    # 2 mm x tan(58.8 deg) in the corners + 0.45 m x 0.002 + 0.16 m x 0.002 x tan
    assert 0.0045 < worst_tolerance_m(scout) < 0.0049


def test_a_simulated_camera_is_bumped_from_its_bump_time_on():
    from types import SimpleNamespace

    from drivers.sim.ir_camera import SimCameraFactory

    truth = SimpleNamespace(sim_time_s=1.0, robot_poses=[(2.2, 1.8, 0.4)], object_pose=None)
    fleet = SimpleNamespace(ground_truth=lambda: truth, scene=SCENE)
    bump = CameraBump("cam-2", math.radians(1.0), 0.0, 5.0)
    factory = SimCameraFactory(fleet, LAB, seed=0, robot_ids=["scout-1"], bumps=(bump,))
    before = factory.true_calibration("cam-2")
    assert factory.model_at("cam-2", truth).cal is before  # not yet
    truth.sim_time_s = 5.0
    after = factory.model_at("cam-2", truth).cal
    assert factory.true_calibration("cam-2") is after and after is not before
    # turned about its optical centre by the roll, the other cameras as they were
    assert np.allclose(after.tvec @ after.rotation, before.tvec @ before.rotation)
    turn = after.rotation @ before.rotation.T
    assert math.degrees(math.acos((np.trace(turn) - 1) / 2)) == pytest.approx(1.0)
    assert factory.model_at("cam-1", truth).cal is factory.true_calibration("cam-1")
