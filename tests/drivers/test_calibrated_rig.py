"""A simulated lab's rig as calibration leaves it: each camera file states that simulated camera's
own calibration error on the LED plane, measured here independently (world points on the plane
seen by the true camera, put back on the plane by the file)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from calibration.camera_file import CameraCalibration
from calibration.plane_error import plane_rms_m
from calibration.projection import backproject_to_plane, footprint_on_plane, project_points
from calibration.rig import load_rig, save_rig
from drivers.sim.calibrated_rig import calibrated_rig
from drivers.sim.ir_camera import SimCameraFactory
from plans.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]
RIG = load_rig(ROOT / "plans" / "rigs" / "lab.yaml")
SCENE = load_scene(ROOT / "plans" / "scenes" / "lab.yaml")


class NoWorld:
    def ground_truth(self):
        return None


def moved(cal: CameraCalibration, d_m) -> CameraCalibration:
    """The same camera with its centre moved by `d_m` (m, world frame)."""
    tvec = np.asarray(cal.tvec, float).reshape(3) - cal.rotation @ np.asarray(d_m, float)
    return CameraCalibration(**{**cal.__dict__, "tvec": tvec})


def test_plane_rms_of_a_camera_moved_sideways_is_the_move_on_every_plane():
    cal = RIG.camera("cam-2").calibration
    assert plane_rms_m(cal, cal, 0.45) == 0.0
    for height in (0.0, 0.45, 1.0):
        assert plane_rms_m(cal, moved(cal, (0.003, -0.004, 0.0)), height) == pytest.approx(0.005)


def brute_force_rms_m(file: CameraCalibration, true: CameraCalibration, height_m: float) -> float:
    """rms distance between LED-plane points the true camera sees (uniform over its image, by
    rejection on a fine world grid weighted by the image area each point stands for) and where
    the file puts them."""
    xs, ys = footprint_on_plane(true, height_m).T
    gx, gy = np.meshgrid(np.linspace(xs.min(), xs.max(), 160), np.linspace(ys.min(), ys.max(), 160))
    world = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, height_m)])
    px = project_points(true, world)
    w, h = true.image_size
    inside = (px[:, 0] > 20) & (px[:, 0] < w - 20) & (px[:, 1] > 20) & (px[:, 1] < h - 20)
    world, px = world[inside], px[inside]
    # image area per world cell: the Jacobian of the projection, by finite differences
    step = np.array([1e-4, 0.0, 0.0]), np.array([0.0, 1e-4, 0.0])
    du = (project_points(true, world + step[0]) - px) / 1e-4
    dv = (project_points(true, world + step[1]) - px) / 1e-4
    area = np.abs(du[:, 0] * dv[:, 1] - du[:, 1] * dv[:, 0])
    err2 = np.sum((backproject_to_plane(file, px, height_m) - world[:, :2]) ** 2, axis=1)
    return float(np.sqrt(np.sum(area * err2) / np.sum(area)))


@pytest.mark.parametrize("seed", [0, 3])
def test_a_calibrated_rig_states_each_simulated_cameras_own_error_on_the_led_plane(seed, tmp_path):
    truth = SimCameraFactory(NoWorld(), RIG, SCENE, seed=seed)
    rig = calibrated_rig(RIG, seed)
    stated = {c.id: c.calibration.floor["rms_m"] for c in rig.cameras}
    measured = {
        c.id: brute_force_rms_m(c.calibration, truth.true_calibration(c.id), RIG.led_height_m)
        for c in RIG.cameras
    }
    for cid, value in stated.items():  # never less; a little more (its grid holds the edges)
        assert measured[cid] <= value <= 1.2 * measured[cid], (cid, stated, measured)
    assert len(set(stated.values())) == 3  # each camera its own, not the shipped shared figure
    # the poses stay the files': only the stated error changes; and it survives the files
    back = load_rig(save_rig(rig, tmp_path / "rig" / "lab.yaml"))
    for a, b in zip(RIG.cameras, back.cameras):
        assert np.array_equal(a.calibration.tvec, b.calibration.tvec)
        assert b.calibration.floor["rms_m"] == stated[a.id]
    assert [p.robot_id for p in back.patterns] == [p.robot_id for p in RIG.patterns]
