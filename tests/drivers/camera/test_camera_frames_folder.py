"""Frames folders: PNGs read back bit for bit (8 and 16 bit), a validated index whose errors
name file and line, frame sets grouped by half a frame period."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drivers.camera.frame import Frame
from drivers.camera.frames_folder import (
    FRAMES_INDEX,
    FramesError,
    FramesWriter,
    frame_sets,
    load_frame,
    read_frames_index,
)


def _image(dtype, seed):
    rng = np.random.default_rng(seed)
    top = np.iinfo(dtype).max
    return rng.integers(0, top, size=(48, 64), endpoint=True).astype(dtype)


def test_frames_read_back_bit_for_bit_in_8_and_16_bits(tmp_path):
    frames = [
        Frame("cam-1", 10.0, _image(np.uint8, 0), 3),
        Frame("cam-2", 10.004, _image(np.uint16, 1), 3),
        Frame("cam-1", 10.0667, _image(np.uint8, 2), 4),
    ]
    with FramesWriter(tmp_path) as w:
        paths = [w.write(f) for f in frames]
    assert [p.relative_to(tmp_path).as_posix() for p in paths] == [
        "cam-1/000003.png",
        "cam-2/000003.png",
        "cam-1/000004.png",
    ]
    entries = read_frames_index(tmp_path)
    assert [e["camera"] for e in entries] == ["cam-1", "cam-2", "cam-1"]
    for e, f in zip(entries, frames):
        back = load_frame(tmp_path, e)
        assert back.camera == f.camera and back.t_s == f.t_s and back.index == f.index
        assert back.image.dtype == f.image.dtype
        assert np.array_equal(back.image, f.image)
    assert not list(tmp_path.rglob("*.tmp"))


def test_a_continued_folder_never_overwrites_a_frame(tmp_path):
    with FramesWriter(tmp_path) as w:
        w.write(Frame("cam-1", 1.0, _image(np.uint8, 0), 0))
    with FramesWriter(tmp_path) as w:  # a resumed run restarts its counters
        p = w.write(Frame("cam-1", 2.0, _image(np.uint8, 1), 0))
    assert p.name == "000001.png"
    entries = read_frames_index(tmp_path)
    assert [e["t_s"] for e in entries] == [1.0, 2.0]
    assert np.array_equal(load_frame(tmp_path, entries[0]).image, _image(np.uint8, 0))


def test_a_line_still_being_written_is_skipped(tmp_path):
    with FramesWriter(tmp_path) as w:
        w.write(Frame("cam-1", 1.0, _image(np.uint8, 0), 0))
    with open(tmp_path / FRAMES_INDEX, "a") as f:
        f.write('{"camera": "cam-1", "t_s": 1.06')  # torn: no newline yet
    assert len(read_frames_index(tmp_path)) == 1


BAD_LINES = [
    ("not json", "not JSON"),
    ('["cam-1", 1.0]', "expected an object"),
    ('{"camera": "cam-1", "t_s": 1.0}', "missing key 'file'"),
    ('{"camera": "cam-1", "t_s": 1.0, "file": "cam-1/000000.png", "x": 1}', "unknown key 'x'"),
    ('{"camera": "../up", "t_s": 1.0, "file": "cam-1/000000.png"}', "camera: expected"),
    ('{"camera": "cam-1\\n", "t_s": 1.0, "file": "cam-1/000000.png"}', "camera: expected a"),
    ('{"camera": "cam-1", "t_s": "soon", "file": "cam-1/000000.png"}', "t_s: expected"),
    ('{"camera": "cam-1", "t_s": NaN, "file": "cam-1/000000.png"}', "t_s: expected"),
    ('{"camera": "cam-1", "t_s": 1.0, "file": "../etc/passwd"}', "inside the folder"),
    ('{"camera": "cam-1", "t_s": 1.0, "file": "cam-1/000099.png"}', "does not exist"),
]


@pytest.mark.parametrize("line,expected", BAD_LINES, ids=[b[1] for b in BAD_LINES])
def test_a_bad_index_line_is_named_by_file_and_line(tmp_path, line, expected):
    with FramesWriter(tmp_path) as w:
        w.write(Frame("cam-1", 1.0, _image(np.uint8, 0), 0))
    with open(tmp_path / FRAMES_INDEX, "a") as f:
        f.write(line + "\n")
        f.write(json.dumps({"camera": "cam-1", "t_s": 2.0, "file": "cam-1/000000.png"}) + "\n")
    with pytest.raises(FramesError) as err:
        read_frames_index(tmp_path)
    message = str(err.value)
    assert message.startswith(f"{tmp_path / FRAMES_INDEX}: line 2: "), message
    assert expected in message and "\n" not in message


def test_a_folder_without_an_index_and_a_bad_png_are_frames_errors(tmp_path):
    with pytest.raises(FramesError, match="no frames.jsonl"):
        read_frames_index(tmp_path)
    with pytest.raises(FramesError, match="no such folder"):
        read_frames_index(tmp_path / "nope")
    (tmp_path / "cam-1").mkdir()
    (tmp_path / "cam-1" / "000000.png").write_bytes(b"not a png")
    with pytest.raises(FramesError, match="cannot read as an image"):
        load_frame(tmp_path, {"camera": "cam-1", "t_s": 0.0, "file": "cam-1/000000.png"})
    with FramesWriter(tmp_path / "w") as w, pytest.raises(FramesError, match="2-D uint8"):
        w.write(Frame("cam-1", 0.0, np.zeros((4, 4, 3), np.uint8)))


def test_frame_sets_join_cameras_within_half_a_period():
    period = 1.0 / 15.0

    def e(cam, t):
        return {"camera": cam, "t_s": t, "file": f"{cam}/{t}.png"}

    entries = [
        e("cam-1", 0.000),
        e("cam-2", 0.003),
        e("cam-3", 0.030),  # one set (< 33 ms apart)
        e("cam-1", 0.0667),
        e("cam-2", 0.0667 + 0.034),  # 34 ms apart: two sets
        e("cam-3", 0.1434),
        e("cam-3", 0.1440),  # the same camera twice: two sets
    ]
    sets = frame_sets(entries[::-1], period)  # any input order
    assert [sorted(s) for s in sets] == [
        ["cam-1", "cam-2", "cam-3"],
        ["cam-1"],
        ["cam-2"],
        ["cam-3"],
        ["cam-3"],
    ]
    assert sets[0]["cam-3"]["t_s"] == 0.030
    with pytest.raises(ValueError, match="period"):
        frame_sets(entries, 0.0)


def test_frames_that_name_their_set_are_grouped_by_it_whatever_their_times(tmp_path):
    img = np.zeros((4, 6), dtype=np.uint8)
    with FramesWriter(tmp_path) as w:  # cam-2's frame of set 7 came late (0.2 s > half a period)
        w.write(Frame("cam-1", 10.0, img), frame_set=7)
        w.write(Frame("cam-2", 10.2, img), frame_set=7)
        w.write(Frame("cam-1", 10.25, img), frame_set=8)
    entries = read_frames_index(tmp_path)
    assert [e["set"] for e in entries] == [7, 7, 8]
    sets = frame_sets(entries, 1 / 15)
    assert [sorted(s) for s in sets] == [["cam-1", "cam-2"], ["cam-1"]]
    assert [e["t_s"] for e in sets[0].values()] == [10.0, 10.2]
    bad = tmp_path / FRAMES_INDEX
    bad.write_text(bad.read_text().replace('"set": 8', '"set": "8"'))
    with pytest.raises(FramesError, match=r"line 3: set: expected an integer"):
        read_frames_index(tmp_path)
