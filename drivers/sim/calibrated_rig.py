"""The rig of a simulated lab as calibrating its cameras would leave it.

A simulation seeded `seed` puts its cameras where the rig's files say, off by a seeded calibration
error (drivers/sim/ir_camera.py `true_camera`). In a lab the operator calibrates the cameras and
each camera file then states that camera's own error on the LED plane (`floor.rms_m`, which the
localizer's fix bound rests on: runtime/localization/fix_bound.py). A rig file shipped for every seed can only
state one figure for all of them (the shipped lab files: 1.1 mm, the 95th percentile over seeds,
where the cameras of seeds 0-4 lie between 0.36 and 1.19 mm), so its bounds are wide for most seeds
and a little narrow for a few. `calibrated_rig` states each simulated camera's own figure instead,
as a perfect check of the calibration at LED height would measure it (`calibration/plane_error.py`
over the image). The camera poses stay those of the files: calibration error is what no calibration
removes, and the simulator keeps it.
"""

from __future__ import annotations

import dataclasses

from calibration.plane_error import plane_rms_m
from calibration.rig import Rig
from drivers.sim.ir_camera import DEFAULT_CALIBRATION_ERROR, CalibrationErrorModel, true_camera


def camera_errors_m(
    rig: Rig, seed: int, error: CalibrationErrorModel | None = DEFAULT_CALIBRATION_ERROR
) -> dict[str, float]:
    """Each camera's calibration error on the LED plane (rms, m) in a simulation of `rig`
    seeded `seed` with calibration error model `error`."""
    return {
        cam.id: plane_rms_m(
            cam.calibration, true_camera(cam.calibration, error, seed, i)[0], rig.led_height_m
        )
        for i, cam in enumerate(rig.cameras)
    }


def calibrated_rig(
    rig: Rig, seed: int, error: CalibrationErrorModel | None = DEFAULT_CALIBRATION_ERROR
) -> Rig:
    """`rig` with each camera file's `floor.rms_m` replaced by that camera's own calibration
    error in a simulation seeded `seed` (the rest of the floor record kept)."""
    errors = camera_errors_m(rig, seed, error)
    cameras = tuple(
        dataclasses.replace(
            cam,
            calibration=dataclasses.replace(
                cam.calibration,
                floor={**(cam.calibration.floor or {}), "rms_m": round(errors[cam.id], 7)},
            ),
        )
        for cam in rig.cameras
    )
    return dataclasses.replace(rig, cameras=cameras)
