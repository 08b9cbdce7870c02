"""Surveyed floor markers (`micad-markers/1`): IR LEDs or retro-reflectors at measured positions.

```yaml
format: micad-markers/1
markers:
  - {id: m01, xyz: [1.25, 0.80, 0.0]}   # scene frame, metres; z defaults to 0 (the floor)
  - {id: m02, xyz: [2.10, 0.75]}
```

An id is an id (letters, digits, '-', '_') or a whole number (`id: 7`); positions are
range-checked against `MARKER_BOUNDS`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from calibration.errors import CalibrationError
from plans.fields import Bounds, FieldReader, key_path, load_yaml

MARKERS_FORMAT = "micad-markers/1"
#: The physical range of the numbers of a markers file.
MARKER_BOUNDS: dict[str, Bounds] = {
    "xy": Bounds(-100.0, 100.0, "m", "within 100 m of the world origin"),
    "z": Bounds(-1.0, 10.0, "m", "height above the floor"),
    "id": Bounds(0, 999_999, "", "a marker number"),
}


@dataclass(frozen=True)
class Marker:
    id: str
    xyz_m: tuple[float, float, float]


def load_markers(path: str | Path) -> tuple[Marker, ...]:
    """Read and validate a markers file; duplicate ids and wrong values raise CalibrationError."""
    return markers_from_dict(load_yaml(path, CalibrationError, "markers"), str(path))


def markers_from_dict(data: Any, source: str) -> tuple[Marker, ...]:
    r = FieldReader(source, CalibrationError)
    if data is None:
        r.fail("", f"empty; expected a {MARKERS_FORMAT} mapping")
    r.expect_format(data, MARKERS_FORMAT)
    d = r.mapping(data, "", required=["format", "markers"])
    if d["format"] != MARKERS_FORMAT:
        r.fail("format", f"expected {MARKERS_FORMAT!r}, got {d['format']!r}")
    out: list[Marker] = []
    seen: dict[str, int] = {}
    for i, item in enumerate(r.sequence(d["markers"], "markers", min_length=1)):
        p = key_path("markers", i)
        m = r.mapping(item, p, required=["id", "xyz"])
        if isinstance(m["id"], int) and not isinstance(m["id"], bool):
            mid = str(r.integer(m["id"], key_path(p, "id"), bounds=MARKER_BOUNDS["id"]))
        else:
            mid = r.identifier(m["id"], key_path(p, "id"))
        if mid in seen:
            r.fail(
                key_path(p, "id"),
                f"marker id {mid!r} is used twice (also markers[{seen[mid]}]); expected unique ids",
            )
        seen[mid] = i
        values = r.sequence(m["xyz"], key_path(p, "xyz"))
        if len(values) not in (2, 3):
            r.fail(key_path(p, "xyz"), f"expected [x, y] or [x, y, z] (m), got {len(values)} items")
        xyz = [
            r.number(
                v, key_path(key_path(p, "xyz"), j), bounds=MARKER_BOUNDS["xy" if j < 2 else "z"]
            )
            for j, v in enumerate(values)
        ]
        if len(xyz) == 2:
            xyz.append(0.0)
        out.append(Marker(mid, (xyz[0], xyz[1], xyz[2])))
    return tuple(out)


def markers_to_yaml(markers) -> str:
    lines = [f"format: {MARKERS_FORMAT}", "markers:   # scene frame, metres"]
    for m in markers:
        xyz = ", ".join(repr(round(float(v), 6)) for v in m.xyz_m)
        lines.append(f"  - {{id: {json.dumps(m.id)}, xyz: [{xyz}]}}")
    return "\n".join(lines) + "\n"


def marker_array(markers) -> np.ndarray:
    """(n, 3) marker positions (m)."""
    return np.array([m.xyz_m for m in markers], dtype=float).reshape(-1, 3)
