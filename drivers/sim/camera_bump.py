"""A simulated camera knocked out of place: turned about its optical centre after calibration.

`--bump-camera ID:ROLL_DEG,TILT_DEG@T_S` (on `micad run` and `micad sim`): from T_S seconds of
simulated time on, camera ID is rolled by ROLL_DEG about its optical axis and tilted by TILT_DEG
about its image x axis (a camera knocked by a ladder, a mount that slipped), while its
calibration file stays as it was. The localizer is not told: it must notice from the floor
beacons or from the cameras it overlaps (runtime/localization/camera_health.py).
"""

from __future__ import annotations

import dataclasses
import math
import re

import cv2
import numpy as np

from calibration.camera_file import CameraCalibration
from calibration.projection import camera_centre_m

_SPEC = re.compile(r"^([A-Za-z0-9][A-Za-z0-9_-]*):([-+0-9.eE]+),([-+0-9.eE]+)@([-+0-9.eE]+)$")


@dataclasses.dataclass(frozen=True)
class CameraBump:
    """Camera `camera_id` turned by `roll_rad` (about its optical axis) and `tilt_rad` (about
    its image x axis) from `at_s` seconds of simulated time on."""

    camera_id: str
    roll_rad: float
    tilt_rad: float
    at_s: float = 0.0


def parse_bump(text: str) -> CameraBump:
    """`ID:ROLL_DEG,TILT_DEG@T_S` -> CameraBump; ValueError (one line, what was expected)."""
    m = _SPEC.match(text.strip())
    values = None
    if m is not None:
        try:
            values = [float(v) for v in m.groups()[1:]]
        except ValueError:
            values = None
    if m is None or values is None or not all(math.isfinite(v) for v in values):
        raise ValueError(
            f"--bump-camera {text!r}: expected ID:ROLL_DEG,TILT_DEG@T_S (e.g. cam-2:0.3,0@5)"
        )
    roll, tilt, at_s = values
    if at_s < 0:
        raise ValueError(f"--bump-camera {text!r}: expected a time T_S >= 0 s, got {at_s}")
    return CameraBump(m.group(1), math.radians(roll), math.radians(tilt), at_s)


def bumped_calibration(cal: CameraCalibration, roll_rad: float, tilt_rad: float):
    """The camera `cal` turned about its optical centre: by `roll_rad` about its optical axis,
    then by `tilt_rad` about its image x axis (camera frame), the intrinsics unchanged."""
    centre = camera_centre_m(cal)
    turn = (
        cv2.Rodrigues(np.array([tilt_rad, 0.0, 0.0]))[0]
        @ cv2.Rodrigues(np.array([0.0, 0.0, roll_rad]))[0]
    )
    rot = turn @ cal.rotation
    return dataclasses.replace(
        cal,
        rvec=cv2.Rodrigues(rot)[0].reshape(3),
        tvec=-rot @ centre,
        source=f"{cal.source} (bumped: roll {math.degrees(roll_rad):g} deg, "
        f"tilt {math.degrees(tilt_rad):g} deg)",
    )
