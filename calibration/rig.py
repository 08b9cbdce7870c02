"""The rig file (`micad-rig/1`): the overhead cameras and the robots' LED patterns.

```yaml
format: micad-rig/1
scene: lab                    # optional: the only scene this rig serves (default: any)
led_height_m: 0.45            # LED plane above the floor (a robot may override: height_m)
led_height_tolerance_m: 0.002 # optional: how far the LEDs may really be from it (robot override)
lean_tolerance_rad: 0.002     # optional: how far a robot may lean from upright (robot override)
beacons: beacons.yaml         # optional: always-lit floor markers (micad-markers/1, relative)
robots:
  - {id: scout-1, leds: [[x, y], ...]}   # LED centres in the robot frame (m), x forward
cameras:
  - id: cam-1
    calibration: cam-1.yaml   # micad-camera/1, relative to the rig file
    source: sim               # or /dev/video0, a device index, a URL, a video file or a frames folder
    mount: [x, y, height, yaw]   # optional rough mounting (m, rad) to identify floor markers
    settings: {fps: 15, exposure_us: 2000}   # optional
```

Every number is range-checked against `RIG_BOUNDS` (the unit in the message).

`mount`: the camera looks roughly straight down from (x, y, height); yaw is the direction of the
image's +x (column) axis on the floor, counter-clockwise from world +x. LED patterns must pass
`check_patterns` (see calibration/led_patterns.py). The two tolerances enter every fix's
bound through the camera's viewing angle (runtime/localization/lab_tolerance.py); their
defaults are what a Scout's LED mount can do (calibration/led_patterns.py). Beacons are
checked in every frame set: a camera that no longer sees them where its calibration says has
moved (runtime/localization/beacons.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from calibration.camera_file import CalibrationError, CameraCalibration, load_camera, save_camera
from calibration.led_patterns import (
    DEFAULT_LEAN_TOLERANCE_RAD,
    DEFAULT_LED_HEIGHT_TOLERANCE_M,
    LedPattern,
    PatternError,
    check_patterns,
)
from calibration.markers import Marker, load_markers, markers_to_yaml
from plans.fields import Bounds, FieldReader, key_path, load_yaml, write_atomic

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
#: The physical range of every number of a rig file; `settings.*` of the camera settings that
#: are numbers (drivers/camera/video_source.py's SETTINGS and latency_s).
RIG_BOUNDS: dict[str, Bounds] = {
    "led_height_m": Bounds(0.01, 3.0, "m", "the LED plane above the floor"),
    "led_xy_m": Bounds(-1.0, 1.0, "m", "an LED on the robot, from its centre"),
    "mount_xy_m": Bounds(-100.0, 100.0, "m", "within 100 m of the world origin"),
    "mount_height_m": Bounds(0.1, 20.0, "m", "a camera above the floor"),
    "mount_yaw_rad": Bounds(-2 * math.pi, 2 * math.pi, "rad"),
    "settings.fps": Bounds(0.1, 1000.0, "1/s", "a frame rate"),
    "settings.exposure_us": Bounds(1.0, 1e6, "us"),
    "settings.width": Bounds(16, 20_000, "px"),
    "settings.height": Bounds(16, 20_000, "px"),
    "settings.gain": Bounds(-1e4, 1e4, "", "the backend's unit"),
    "settings.brightness": Bounds(-1e4, 1e4, "", "the backend's unit"),
    "settings.contrast": Bounds(-1e4, 1e4, "", "the backend's unit"),
    "settings.buffer_size": Bounds(1, 100, "frames"),
    "settings.latency_s": Bounds(0.0, 10.0, "s", "from exposure to arrival"),
}
_MOUNT_BOUNDS = ("mount_xy_m", "mount_xy_m", "mount_height_m", "mount_yaw_rad")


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
    #: always-lit floor markers at surveyed positions (`beacons:`), and their file
    beacons: tuple[Marker, ...] = ()
    beacons_path: Path | None = None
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
        load_yaml(path, RigError, "rig"), str(path), path.parent, require_pose=require_pose
    )


def rig_from_dict(data: Any, source: str, base_dir: Path, *, require_pose: bool = True) -> Rig:
    r = FieldReader(source, RigError)
    if data is None:
        r.fail("", f"empty; expected a {RIG_FORMAT} mapping")
    r.expect_format(data, RIG_FORMAT)
    d = r.mapping(
        data, "", required=["format", "led_height_m", "robots", "cameras"], optional=_OPTIONAL
    )
    if d["format"] != RIG_FORMAT:
        r.fail("format", f"expected {RIG_FORMAT!r}, got {d['format']!r}")
    led_height = r.number(
        d["led_height_m"], "led_height_m", positive=True, bounds=RIG_BOUNDS["led_height_m"]
    )
    rig_tol = _tolerances(r, d, "", (DEFAULT_LED_HEIGHT_TOLERANCE_M, DEFAULT_LEAN_TOLERANCE_RAD))

    patterns = []
    for i, item in enumerate(r.sequence(d["robots"], "robots", min_length=1)):
        p = key_path("robots", i)
        m = r.mapping(item, p, required=["id", "leds"], optional=["height_m", *_TOLERANCES])
        rid = r.identifier(m["id"], key_path(p, "id"))
        if rid in [q.robot_id for q in patterns]:
            r.fail(key_path(p, "id"), f"robot id {rid!r} is used twice; expected unique ids")
        lp = key_path(p, "leds")
        leds = r.sequence(m["leds"], lp, min_length=3)
        xy = np.array(
            [r.vector(v, key_path(lp, k), 2, RIG_BOUNDS["led_xy_m"]) for k, v in enumerate(leds)],
            dtype=float,
        )
        height = led_height
        if m.get("height_m") is not None:
            height = r.number(
                m["height_m"],
                key_path(p, "height_m"),
                positive=True,
                bounds=RIG_BOUNDS["led_height_m"],
            )
        patterns.append(LedPattern(rid, xy, height, *_tolerances(r, m, p, rig_tol)))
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
            found = "is not a regular file" if cal_path.exists() else "not found"
            r.fail(
                key_path(p, "calibration"),
                f"calibration file {cal_rel} {found} (looked at {cal_path}); expected a "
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
        mount = _read_mount(r, m.get("mount"), key_path(p, "mount"))
        settings = _read_settings(r, m.get("settings"), key_path(p, "settings"))
        cameras.append(RigCamera(cid, cal, cal_path, src, mount, settings))
    beacons, beacons_path = _beacons(r, d.get("beacons"), base_dir)
    scene = None if d.get("scene") is None else r.string(d["scene"], "scene")
    return Rig(led_height, tuple(patterns), tuple(cameras), source, beacons, beacons_path, scene)


_TOLERANCES = ("led_height_tolerance_m", "lean_tolerance_rad")
_OPTIONAL = ("beacons", "scene", *_TOLERANCES)


def _tolerances(
    r: FieldReader, m: dict, path: str, default: tuple[float, float]
) -> tuple[float, float]:
    """(LED height tolerance m, lean tolerance rad) of a rig or robot mapping `m`."""
    out = []
    for key, value in zip(_TOLERANCES, default):
        if m.get(key) is not None:
            value = r.number(m[key], key_path(path, key), non_negative=True)
        out.append(value)
    return out[0], out[1]


def _beacons(r: FieldReader, value, base_dir: Path) -> tuple[tuple[Marker, ...], Path | None]:
    """The rig's floor beacons (`beacons: FILE`, micad-markers/1 relative to the rig)."""
    if value is None:
        return (), None
    rel = r.string(value, "beacons")
    path = base_dir / rel if not Path(rel).is_absolute() else Path(rel)
    if not path.is_file():
        r.fail(
            "beacons",
            f"beacons file {rel} not found (looked at {path}); expected a micad-markers/1 file",
        )
    return load_markers(path), path


def _read_mount(r: FieldReader, value: Any, path: str) -> tuple[float, ...] | None:
    if value is None:
        return None
    mount = r.vector(value, path, 4)
    if mount[2] <= 0:
        r.fail(key_path(path, 2), f"expected a mounting height > 0 m, got {mount[2]}")
    for i, (v, name) in enumerate(zip(mount, _MOUNT_BOUNDS)):
        r.number(v, key_path(path, i), bounds=RIG_BOUNDS[name])
    return mount


def _read_settings(r: FieldReader, value: Any, path: str) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        r.fail(path, f"expected a mapping of settings, got {type(value).__name__}")
    settings = dict(value)
    for key, v in settings.items():
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            r.fail(
                key_path(path, str(key)), f"expected a number or a string, got {type(v).__name__}"
            )
        bounds = RIG_BOUNDS.get(f"settings.{key}")
        if bounds is not None and not isinstance(v, str):
            r.number(v, key_path(path, str(key)), bounds=bounds)
    fps = settings.get("fps")
    if fps is not None and not (isinstance(fps, (int, float)) and fps > 0):
        # the frame period judges frames' stamps (drivers/camera/grabber.py)
        r.fail(key_path(path, "fps"), f"expected a frame rate > 0 (1/s), got {fps!r}")
    return settings


def rig_to_yaml(rig: Rig, calibration_files: dict[str, str] | None = None) -> str:
    """The rig as a `micad-rig/1` file; `calibration_files` (camera id -> path relative to the
    new file, and "beacons" -> the beacons file) replaces the cameras' calibration entries
    (default: the files they came from). Each robot's tolerances are written out."""
    names = calibration_files or {}
    lines = [f"format: {RIG_FORMAT}"]
    if rig.scene is not None:
        lines.append(f"scene: {rig.scene}")
    lines.append(f"led_height_m: {float(rig.led_height_m)!r}")
    if rig.beacons_path is not None:
        lines.append(f"beacons: {names.get('beacons', str(rig.beacons_path))}")
    lines.append("robots:")
    for p in rig.patterns:
        leds = ", ".join(f"[{float(x)!r}, {float(y)!r}]" for x, y in np.asarray(p.leds_m))
        height = "" if p.height_m == rig.led_height_m else f", height_m: {float(p.height_m)!r}"
        height += f", led_height_tolerance_m: {float(p.height_tolerance_m)!r}"
        height += f", lean_tolerance_rad: {float(p.lean_tolerance_rad)!r}"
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
    if rig.beacons_path is not None:
        names["beacons"] = f"{path.stem}-beacons.yaml"
        write_atomic(path.parent / names["beacons"], markers_to_yaml(rig.beacons))
    write_atomic(path, header + rig_to_yaml(rig, names))
    return path
