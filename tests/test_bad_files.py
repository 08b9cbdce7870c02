"""Every file format the program reads refuses a wrong file with one line naming the file and
what was wrong, as a `DataFileError` (exit status 2 on the command line), never a traceback.

The corpus is made by mutating a valid file of each kind systematically: broken text (NUL,
bad UTF-8, YAML syntax, deep nesting, duplicate keys), wrong top-level shapes, the wrong kind of
file, an unknown key, and every key of the file (down to three levels) removed where required or
given a value of an impossible type. At least 40 bad files per format.
"""

from __future__ import annotations

import copy
import shutil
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
