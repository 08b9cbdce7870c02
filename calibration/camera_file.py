"""Camera calibration files (`micad-camera/1`): one per camera, OpenCV conventions.

```yaml
format: micad-camera/1
camera: cam-1
image_size: [1280, 1024]              # width, height (px)
camera_matrix: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]   # px
dist_coeffs: [k1, k2, p1, p2, k3]     # OpenCV order
rvec: [rx, ry, rz]                    # world -> camera (X_cam = R(rvec) X_world + tvec), radians
tvec: [tx, ty, tz]                    # metres
intrinsics: {rms_px: 0.12, views: 20, board: "chessboard:9x6:0.06", date: "2025-01-01",
             predicted_error_px: 0.2, warnings: []}   # what the views leave uncertain
floor: {rms_px: 0.08, rms_m: 0.0004, markers: 9, outliers: 0, date: "2025-01-01"}
```

Every number is range-checked against `CAMERA_BOUNDS` (the unit in the message): a focal
length of 1e308 px or a k1 of 1e12 is a typing mistake, not a lens.

`rvec`/`tvec` come together or not at all: an intrinsics-only file is valid input to
`micad calibrate floor`, which adds the pose; the localizer needs the pose
(`load_camera(path, require_pose=True)`). The world is the scene frame: metres, z up, floor z = 0.
"""

from __future__ import annotations

import datetime
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from calibration.errors import CalibrationError
from calibration.image_header import MAX_IMAGE_PIXELS
from plans.fields import Bounds, FieldReader, key_path, load_yaml, write_atomic

__all__ = [
    "CAMERA_FORMAT",
    "CalibrationError",
    "CameraCalibration",
    "camera_from_dict",
    "camera_to_yaml",
    "load_camera",
    "save_camera",
]

CAMERA_FORMAT = "micad-camera/1"
_INTRINSICS_KEYS = ("rms_px", "views", "board", "date", "predicted_error_px", "warnings")
_FLOOR_KEYS = ("rms_px", "rms_m", "markers", "outliers", "date")
#: The physical range of every number of a camera file.
CAMERA_BOUNDS: dict[str, Bounds] = {
    "image_size": Bounds(16, 20_000, "px", "a side of the image"),
    "focal": Bounds(10.0, 100_000.0, "px", "fx, fy of a lens from fisheye to telephoto"),
    "skew": Bounds(-1000.0, 1000.0, "px"),
    "radial": Bounds(-100.0, 100.0, "", "k1, k2, k3 of a lens OpenCV's model fits"),
    "tangential": Bounds(-1.0, 1.0, "", "p1, p2"),
    "rvec": Bounds(-2 * math.pi, 2 * math.pi, "rad", "a rotation vector"),
    "tvec": Bounds(-100.0, 100.0, "m", "a camera within 100 m of the world origin"),
    "rms_px": Bounds(0.0, 100.0, "px"),
    "rms_m": Bounds(0.0, 1.0, "m"),
    "predicted_error_px": Bounds(0.0, 1e6, "px", "the lens model's predicted pixel error"),
    "count": Bounds(0, 1_000_000, "", "views, markers or outliers"),
}
_DIST_BOUNDS = ("radial", "radial", "tangential", "tangential", "radial")  # k1 k2 p1 p2 k3


@dataclass(frozen=True)
class CameraCalibration:
    """Intrinsics (pinhole + OpenCV distortion) and, when known, the pose of one camera."""

    camera: str  # camera id
    image_size: tuple[int, int]  # (width_px, height_px)
    camera_matrix: np.ndarray  # (3, 3) float64, px
    dist_coeffs: np.ndarray  # (5,) float64, OpenCV order k1 k2 p1 p2 k3
    rvec: np.ndarray | None  # (3,) world -> camera rotation vector (rad), or None
    tvec: np.ndarray | None  # (3,) metres, or None
    intrinsics: dict | None = (
        None  # what `calibrate intrinsics` measured: {rms_px, views, board, date}
    )
    floor: dict | None = None  # what `calibrate floor` measured: {rms_px, rms_m, markers, date}
    source: str = "<camera>"

    @property
    def has_pose(self) -> bool:
        return self.rvec is not None and self.tvec is not None

    @property
    def rotation(self) -> np.ndarray:
        """R (3, 3), world -> camera; CalibrationError without a pose."""
        import cv2  # local: keeps `import calibration` light for plain file readers

        self.require_pose()
        return cv2.Rodrigues(np.asarray(self.rvec, dtype=float).reshape(3, 1))[0]

    def require_pose(self) -> None:
        if not self.has_pose:
            raise CalibrationError(
                f"{self.source}: rvec: missing; camera {self.camera!r} has intrinsics only "
                f"(expected a pose: run `micad calibrate floor`)"
            )

    def with_pose(self, rvec, tvec, floor: dict | None = None) -> CameraCalibration:
        return replace(
            self,
            rvec=np.asarray(rvec, dtype=float).reshape(3).copy(),
            tvec=np.asarray(tvec, dtype=float).reshape(3).copy(),
            floor=floor if floor is not None else self.floor,
        )


def load_camera(path: str | Path, *, require_pose: bool = False) -> CameraCalibration:
    """Read and validate a camera file; raises CalibrationError (one line: file, key, expected)."""
    data = load_yaml(path, CalibrationError, "camera")
    cal = camera_from_dict(data, str(path))
    if require_pose:
        cal.require_pose()
    return cal


def camera_from_dict(data: Any, source: str) -> CameraCalibration:
    r = FieldReader(source, CalibrationError)
    if data is None:
        r.fail("", f"empty; expected a {CAMERA_FORMAT} mapping")
    r.expect_format(data, CAMERA_FORMAT)
    d = r.mapping(
        data,
        "",
        required=["format", "camera", "image_size", "camera_matrix", "dist_coeffs"],
        optional=["rvec", "tvec", "intrinsics", "floor"],
    )
    if d["format"] != CAMERA_FORMAT:
        r.fail("format", f"expected {CAMERA_FORMAT!r}, got {d['format']!r}")
    camera = r.identifier(d["camera"], "camera")

    size = r.sequence(d["image_size"], "image_size", length=2)
    width, height = (
        r.integer(v, key_path("image_size", i), minimum=1, bounds=CAMERA_BOUNDS["image_size"])
        for i, v in enumerate(size)
    )
    if width * height > MAX_IMAGE_PIXELS:
        r.fail(
            "image_size",
            f"expected at most {MAX_IMAGE_PIXELS / 1e6:g} million pixels, got {width}x{height}",
        )

    rows = r.sequence(d["camera_matrix"], "camera_matrix", length=3)
    k = np.array(
        [r.vector(row, key_path("camera_matrix", i), 3) for i, row in enumerate(rows)], dtype=float
    )
    if k[1, 0] != 0 or k[2, 0] != 0 or k[2, 1] != 0 or k[2, 2] != 1:
        r.fail("camera_matrix", f"expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got {k.tolist()}")
    for (i, j), name in (((0, 0), "focal"), ((1, 1), "focal"), ((0, 1), "skew")):
        r.number(k[i, j], key_path(key_path("camera_matrix", i), j), bounds=CAMERA_BOUNDS[name])
    if not (0 <= k[0, 2] <= width and 0 <= k[1, 2] <= height):
        r.fail(
            "camera_matrix",
            f"expected the principal point inside the {width}x{height} image, got "
            f"({k[0, 2]}, {k[1, 2]})",
        )
    dists = r.sequence(d["dist_coeffs"], "dist_coeffs", length=5)
    dist = np.array(
        [
            r.number(v, key_path("dist_coeffs", i), bounds=CAMERA_BOUNDS[name])
            for i, (v, name) in enumerate(zip(dists, _DIST_BOUNDS))
        ],
        dtype=float,
    )

    has_r, has_t = d.get("rvec") is not None, d.get("tvec") is not None
    if has_r != has_t:
        missing = "tvec" if has_r else "rvec"
        r.fail(missing, "missing; expected rvec and tvec together (or neither)")
    rvec = tvec = None
    if has_r:
        rvec = np.array(r.vector(d["rvec"], "rvec", 3, CAMERA_BOUNDS["rvec"]), dtype=float)
        tvec = np.array(r.vector(d["tvec"], "tvec", 3, CAMERA_BOUNDS["tvec"]), dtype=float)
    return CameraCalibration(
        camera=camera,
        image_size=(width, height),
        camera_matrix=k,
        dist_coeffs=dist,
        rvec=rvec,
        tvec=tvec,
        intrinsics=_read_record(r, d.get("intrinsics"), "intrinsics", _INTRINSICS_KEYS),
        floor=_read_record(r, d.get("floor"), "floor", _FLOOR_KEYS),
        source=source,
    )


def _read_record(r: FieldReader, value: Any, path: str, keys: tuple[str, ...]) -> dict | None:
    """The optional what-was-measured records; numbers stay numbers, dates become ISO strings."""
    if value is None:
        return None
    d = r.mapping(value, path, required=[], optional=keys)
    out: dict = {}
    for key, v in d.items():
        p = key_path(path, key)
        if key in ("views", "markers", "outliers"):
            out[key] = r.integer(v, p, minimum=0, bounds=CAMERA_BOUNDS["count"])
        elif key in ("rms_px", "rms_m", "predicted_error_px"):
            out[key] = r.number(v, p, non_negative=True, bounds=CAMERA_BOUNDS[key])
        elif key == "warnings":
            out[key] = [r.string(w, key_path(p, i)) for i, w in enumerate(r.sequence(v, p))]
        elif key == "date" and isinstance(v, (datetime.date, datetime.datetime)):
            out[key] = v.isoformat()  # YAML reads an unquoted 2025-01-01 as a date
        else:
            out[key] = r.string(v, p)
    return out


def _num(x: float) -> str:
    """Shortest text that reads back as exactly the same float."""
    x = float(x)
    if x == 0:
        return "0.0"
    if math.isfinite(x) and x == int(x) and abs(x) < 1e15:
        return f"{x:.1f}"
    return repr(x)


def _flow(values) -> str:
    return "[" + ", ".join(_num(v) for v in values) + "]"


def _record_yaml(d: dict) -> str:
    parts = []
    for key, v in d.items():
        if isinstance(v, str):
            parts.append(f"{key}: {json.dumps(v)}")
        elif isinstance(v, list):
            parts.append(f"{key}: [" + ", ".join(json.dumps(str(w)) for w in v) + "]")
        elif isinstance(v, int) and not isinstance(v, bool):
            parts.append(f"{key}: {v}")
        else:
            parts.append(f"{key}: {_num(v)}")
    return "{" + ", ".join(parts) + "}"


def camera_to_yaml(cal: CameraCalibration) -> str:
    """The file text of `cal` (floats written so that they read back bit for bit)."""
    k = np.asarray(cal.camera_matrix, dtype=float)
    lines = [
        f"format: {CAMERA_FORMAT}",
        f"camera: {json.dumps(cal.camera)}",
        f"image_size: [{int(cal.image_size[0])}, {int(cal.image_size[1])}]   # width, height (px)",
        "camera_matrix: [" + ", ".join(_flow(row) for row in k) + "]   # px",
        f"dist_coeffs: {_flow(np.asarray(cal.dist_coeffs).reshape(-1))}   # k1, k2, p1, p2, k3",
    ]
    if cal.has_pose:
        lines.append(f"rvec: {_flow(np.asarray(cal.rvec).reshape(3))}   # world -> camera, rad")
        lines.append(f"tvec: {_flow(np.asarray(cal.tvec).reshape(3))}   # m")
    if cal.intrinsics:
        lines.append(f"intrinsics: {_record_yaml(cal.intrinsics)}")
    if cal.floor:
        lines.append(f"floor: {_record_yaml(cal.floor)}")
    return "\n".join(lines) + "\n"


def save_camera(cal: CameraCalibration, path: str | Path) -> None:
    """Write the camera file atomically (readers see the old file or the new one)."""
    write_atomic(path, camera_to_yaml(cal))
