"""The rig file (`micad-rig/1`): the overhead cameras and the robots' LED patterns.

```yaml
format: micad-rig/1
scene: lab                    # optional: the only scene this rig serves (default: any)
led_height_m: 0.45            # LED plane above the floor (a robot may override: height_m)
robots:
  - {id: scout-1, leds: [[x, y], ...]}   # LED centres in the robot frame (m), x forward
cameras:
  - id: cam-1
    calibration: cam-1.yaml   # micad-camera/1, relative to the rig file
    source: sim               # or /dev/video0, a device index, a URL, a video file or a frames folder
    mount: [x, y, height, yaw]   # optional rough mounting (m, rad) to identify floor markers
    settings: {fps: 15, exposure_us: 2000}   # optional
```

`mount`: the camera looks roughly straight down from (x, y, height); yaw is the direction of the
image's +x (column) axis on the floor, counter-clockwise from world +x. LED patterns must pass
`check_patterns` (see calibration/led_patterns.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from calibration.camera_file import CalibrationError, CameraCalibration, load_camera, save_camera
from calibration.led_patterns import LedPattern, PatternError, check_patterns
from plans.fields import FieldReader, key_path, load_yaml, write_atomic

__all__ = [
    "RIG_FORMAT",
    "LedPattern",
    "PatternError",
    "Rig",
    "RigCamera",
    "RigError",
    "check_patterns",
    "load_rig",
    "save_rig",
]

RIG_FORMAT = "micad-rig/1"


class RigError(CalibrationError):
    """A rig file that cannot be used; the message names file, key path and expectation."""


@dataclass(frozen=True)
class RigCamera:
    id: str
    calibration: CameraCalibration
    calibration_path: Path
    source: str  # "sim", "/dev/video0", "0", URL, video file, or a frames folder
    mount: tuple[float, float, float, float] | None  # x_m, y_m, height_m, yaw_rad
    settings: dict  # e.g. {"fps": 15, "exposure_us": 2000}

    @property
    def frame_period_s(self) -> float | None:
        """The camera's frame period (s) from `settings.fps`; None when the rig does not say."""
        fps = self.settings.get("fps")
        return 1.0 / float(fps) if fps else None


@dataclass(frozen=True)
class Rig:
    led_height_m: float
    patterns: tuple[LedPattern, ...]
    cameras: tuple[RigCamera, ...]
    source: str = "<rig>"
    scene: str | None = None  # the scene these cameras look at (None: any)

    def pattern(self, robot_id: str) -> LedPattern:
        for p in self.patterns:
            if p.robot_id == robot_id:
                return p
        raise RigError(
            f"{self.source}: robots: no robot {robot_id!r} (the rig has {[p.robot_id for p in self.patterns]})"
        )

    def camera(self, camera_id: str) -> RigCamera:
        for c in self.cameras:
            if c.id == camera_id:
                return c
        raise RigError(
            f"{self.source}: cameras: no camera {camera_id!r} (the rig has {[c.id for c in self.cameras]})"
        )


def load_rig(path: str | Path, *, require_pose: bool = True) -> Rig:
    """Read and validate a rig file and its cameras' calibration files (relative to the rig
    file); raises RigError / CalibrationError, one line each."""
    path = Path(path)
    return rig_from_dict(
        load_yaml(path, RigError), str(path), path.parent, require_pose=require_pose
    )


def rig_from_dict(data: Any, source: str, base_dir: Path, *, require_pose: bool = True) -> Rig:
    r = FieldReader(source, RigError)
    if data is None:
        r.fail("", f"empty; expected a {RIG_FORMAT} mapping")
    r.expect_format(data, RIG_FORMAT)
    d = r.mapping(
        data, "", required=["format", "led_height_m", "robots", "cameras"], optional=["scene"]
    )
    if d["format"] != RIG_FORMAT:
        r.fail("format", f"expected {RIG_FORMAT!r}, got {d['format']!r}")
    led_height = r.number(d["led_height_m"], "led_height_m", positive=True)

    patterns = []
    for i, item in enumerate(r.sequence(d["robots"], "robots", min_length=1)):
        p = key_path("robots", i)
        m = r.mapping(item, p, required=["id", "leds"], optional=["height_m"])
        rid = r.identifier(m["id"], key_path(p, "id"))
        if rid in [q.robot_id for q in patterns]:
            r.fail(key_path(p, "id"), f"robot id {rid!r} is used twice; expected unique ids")
        lp = key_path(p, "leds")
        leds = r.sequence(m["leds"], lp, min_length=3)
        xy = np.array([r.vector(v, key_path(lp, k), 2) for k, v in enumerate(leds)], dtype=float)
        height = led_height
        if m.get("height_m") is not None:
            height = r.number(m["height_m"], key_path(p, "height_m"), positive=True)
        patterns.append(LedPattern(rid, xy, height))
    try:
        check_patterns(patterns, source=source)
    except PatternError as exc:
        raise RigError(str(exc)) from None

    cameras = []
    for i, item in enumerate(r.sequence(d["cameras"], "cameras", min_length=1)):
        p = key_path("cameras", i)
        m = r.mapping(
            item, p, required=["id", "calibration", "source"], optional=["mount", "settings"]
        )
        cid = r.identifier(m["id"], key_path(p, "id"))
        if cid in [c.id for c in cameras]:
            r.fail(key_path(p, "id"), f"camera id {cid!r} is used twice; expected unique ids")
        cal_rel = r.string(m["calibration"], key_path(p, "calibration"))
        cal_path = (base_dir / cal_rel) if not Path(cal_rel).is_absolute() else Path(cal_rel)
        if not cal_path.is_file():
            r.fail(
                key_path(p, "calibration"),
                f"calibration file {cal_rel} not found (looked at {cal_path}); expected a "
                f"micad-camera/1 file (run `micad calibrate intrinsics` and `floor`)",
            )
        cal = load_camera(cal_path, require_pose=require_pose)
        if cal.camera != cid:
            r.fail(
                key_path(p, "calibration"),
                f"{cal_rel} is the calibration of camera {cal.camera!r}, expected {cid!r}",
            )
        src = m["source"]
        if isinstance(src, int) and not isinstance(src, bool) and src >= 0:
            src = str(src)  # a device index
        src = r.string(src, key_path(p, "source"))
        mount = None
        if m.get("mount") is not None:
            mount = r.vector(m["mount"], key_path(p, "mount"), 4)
            if mount[2] <= 0:
                r.fail(
                    key_path(key_path(p, "mount"), 2),
                    f"expected a mounting height > 0 m, got {mount[2]}",
                )
        settings = {}
        if m.get("settings") is not None:
            sp = key_path(p, "settings")
            if not isinstance(m["settings"], dict):
                r.fail(sp, f"expected a mapping of settings, got {type(m['settings']).__name__}")
            settings = dict(m["settings"])
            for key, v in settings.items():
                if isinstance(v, bool) or not isinstance(v, (int, float, str)):
                    r.fail(
                        key_path(sp, str(key)),
                        f"expected a number or a string, got {type(v).__name__}",
                    )
            fps = settings.get("fps")
            if fps is not None and not (isinstance(fps, (int, float)) and fps > 0):
                # the frame period judges frames' stamps (drivers/camera/grabber.py)
                r.fail(key_path(sp, "fps"), f"expected a frame rate > 0 (1/s), got {fps!r}")
        cameras.append(RigCamera(cid, cal, cal_path, src, mount, settings))
    scene = None if d.get("scene") is None else r.string(d["scene"], "scene")
    return Rig(led_height, tuple(patterns), tuple(cameras), source, scene)


def rig_to_yaml(rig: Rig, calibration_files: dict[str, str] | None = None) -> str:
    """The rig as a `micad-rig/1` file; `calibration_files` (camera id -> path relative to the
    new file) replaces the cameras' calibration entries (default: the files they came from)."""
    names = calibration_files or {}
    lines = [f"format: {RIG_FORMAT}"]
    if rig.scene is not None:
        lines.append(f"scene: {rig.scene}")
    lines += [f"led_height_m: {float(rig.led_height_m)!r}", "robots:"]
    for p in rig.patterns:
        leds = ", ".join(f"[{float(x)!r}, {float(y)!r}]" for x, y in np.asarray(p.leds_m))
        height = "" if p.height_m == rig.led_height_m else f", height_m: {float(p.height_m)!r}"
        lines.append(f"  - {{id: {p.robot_id}, leds: [{leds}]{height}}}")
    lines.append("cameras:")
    for c in rig.cameras:
        lines += [
            f"  - id: {c.id}",
            f"    calibration: {names.get(c.id, str(c.calibration_path))}",
            f"    source: {c.source!r}",
        ]
        if c.mount is not None:
            lines.append(f"    mount: [{', '.join(repr(float(v)) for v in c.mount)}]")
        if c.settings:
            lines.append(
                "    settings: {" + ", ".join(f"{k}: {v!r}" for k, v in c.settings.items()) + "}"
            )
    return "\n".join(lines) + "\n"


def save_rig(rig: Rig, path: str | Path, header: str = "") -> Path:
    """Write `rig` to `path` with each camera's calibration as `<camera id>.yaml` beside it
    (every file atomically; `header`: comment lines put first). Returns `path`."""
    path = Path(path)  # write_atomic makes the folder (or says in one line why it cannot)
    names = {c.id: f"{c.id}.yaml" for c in rig.cameras}
    for c in rig.cameras:
        save_camera(c.calibration, path.parent / names[c.id])
    write_atomic(path, header + rig_to_yaml(rig, names))
    return path
