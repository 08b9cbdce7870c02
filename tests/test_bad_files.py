"""Every file format the program reads refuses a wrong file with one line naming the file and
what was wrong, as a `DataFileError` (exit status 2 on the command line), never a traceback.

The corpus is made by mutating a valid file of each kind systematically: broken text (NUL,
bad UTF-8, YAML syntax, deep nesting, duplicate keys), wrong top-level shapes, the wrong kind of
file, an unknown key, and every key of the file (down to three levels) removed where required or
given a value of an impossible type. At least 40 bad files per format.

Then every input is bounded, through the real command line (scene, plan, fleet, rig, camera,
markers, frames index): a device, FIFO or socket is refused without being read (a FIFO never
blocks), a file larger than its kind may be is refused from its size (a 9.6 MB plan too), YAML
scalars no constructor can make (impossible dates, bad tags, 5000-digit integers) and frames
index lines that break the JSON reader (200000 nested brackets, huge numbers) are one line
naming the line, numbers outside their physical range are refused with their unit, and images
are sized from their header (a 30000 x 30000 PNG, a frame of another size than its camera's
`image_size`) before they are decoded. `micad run` leaves no run folder for any of them.
"""

from __future__ import annotations

import copy
import os
import shutil
import socket
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import yaml

from calibration.camera_file import load_camera
from calibration.markers import load_markers
from calibration.rig import load_rig
from plans.fields import DataFileError
from plans.plan import load_plan
from plans.scene import load_scene
from runtime.config import load_fleet

ROOT = Path(__file__).resolve().parents[1]
MARKERS = """format: micad-markers/1
markers:
  - {id: m01, xyz: [0.5, 0.5, 0.0]}
  - {id: m02, xyz: [1.5, 0.5]}
  - {id: m03, xyz: [1.5, 1.5, 0.0]}
  - {id: m04, xyz: [0.5, 1.5, 0.0]}
"""
#: kind -> (loader, the valid file's text, files it needs beside it)
KINDS: dict[str, tuple[Callable, str, Path | None]] = {
    "scene": (load_scene, (ROOT / "plans/scenes/open.yaml").read_text(), None),
    "plan": (load_plan, (ROOT / "plans/examples/open.yaml").read_text(), None),
    "fleet": (load_fleet, (ROOT / "plans/fleets/lab-example.yaml").read_text(), None),
    "rig": (load_rig, (ROOT / "plans/rigs/open.yaml").read_text(), ROOT / "plans/rigs/open"),
    "camera": (load_camera, (ROOT / "plans/rigs/open/cam-1.yaml").read_text(), None),
    "markers": (load_markers, MARKERS, None),
}
IMPOSSIBLE = [[[]]]  # no key of any format takes a list of lists of lists


def text_mutations(text: str) -> Iterator[tuple[str, str]]:
    first_key_line = next(line for line in text.splitlines() if line and line[0].isalpha())
    yield "empty", ""
    yield "comment only", "# nothing here\n"
    yield "NUL byte", text[:40] + "\x00" + text[40:]
    yield "control character", text[:40] + "\x07" + text[40:]
    yield "unclosed bracket", text + "\nbroken: [1, 2\n"
    yield "tab indentation", text + "\nx:\n\t- 1\n"
    yield "3000-deep list", "[" * 3000 + "]" * 3000 + "\n"
    yield "deep mapping", "a: " + "{b: " * 200 + "1" + "}" * 200 + "\n"
    yield "duplicate top-level key", text + "\n" + first_key_line + "\n"
    yield "top-level list", "- 1\n- 2\n"
    yield "top-level number", "42\n"
    yield "top-level string", "just words\n"
    yield "binary junk", "\x89PNG\r\n\x1a\n" + "\ufffd" * 10


def data_mutations(data: dict) -> Iterator[tuple[str, dict]]:
    other = {"micad-scene/1": "micad-plan/1"}.get(data.get("format"), "micad-scene/1")
    yield "another kind's format", {**data, "format": other}
    yield "unknown format", {**data, "format": "micad-nothing/9"}
    yield "format a number", {**data, "format": 1}
    yield "unknown top-level key", {**data, "bogus_key": 1}
    for path in leaf_paths(data):
        where = ".".join(map(str, path))
        bad = copy.deepcopy(data)
        set_at(bad, path, IMPOSSIBLE)
        yield f"{where} impossible", bad
        value = get_at(data, path)
        wrong = (
            ["not a number", float("nan")]
            if isinstance(value, (int, float)) and not isinstance(value, bool)
            else [{"a": 1}]
            if isinstance(value, list)
            else []
        )
        for w in wrong:
            bad = copy.deepcopy(data)
            set_at(bad, path, w)
            yield f"{where} = {w!r}", bad
    for key in data:
        if key == "format":
            continue
        bad = {k: v for k, v in data.items() if k != key}
        yield f"{key} removed", bad


def leaf_paths(node, prefix=(), depth=0) -> Iterator[tuple]:
    """Paths to every value down to three levels (mappings by key, lists by their first item)."""
    if depth >= 3:
        return
    if isinstance(node, dict):
        for k, v in node.items():
            yield (*prefix, k)
            yield from leaf_paths(v, (*prefix, k), depth + 1)
    elif isinstance(node, list) and node:
        yield (*prefix, 0)
        yield from leaf_paths(node[0], (*prefix, 0), depth + 1)


def get_at(node, path):
    for p in path:
        node = node[p]
    return node


def set_at(node, path, value) -> None:
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def removal_is_allowed(kind: str, loader, text: str, tmp: Path, name: str, data: dict) -> bool:
    """Removing an optional key leaves a valid file: not a bad file."""
    path = tmp / f"probe-{kind}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    try:
        loader(path)
    except DataFileError:
        return False
    return True


def _edit(fn):
    """A mutation of the parsed file written as a function that edits a deep copy."""

    def apply(data):
        data = copy.deepcopy(data)
        fn(data)
        return data

    return apply


#: Bad files that only mean something for one format: the checks beyond types.
SEMANTIC = {
    "markers": {
        "duplicate ids": _edit(lambda d: d["markers"][1].update(id="m01")),
        "xyz of 4 numbers": _edit(lambda d: d["markers"][0].update(xyz=[1, 2, 3, 4])),
        "xyz of 1 number": _edit(lambda d: d["markers"][0].update(xyz=[1])),
        "z infinite": _edit(lambda d: d["markers"][0].update(xyz=[1, 2, float("inf")])),
        "empty id": _edit(lambda d: d["markers"][0].update(id="")),
        "id with a newline": _edit(lambda d: d["markers"][0].update(id="m01\n")),
        "id with a space": _edit(lambda d: d["markers"][0].update(id="m 01")),
        "marker without id": _edit(lambda d: d["markers"][0].pop("id")),
        "marker without xyz": _edit(lambda d: d["markers"][0].pop("xyz")),
        "marker with an unknown key": _edit(lambda d: d["markers"][0].update(colour="red")),
        "markers a mapping": _edit(lambda d: d.update(markers={"m01": [0, 0, 0]})),
        "markers empty": _edit(lambda d: d.update(markers=[])),
        "markers nothing": _edit(lambda d: d.update(markers=None)),
        "a marker a list": _edit(lambda d: d["markers"].__setitem__(0, ["m01", 0, 0])),
        "a marker a string": _edit(lambda d: d["markers"].__setitem__(0, "m01")),
    },
    "rig": {
        "a pattern of 2 LEDs": _edit(lambda d: d["robots"][0].update(leds=[[0.1, 0], [0, 0.1]])),
        "a symmetric pattern": _edit(
            lambda d: d["robots"][0].update(leds=[[0.1, 0.0], [0.0, 0.1], [-0.1, 0.0], [0.0, -0.1]])
        ),
        "two equal patterns": _edit(lambda d: d["robots"][1].update(leds=d["robots"][0]["leds"])),
        "duplicate robot ids": _edit(lambda d: d["robots"][1].update(id="scout-1")),
        "duplicate camera ids": _edit(lambda d: d["cameras"][1].update(id="cam-1")),
        "missing calibration file": _edit(
            lambda d: d["cameras"][0].update(calibration="open/none.yaml")
        ),
        "calibration a folder": _edit(lambda d: d["cameras"][0].update(calibration="open")),
        "negative LED height": _edit(lambda d: d.update(led_height_m=-0.45)),
        "mount of 3 numbers": _edit(lambda d: d["cameras"][0].update(mount=[2.0, 2.0, 3.2])),
        "settings a list": _edit(lambda d: d["cameras"][0].update(settings=[15])),
        "empty source": _edit(lambda d: d["cameras"][0].update(source="")),
        "no cameras": _edit(lambda d: d.update(cameras=[])),
        "no robots": _edit(lambda d: d.update(robots=[])),
    },
}


def corpus(kind: str, tmp: Path) -> list[tuple[str, str]]:
    loader, text, _ = KINDS[kind]
    cases = list(text_mutations(text))
    data = yaml.safe_load(text)
    for name, edit in SEMANTIC.get(kind, {}).items():
        cases.append((name, yaml.safe_dump(edit(data), sort_keys=False)))
    for name, bad in data_mutations(data):
        if name.endswith(" removed") and removal_is_allowed(kind, loader, text, tmp, name, bad):
            continue
        cases.append((name, yaml.safe_dump(bad, sort_keys=False)))
    return cases


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_every_bad_file_of_every_format_is_one_line_naming_the_file(kind, tmp_path):
    loader, _, beside = KINDS[kind]
    if beside is not None:
        shutil.copytree(beside, tmp_path / beside.name)
    cases = corpus(kind, tmp_path)
    assert len(cases) >= 40, f"{kind}: only {len(cases)} bad files"
    for i, (name, text) in enumerate(cases):
        path = tmp_path / f"bad-{i:03d}.yaml"
        path.write_bytes(text.encode("utf-8", "surrogatepass"))
        with pytest.raises(DataFileError) as e:
            loader(path)
        message = str(e.value)
        assert "\n" not in message, f"{kind} / {name}: two lines: {message!r}"
        assert message.startswith(str(path)), f"{kind} / {name}: does not name the file: {message}"
        assert len(message) < 600, f"{kind} / {name}: {len(message)} characters"


def test_a_bad_utf8_byte_is_named_by_its_offset(tmp_path):
    for kind, (loader, text, _) in KINDS.items():
        path = tmp_path / f"{kind}.yaml"
        path.write_bytes(text.encode()[:30] + b"\xff\xfe" + text.encode()[30:])
        with pytest.raises(DataFileError, match=r"byte 30: not UTF-8"):
            loader(path)


# --- Every input bounded, through the real command line -------------------------------------
#
# Each format is given to the command that reads it (a scene to `plan`, a plan, fleet, rig or
# camera file to `run`, markers to `calibrate floor`, a frames index to `localize`); every bad
# one is exit status 2 with one line on stderr naming the file, no traceback, and `run` leaves
# no run folder behind.

OPEN_PLAN = ROOT / "plans/examples/open.yaml"
OPEN_RIG = ROOT / "plans/rigs/open.yaml"
OPEN_CAMERA = ROOT / "plans/rigs/open/cam-1.yaml"
FORMATS = ["scene", "plan", "fleet", "rig", "camera", "markers", "frames index"]


def frames_folder(tmp: Path) -> Path:
    """A frames folder of one frame of cam-1 of the open rig (1280x1024, black)."""
    import cv2
    import numpy as np

    folder = tmp / "frames"
    (folder / "cam-1").mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "cam-1/000000.png"), np.zeros((1024, 1280), np.uint8))
    return folder


def valid_text(kind: str) -> str:
    if kind == "frames index":
        return '{"camera": "cam-1", "t_s": 1.0, "file": "cam-1/000000.png"}\n'
    return KINDS[kind][1]


def command(kind: str, file: Path, tmp: Path) -> list[str]:
    """The command line that reads `file` as a file of `kind` (a frames index: `file` is the
    folder's frames.jsonl)."""
    runs = ["--runs-dir", str(tmp / "runs")]
    if kind == "scene":
        return ["plan", str(file), "-o", str(tmp / "out.yaml")]
    if kind == "plan":
        return ["run", str(file), *runs]
    if kind == "fleet":
        return ["run", str(OPEN_PLAN), "--fleet", str(file), *runs]
    if kind == "rig":
        return ["run", str(OPEN_PLAN), "--rig", str(file), *runs]
    if kind == "camera":  # the open rig with cam-1's calibration replaced by `file`
        rig = yaml.safe_load(OPEN_RIG.read_text())
        for cam in rig["cameras"]:
            cam["calibration"] = str(ROOT / "plans/rigs" / cam["calibration"])
        rig["cameras"][0]["calibration"] = str(file)
        (tmp / "camera-rig.yaml").write_text(yaml.safe_dump(rig, sort_keys=False))
        return ["run", str(OPEN_PLAN), "--rig", str(tmp / "camera-rig.yaml"), *runs]
    if kind == "markers":
        return ["calibrate", "floor", str(OPEN_CAMERA), "--markers", str(file), "--image", "x.png"]
    return ["localize", str(OPEN_RIG), str(file.parent)]


def file_of(kind: str, tmp: Path) -> Path:
    """Where the file of `kind` goes (a rig beside a copy of its camera files)."""
    if kind == "frames index":
        return frames_folder(tmp) / "frames.jsonl"
    if kind == "rig":
        shutil.copytree(ROOT / "plans/rigs/open", tmp / "open", dirs_exist_ok=True)
    return tmp / f"{kind}.yaml"


def refused(kind: str, file: Path, tmp: Path, capsys, named: str | None = None) -> str:
    """Run the command of `kind` on `file`: exit 2, one line naming `named` (default `file`),
    no run folder; returns the message."""
    from runtime.cli import main

    capsys.readouterr()
    status = main(command(kind, file, tmp))
    err = capsys.readouterr().err
    assert status == 2, f"{kind}: exit {status}: {err}"
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("micad: error: "), f"{kind}: {err!r}"
    assert "Traceback" not in err
    assert (named or str(file)) in lines[0], f"{kind}: does not name the file: {lines[0]}"
    runs = tmp / "runs"
    assert not runs.exists() or not any(runs.iterdir()), f"{kind}: {list(runs.iterdir())}"
    return lines[0]


def make_fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


def make_socket(path: Path) -> Path:
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(path))
    s.close()  # the socket file stays
    return path


NOT_REGULAR = {
    "a FIFO": (make_fifo, "is a FIFO"),
    "/dev/zero": (lambda p: p.symlink_to("/dev/zero") or p, "is a character device"),
    "/dev/urandom": (lambda p: p.symlink_to("/dev/urandom") or p, "is a character device"),
    "a socket": (make_socket, "is a socket"),
}


@pytest.mark.timeout(60)  # a FIFO that is opened blocks forever: the timeout says so
@pytest.mark.parametrize("what", sorted(NOT_REGULAR))
@pytest.mark.parametrize("kind", FORMATS)
def test_a_device_fifo_or_socket_is_refused_without_reading_it(kind, what, tmp_path, capsys):
    make, expected = NOT_REGULAR[what]
    file = make(file_of(kind, tmp_path))
    message = refused(kind, file, tmp_path, capsys)
    if kind == "camera":  # the rig that names it says so
        expected = "is not a regular file"
    assert expected in message, message


@pytest.mark.parametrize("kind", FORMATS)
def test_a_file_larger_than_its_kind_may_be_is_refused_from_its_size(kind, tmp_path, capsys):
    from plans.fields import MAX_FILE_BYTES

    file = file_of(kind, tmp_path)
    cap = MAX_FILE_BYTES["camera" if kind == "camera" else kind]
    with open(file, "w") as f:  # the valid file, then comment lines past the cap (sparse)
        f.write(valid_text(kind))
        f.truncate(cap + 1)
    message = refused(kind, file, tmp_path, capsys)
    assert "larger than" in message and "MAX_FILE_BYTES" in message


def test_a_9_6_mb_plan_is_refused_from_its_size_before_it_is_parsed(tmp_path, capsys):
    file = tmp_path / "huge.yaml"
    file.write_text(valid_text("plan") + ("# " + "x" * 98 + "\n") * 95_000)
    assert file.stat().st_size > 9_600_000
    assert "9.6 MB, larger than a plan file may be" in refused("plan", file, tmp_path, capsys)


#: YAML scalars their tag's constructor cannot make (PyYAML raises ValueError & co. for them).
YAML_CONSTRUCTOR_ERRORS = {
    "a date that does not exist": ("2025-02-30", "is not a date"),
    "!!float abc": ("!!float abc", "'abc' is not a number"),
    "a 5000-digit integer": ("1" * 5000, "is not an integer (at most"),
    "!!timestamp x": ("!!timestamp x", "'x' is not a date"),
    "!!bool maybe": ("!!bool maybe", "is not true or false"),
    "!!int nothing": ("!!int ''", "'' is not an integer"),
}


@pytest.mark.parametrize("what", sorted(YAML_CONSTRUCTOR_ERRORS))
@pytest.mark.parametrize("kind", sorted(KINDS))
def test_a_yaml_value_its_tag_cannot_construct_is_named_by_line_and_column(
    kind, what, tmp_path, capsys
):
    value, expected = YAML_CONSTRUCTOR_ERRORS[what]
    file = file_of(kind, tmp_path)
    text = valid_text(kind)
    file.write_text(text + f"extra: {value}\n")
    line = text.count("\n") + 1
    message = refused(kind, file, tmp_path, capsys)
    assert f"line {line} column 8: " in message and expected in message, message


#: Frames index lines that break the JSON reader or a number.
INDEX_LINES = {
    "200000 nested [": ("[" * 200_000 + "]" * 200_000, "longer than an index line may be"),
    "2000 nested [ (within the line cap)": ("[" * 2000 + "]" * 2000, "nested too deep"),
    "a 5000-digit t_s": (
        '{"camera": "cam-1", "t_s": ' + "1" * 5000 + ', "file": "cam-1/000000.png"}',
        "longer than an index line may be",
    ),
    "a 4000-digit t_s (within the line cap)": (
        '{"camera": "cam-1", "t_s": ' + "1" * 4000 + ', "file": "cam-1/000000.png"}',
        "t_s: expected a finite number, got an integer of about 4000 digits",
    ),
    "t_s 1e308": (
        '{"camera": "cam-1", "t_s": 1e308, "file": "cam-1/000000.png"}',
        "t_s: expected -1e+10 to 1e+10 s",
    ),
    "a frame number of 10^15": (
        '{"camera": "cam-1", "t_s": 1.0, "file": "cam-1/000000.png", "index": 1000000000000000}',
        "index: expected an integer from 0 to 1e+12",
    ),
    "bad UTF-8": (b'{"camera": "cam-\xff"}'.decode("latin-1"), "not UTF-8"),
}


@pytest.mark.parametrize("what", sorted(INDEX_LINES))
def test_a_frames_index_line_is_bounded_before_it_is_parsed(what, tmp_path, capsys):
    line, expected = INDEX_LINES[what]
    file = file_of("frames index", tmp_path)
    file.write_bytes((valid_text("frames index") + line + "\n").encode("latin-1"))
    message = refused("frames index", file, tmp_path, capsys)
    assert f"{file}: line 2: " in message and expected in message, message


#: Numbers out of their physical range, per format: (edit of the valid text, key path, unit).
OUT_OF_RANGE = {
    "scene": [
        (("robot_radius: 0.2", "robot_radius: 1.0e-300"), "robot_radius", " m"),
        (("[0.0, 0.0, 6.0, 4.0]", "[0.0, 0.0, 1.0e+300, 4.0]"), "workspace[2]", " m"),
        (("[[-0.5, -0.288675]", "[[-1.0e+300, -0.288675]"), "object.vertices[0][0]", " m"),
    ],
    "camera": [
        (("698.4, 0.0, 641.5]", "1.0e+308, 0.0, 641.5]"), "camera_matrix[0][0]", "px"),
        (("[0.0, 698.4, 508.5]", "[0.0, 1.0e+308, 508.5]"), "camera_matrix[1][1]", "px"),
        (("[-0.224,", "[1.0e+12,"), "dist_coeffs[0]", "expected -100 to 100"),
        (("tvec: [-1.971953368", "tvec: [1.0e+308"), "tvec[0]", " m"),
        (("rvec: [-3.136326826", "rvec: [180.0"), "rvec[0]", "rad"),
        (("[1280, 1024]", "[30000, 1024]"), "image_size[0]", "px"),
        (("[1280, 1024]", "[8000, 8000]"), "image_size", "million pixels"),
    ],
    "fleet": [
        (("speed_mps: 0.3", "speed_mps: 1.0e-300"), "defaults.limits.speed_mps", "m/s"),
        (("track_width_m: 0.345", "track_width_m: 1.0e-300"), "defaults.track_width_m", " m"),
        (("track_width_m: 0.345", "track_width_m: " + "1" * 4000), "track_width_m", "digits"),
        (("hard_cap_m: 0.1", "hard_cap_m: 0.1\n  fix_timeout_s: 1.0e+308"), "fix_timeout_s", "s"),
        (("reply_s: 1.0", "reply_s: 1.0e+308"), "timeouts.reply_s", " s"),
        (("growth_per_m: 0.006", "growth_per_m: 1.0e+308"), "odometry.growth_per_m", "m/m"),
    ],
    "rig": [
        (("led_height_m: 0.45", "led_height_m: 1.0e+308"), "led_height_m", " m"),
        (("[0.117, -0.02]", "[1.0e+308, -0.02]"), "robots[0].leds[0][0]", " m"),
        (("[2.0, 2.0, 3.2, 0.0]", "[2.0, 2.0, 1.0e+308, 0.0]"), "cameras[0].mount[2]", " m"),
        (("{fps: 15,", "{fps: 1.0e+308,"), "cameras[0].settings.fps", "1/s"),
    ],
    "markers": [
        (("[0.5, 0.5, 0.0]", "[1.0e+308, 0.5, 0.0]"), "markers[0].xyz[0]", " m"),
        (("id: m01", "id: 100000000000000000000000"), "markers[0].id", "digits"),
    ],
}


@pytest.mark.parametrize(
    "kind,edit,key,unit",
    [(k, *case) for k, cases in OUT_OF_RANGE.items() for case in cases],
    ids=[f"{k}-{c[1]}" for k, cases in OUT_OF_RANGE.items() for c in cases],
)
def test_a_number_out_of_its_physical_range_is_refused_with_its_unit(
    kind, edit, key, unit, tmp_path, capsys
):
    file = file_of(kind, tmp_path)
    text = valid_text(kind)
    assert edit[0] in text
    file.write_text(text.replace(edit[0], edit[1], 1))
    message = refused(kind, file, tmp_path, capsys)
    assert f"{key}: expected" in message and unit in message, message


def png_header(width: int, height: int) -> bytes:
    """The first bytes of an 8-bit RGB PNG of width x height (signature and IHDR): all a
    decoder needs to allocate the image."""
    import struct
    import zlib

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return (
        b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + chunk + struct.pack(">I", zlib.crc32(chunk))
    )


def test_a_30000_square_png_frame_is_refused_from_its_header(tmp_path, capsys):
    file = file_of("frames index", tmp_path)
    file.write_text(valid_text("frames index"))
    (tmp_path / "frames/cam-1/000000.png").write_bytes(png_header(30_000, 30_000) + b"\0" * 64)
    message = refused("frames index", file, tmp_path, capsys, named="cam-1/000000.png")
    assert "image is 30000x30000 px, expected 1280x1024 px (the image_size of" in message


def test_a_floor_image_of_another_size_than_its_camera_is_refused_from_its_header(tmp_path, capsys):
    from runtime.cli import main

    image = tmp_path / "floor.png"
    image.write_bytes(png_header(30_000, 30_000) + b"\0" * 64)
    markers = tmp_path / "markers.yaml"
    markers.write_text(MARKERS)
    argv = [
        "calibrate",
        "floor",
        str(OPEN_CAMERA),
        "--markers",
        str(markers),
        "--image",
        str(image),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        f"micad: error: {image}: image is 30000x30000 px, expected 1280x1024 px (the size in "
        f"{OPEN_CAMERA})"
    )
    assert "\n" not in err


def test_micad_localize_refuses_frames_of_another_size_than_the_camera_file(tmp_path, capsys):
    import cv2
    import numpy as np

    file = file_of("frames index", tmp_path)
    file.write_text(valid_text("frames index"))
    cv2.imwrite(str(tmp_path / "frames/cam-1/000000.png"), np.zeros((512, 640), np.uint8))
    message = refused("frames index", file, tmp_path, capsys, named="cam-1/000000.png")
    assert "image is 640x512 px, expected 1280x1024 px (the image_size of" in message
    assert "open/cam-1.yaml" in message


def test_a_board_view_beyond_the_pixel_cap_is_refused_from_its_header(tmp_path, capsys):
    from runtime.cli import main

    image = tmp_path / "view.png"
    image.write_bytes(png_header(30_000, 30_000) + b"\0" * 64)
    out = tmp_path / "cam.yaml"
    argv = ["calibrate", "intrinsics", str(image), "--board", "chessboard:9x6:0.06"]
    assert main([*argv, "--camera", "cam-1", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        f"micad: error: {image}: image is 30000x30000 px, expected 1 to 40 million pixels "
        "(calibration.image_header.MAX_IMAGE_PIXELS)"
    )
    assert not out.exists()
