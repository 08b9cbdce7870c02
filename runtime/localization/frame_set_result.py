"""What the localizer made of one frame set: the fixes, what each camera contributed (for the
recorder and the replay) and every check's verdict. Plain data; led_localizer.py makes it."""

from __future__ import annotations

from dataclasses import dataclass, field

from drivers.camera.frame import Frame
from runtime.localization.beacons import BeaconCheck
from runtime.localization.blobs import Blob
from runtime.localization.localizer import Fix
from runtime.localization.overlap_check import PairVerdict


@dataclass(frozen=True)
class MatchedLed:
    """Blob `blob_index` of a camera's view is LED `led_index` of `robot_id`."""

    blob_index: int
    robot_id: str
    led_index: int


@dataclass(frozen=True)
class CameraView:
    """What one camera contributed to a frame set (for the recorder)."""

    camera: str
    frame: Frame
    blobs: tuple[Blob, ...]
    matched: tuple[MatchedLed, ...] = ()


@dataclass(frozen=True)
class FrameSetResult:
    """The outcome of one frame set: `t_s` its time (the earliest frame, executive's clock),
    `fixes` per robot found, `views` per camera that delivered, `refused`: why a candidate
    robot got no fix, `missing`: camera -> why it has no frame in this set (filled by
    `LedLocalizer`)."""

    t_s: float
    fixes: dict[str, Fix]
    views: dict[str, CameraView]
    refused: tuple[str, ...] = ()
    missing: dict[str, str] = field(default_factory=dict)
    #: chi^2 / dof of the fits against the expected LED noise (1: noise as expected), and dof
    noise_scale: tuple[float, float] = (1.0, 0.0)
    #: each camera's beacon check (runtime/localization/beacons.py)
    beacons: dict[str, BeaconCheck] = field(default_factory=dict)
    #: what every two cameras that saw the same robot said (runtime/localization/overlap_check.py)
    verdicts: tuple[PairVerdict, ...] = ()
    #: the cameras moved so far and why, and those first found moved in this frame set
    moved: dict[str, str] = field(default_factory=dict)
    newly_moved: dict[str, str] = field(default_factory=dict)
    #: cameras in a disagreement that does not say which moved (no points from them), and why
    disputed: dict[str, str] = field(default_factory=dict)
