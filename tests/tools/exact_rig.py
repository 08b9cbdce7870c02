"""The shipped lab rig as the blob and glint tests render it: the simulated cameras are exactly
their files and the files say so (floor rms_m 0), and only the LEDs are lit (the rig's floor
beacons are lit spots of their own)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from calibration.rig import Rig, load_rig

ROOT = Path(__file__).resolve().parents[2]


def exact_led_rig(path: Path = ROOT / "plans" / "rigs" / "lab.yaml") -> Rig:
    rig = load_rig(path)
    return dataclasses.replace(
        rig,
        beacons=(),
        cameras=tuple(
            dataclasses.replace(
                c, calibration=dataclasses.replace(c.calibration, floor={"rms_m": 0.0})
            )
            for c in rig.cameras
        ),
    )
