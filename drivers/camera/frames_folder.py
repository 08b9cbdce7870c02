"""Frames on disk: a folder with `frames.jsonl` (one line per frame) and PNG images beside it.

    {"camera": "cam-1", "t_s": 12.345, "file": "cam-1/000123.png"}

`t_s` is the grab time on the executive's clock (seconds), `file` is relative to the folder.
8-bit images are 8-bit PNGs, 16-bit images 16-bit PNGs (grayscale). The writer makes each PNG
atomically (temp file + rename) and appends its index line only once the PNG exists, flushed, so
a reader of a folder being recorded sees whole frames only. A last line without its newline is a
line still being written and is skipped; any other bad line is an error naming file and line.

The index is read through `plans.fields.read_bounded` (a regular file, at most
`MAX_FILE_BYTES["frames index"]`), each line at most `MAX_LINE_BYTES["frames index"]` before it
is parsed (deep nesting, numbers of thousands of digits); its numbers are range-checked
(`INDEX_BOUNDS`). Images are sized from their headers before they are decoded
(calibration/images.py): `load_frame` refuses one of another size than its camera's.

Frames of different cameras whose t_s differ by less than half a frame period form a frame set
(`frame_sets`): the views the localizer fuses.

A frame written with `pixels` (a mask) keeps only those pixels, the others 0, and its line says
`"pixels": "read"`: a run keeps only what its localizer read (the background sample and the
windows around bright spots), ~25 KB instead of ~600 KB for a noisy 1280 x 1024 frame, and a
replay of those pixels gives the very same blobs (runtime/localization/blobs.py `pixels_read`).
"""

from __future__ import annotations

import json
import math
import os
import threading
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from calibration.images import check_image_size, image_file_size, load_gray
from drivers.camera.frame import Frame
from plans.fields import (
    ID_PATTERN,
    MAX_LINE_BYTES,
    Bounds,
    DataFileError,
    FieldReader,
    read_bounded,
    write_atomic_bytes,
)

FRAMES_INDEX = "frames.jsonl"
_KEYS = ("camera", "t_s", "file")
_OPTIONAL_KEYS = ("index", "set", "pixels")
#: The range of the numbers of an index line: t_s on the executive's clock (monotonic seconds;
#: 1e10 s is three centuries), frame and frame set numbers.
INDEX_BOUNDS = {
    "t_s": Bounds(-1e10, 1e10, "s", "a time on the executive's clock"),
    "index": Bounds(0, 10**12, "", "a frame number"),
    "set": Bounds(0, 10**12, "", "a frame set number"),
}


class FramesError(DataFileError):
    """A frames folder that cannot be read or written; one line naming file (and line)."""


def check_camera_id(camera: str) -> str:
    # the rig's id rule (plans.fields.ID_PATTERN, fullmatch: no trailing newline); ids name folders
    if not isinstance(camera, str) or not ID_PATTERN.fullmatch(camera):
        raise FramesError(
            f"camera id {camera!r}: expected letters, digits, '_' or '-' (it names a folder)"
        )
    return camera


def encode_png(image: np.ndarray, what: str, level: int = 1) -> bytes:
    """A 2-D uint8 or uint16 image as PNG bytes (16-bit PNG for uint16), zlib `level` (1: fast;
    noise does not compress anyway; 9 for a frame mostly of zeros)."""
    if image.ndim != 2 or image.dtype not in (np.uint8, np.uint16):
        raise FramesError(
            f"{what}: expected a 2-D uint8 or uint16 image, got {image.dtype} {image.shape}"
        )
    ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, level])
    if not ok:
        raise FramesError(f"{what}: OpenCV could not encode the image as PNG")
    return buf.tobytes()


class FramesWriter:
    """Appends frames to `folder` (created if missing; an existing index is continued).

    A frame goes to `<camera>/<index:06d>.png`; when that file is already taken (a resumed
    recording restarting its counters) the next free number of that camera is used instead.
    Thread-safe: several grabbers may write into one folder.
    """

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._index = open(self.folder / FRAMES_INDEX, "a", encoding="utf-8")
        except OSError as exc:
            raise FramesError(
                f"{self.folder}: cannot write a frames folder ({exc.strerror})"
            ) from None
        self._lock = threading.Lock()
        self._next: dict[str, int] = {}
        self.count = 0

    def _free_number(self, camera: str, wanted: int) -> int:
        folder = self.folder / camera
        if camera not in self._next:
            taken = [int(p.stem) for p in folder.glob("*.png") if p.stem.isdigit()]
            self._next[camera] = max(taken) + 1 if taken else 0
        n = wanted if wanted >= self._next[camera] else self._next[camera]
        self._next[camera] = n + 1
        return n

    def write(
        self, frame: Frame, *, frame_set: int | None = None, pixels: np.ndarray | None = None
    ) -> Path:
        """Write one frame (PNG, then its index line); returns the PNG's path. `frame_set`
        (optional) names the frame set the frame was used in (a localizer's), so that a replay
        groups exactly those frames, whatever their time stamps. `pixels` (optional, a bool mask
        of the image's shape): only those pixels are kept, the others written as 0."""
        check_camera_id(frame.camera)
        if not math.isfinite(frame.t_s):
            raise FramesError(f"frame of {frame.camera}: t_s {frame.t_s} is not a finite time")
        what = f"frame {frame.index} of {frame.camera}"
        if pixels is None:
            data = encode_png(frame.image, what)
        elif pixels.shape != frame.image.shape:
            raise FramesError(f"{what}: pixel mask {pixels.shape} is not the image's shape")
        else:
            data = encode_png(np.where(pixels, frame.image, 0).astype(frame.image.dtype), what, 9)
        with self._lock:
            if self._index.closed:
                raise FramesError(f"{self.folder}: the frames writer is closed")
            n = self._free_number(frame.camera, max(0, int(frame.index)))
            rel = f"{frame.camera}/{n:06d}.png"
            path = self.folder / rel
            try:
                write_atomic_bytes(path, data)
                record = {"camera": frame.camera, "t_s": float(frame.t_s), "file": rel}
                if frame_set is not None:
                    record["set"] = int(frame_set)
                if pixels is not None:
                    record["pixels"] = "read"
                line = json.dumps(record)
                self._index.write(line + "\n")
                self._index.flush()
            except OSError as exc:
                raise FramesError(f"{path}: cannot write ({exc.strerror})") from None
            self.count += 1
            return path

    def close(self) -> None:
        with self._lock:
            self._index.close()

    def __enter__(self) -> FramesWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_frames_index(folder: str | os.PathLike) -> list[dict[str, Any]]:
    """The validated index lines of a frames folder, in file order:
    [{"camera": str, "t_s": float, "file": str}, ...]. Raises FramesError "FILE: line N: ..."."""
    folder = Path(folder)
    index = folder / FRAMES_INDEX
    if not index.exists() and not index.is_symlink():
        what = "no such folder" if not folder.exists() else f"no {FRAMES_INDEX} in it"
        raise FramesError(f"{folder}: {what}; expected a frames folder")
    lines = read_bounded(index, "frames index", FramesError).split(b"\n")
    torn = lines.pop()  # text after the last newline: a line still being written, or ""
    entries = []
    for n, line in enumerate(lines, start=1):
        if line.strip():
            entries.append(_entry(line, index, n, folder))
    if torn.strip():
        try:
            entries.append(_entry(torn, index, len(lines) + 1, folder))
        except FramesError:
            pass
    return entries


def _entry(raw: bytes, index: Path, n: int, folder: Path) -> dict[str, Any]:
    where = f"{index}: line {n}"
    cap = MAX_LINE_BYTES["frames index"]
    if len(raw) > cap:
        raise FramesError(
            f"{where}: {len(raw)} bytes, longer than an index line may be ({cap} bytes); "
            f"expected one JSON object per line"
        )
    try:
        d = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise FramesError(f"{where}: byte {exc.start}: not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise FramesError(f"{where}: not JSON ({exc.msg})") from None
    except ValueError as exc:  # an integer of more digits than Python converts
        raise FramesError(f"{where}: not JSON we read ({str(exc).split(':')[0]})") from None
    except RecursionError:
        raise FramesError(f"{where}: not JSON we read (nested too deep)") from None
    if not isinstance(d, dict):
        raise FramesError(f"{where}: expected an object with keys {list(_KEYS)}")
    for key in d:
        if key not in _KEYS + _OPTIONAL_KEYS:
            raise FramesError(f"{where}: unknown key {key!r} (allowed: {', '.join(_KEYS)})")
    for key in _KEYS:
        if key not in d:
            raise FramesError(f"{where}: missing key {key!r}")
    r = FieldReader(where, FramesError)
    camera, t_s, file = d["camera"], d["t_s"], d["file"]
    if not isinstance(camera, str) or not ID_PATTERN.fullmatch(camera):
        r.fail("camera", f"expected a camera id, got {camera!r}")
    if isinstance(t_s, bool) or not isinstance(t_s, (int, float)):
        r.fail("t_s", f"expected a finite number of seconds, got {t_s!r}")
    t_s = r.number(t_s, "t_s", bounds=INDEX_BOUNDS["t_s"])
    if (
        not isinstance(file, str)
        or not file
        or Path(file).is_absolute()
        or ".." in Path(file).parts
    ):
        r.fail("file", f"expected a path inside the folder, got {file!r}")
    if not (folder / file).is_file():
        r.fail("file", f"{file} does not exist in {folder}")
    out: dict[str, Any] = {"camera": camera, "t_s": t_s, "file": file}
    if "index" in d:
        out["index"] = r.integer(d["index"], "index", bounds=INDEX_BOUNDS["index"])
    if "set" in d:
        if isinstance(d["set"], bool) or not isinstance(d["set"], int):
            r.fail("set", f"expected an integer (a frame set), got {d['set']!r}")
        out["set"] = r.integer(d["set"], "set", bounds=INDEX_BOUNDS["set"])
    if "pixels" in d:
        if d["pixels"] != "read":
            r.fail(
                "pixels", f'expected "read" (only the pixels a localizer read), got {d["pixels"]!r}'
            )
        out["pixels"] = "read"
    return out


def load_frame(
    folder: str | os.PathLike,
    entry: dict[str, Any],
    expected_size: tuple[int, int] | None = None,
) -> Frame:
    """The frame of an index entry: its image read as 8- or 16-bit grayscale. `expected_size`
    (width, height px: its camera's `image_size`) given, an image of another size is refused
    from its header, before it is decoded."""
    path = Path(folder) / entry["file"]
    image = load_gray(
        path,
        expected_size=expected_size,
        error=FramesError,
        whose=f"the image_size of camera {entry['camera']}",
    )
    index = entry.get("index")
    if index is None:
        stem = Path(entry["file"]).stem
        index = int(stem) if stem.isdigit() else 0
    return Frame(camera=entry["camera"], t_s=entry["t_s"], image=image, index=int(index))


def check_frame_sizes(
    folder: str | os.PathLike,
    entries: list[dict[str, Any]],
    sizes: dict[str, tuple[tuple[int, int], str]],
) -> None:
    """Refuse (FramesError, one line naming the image) a frame whose image is not the size of
    its camera: `sizes` maps camera id -> ((width, height) px, where that size comes from).
    Reads the images' headers only."""
    for e in entries:
        if e["camera"] in sizes:
            size, whose = sizes[e["camera"]]
            path = Path(folder) / e["file"]
            got = image_file_size(path, FramesError)
            check_image_size(got, str(path), expected_size=size, error=FramesError, whose=whose)


def frame_sets(entries: list[dict[str, Any]], period_s: float) -> list[dict[str, dict[str, Any]]]:
    """Group index entries into frame sets, in time order: frames of different cameras whose
    t_s differ by less than `period_s / 2` (every pair in a set). Each set maps camera -> entry;
    a frame no other camera matches is a set of one. Entries that name their set (`set`, as a
    run's RUN_DIR/frames does) are grouped by it instead: the set the localizer used."""
    if not (period_s > 0 and math.isfinite(period_s)):
        raise ValueError(f"period_s {period_s}: expected a positive frame period (s)")
    if entries and all("set" in e for e in entries):
        named: dict[int, dict[str, dict[str, Any]]] = {}
        for e in sorted(entries, key=lambda e: e["t_s"]):
            named.setdefault(e["set"], {})[e["camera"]] = e
        return sorted(named.values(), key=lambda s: min(e["t_s"] for e in s.values()))
    half = 0.5 * period_s
    sets: list[dict[str, dict[str, Any]]] = []
    start_t = -math.inf
    for e in sorted(entries, key=lambda e: e["t_s"]):
        current = sets[-1] if sets else None
        # The set's span from its first frame bounds every pairwise difference.
        if current is not None and e["t_s"] - start_t < half and e["camera"] not in current:
            current[e["camera"]] = e
        else:
            sets.append({e["camera"]: e})
            start_t = e["t_s"]
    return sets
