"""The floor calibration report's words: its title and the markers' labels."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from calibration.camera_file import load_camera
from calibration.floor import FloorResult
from calibration.report import _label, _overlap, floor_title

ROOT = Path(__file__).resolve().parents[2]


def _result(rms_m: float, stated_m: float) -> FloorResult:
    cal = load_camera(ROOT / "plans" / "rigs" / "lab" / "cam-2.yaml")
    cal = dataclasses.replace(cal, floor={**(cal.floor or {}), "rms_m": stated_m})
    return FloorResult(cal, ["a", "b", "c", "d"], {}, {}, 0.026, rms_m, [], 2)


def test_the_title_says_the_stated_error_when_the_file_keeps_a_larger_one():
    kept = floor_title(_result(0.00017, 0.0011))
    assert "rms 0.026 px, 0.17 mm; the file states 1.10 mm" in kept
    assert kept.startswith("Floor calibration of cam-2: 4 markers used, 0 outlier(s)")
    # a calibration whose stated error is its own residuals says it once
    assert "states" not in floor_title(_result(0.00017, 0.00017))


def test_labels_of_markers_side_by_side_do_not_print_over_each_other():
    img = np.zeros((300, 640, 3), np.uint8)
    taken: list = []
    for x in (300, 360, 330):  # a row of close markers: each label finds its own place
        _label(img, "b-cam-3-1 0.02 px", (x, 150), (0, 255, 0), taken)
    assert len(taken) == 3
    assert not any(_overlap(a, b) for i, a in enumerate(taken) for b in taken[i + 1 :])
    # near the picture's right edge the label goes to the marker's left, inside the picture
    _label(img, "b-cam-2-3 0.04 px", (630, 40), (0, 255, 0), taken)
    assert 0 <= taken[-1][0] and taken[-1][2] <= img.shape[1] and taken[-1][2] < 630
    assert img.any()  # the labels were drawn
