"""`micad cameras preview|record|render`: look through a rig's cameras, record them, or render
a simulated calibration set.

    micad cameras preview RIG.yaml [-o DIR] [--scene SCENE.yaml] [--plan PLAN.yaml]
    micad cameras record RIG.yaml --seconds S -o DIR [--scene SCENE.yaml]
    micad cameras render SCENE.yaml RIG.yaml --calibration-set -o DIR [--seed N] [--views N]

Cameras whose rig source is `sim` need a simulated world: `--scene` starts one here (three
Scouts standing at the scene's starts), or run `micad sim SCENE --cameras RIG.yaml` elsewhere and
put the http URLs it prints in the rig as the sources.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING

from runtime import arguments

if TYPE_CHECKING:  # numpy, OpenCV, shapely load when the command runs (a fast `micad --version`)
    import numpy as np

SIM_HINT = (
    "cameras with source 'sim' need a simulated world: give --scene SCENE.yaml, or run "
    "`micad sim SCENE --cameras RIG.yaml` and use the URLs it prints as the sources"
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "cameras",
        help="preview or record a rig's overhead cameras; render a simulated calibration set",
        description="Work with the overhead IR cameras of a rig file (micad-rig/1). Cameras "
        "whose source is 'sim' are simulated: give --scene to start a simulated world here "
        "(three Scouts standing at the scene's starts), or run `micad sim SCENE --cameras "
        "RIG.yaml` and use the http URLs it prints as the rig's sources.",
    )
    sub = p.add_subparsers(dest="cameras_command", metavar="ACTION", required=True)

    def common(sp):
        sp.add_argument("rig", metavar="RIG.yaml", help="micad-rig/1 file")
        sp.add_argument(
            "--scene",
            metavar="SCENE.yaml",
            help="simulate the world of this scene for 'sim' cameras (and draw it on the map)",
        )
        sp.add_argument(
            "--seed", type=arguments.seed, default=0, help="seed of the simulation (default 0)"
        )
        sp.add_argument(
            "--timeout",
            type=arguments.within("--timeout"),
            default=3.0,
            metavar="S",
            help="give up on a camera that sends no frame for S seconds (default 3)",
        )

    pv = sub.add_parser(
        "preview",
        help="one frame per camera with its bright blobs marked, and a floor map of the rig",
        description="Grab one frame from every camera and write DIR/<camera>.png (the frame, "
        "brightened for the eye, with each detected blob circled: yellow = LED-like, red = "
        "rejected, with why) and DIR/rig-map.png (the scene, each camera's footprint on the "
        "LED plane, their overlaps).",
    )
    common(pv)
    pv.add_argument(
        "-o",
        "--output",
        default="camera-preview",
        metavar="DIR",
        help="output folder (default camera-preview)",
    )
    pv.add_argument(
        "--plan", metavar="PLAN.yaml", help="also mark the plan's robot targets on the map"
    )
    pv.add_argument("--no-frames", action="store_true", help="only draw the floor map")
    pv.set_defaults(handler=run_preview)

    pr = sub.add_parser(
        "record",
        help="record every camera for S seconds into a frames folder",
        description="Read every camera for SECONDS and write a frames folder (DIR/frames.jsonl "
        "and the PNGs beside it) that `micad localize` replays.",
    )
    common(pr)
    pr.add_argument("--seconds", type=arguments.within("--seconds"), required=True, metavar="S")
    pr.add_argument("-o", "--output", required=True, metavar="DIR", help="frames folder to write")
    pr.set_defaults(handler=run_record)

    pn = sub.add_parser(
        "render",
        help="render a simulated calibration set (board views, floor-marker images, survey)",
        description="Render what the calibration routine needs, with no hardware: board views "
        "per camera, an IR image of the floor markers per camera and the markers' survey "
        "(the rig's calibration files are the true cameras). Then run `micad calibrate "
        "intrinsics`, `floor` and `check` on DIR.",
    )
    pn.add_argument("scene", metavar="SCENE.yaml", help="micad-scene/1 file (where markers may go)")
    pn.add_argument("rig", metavar="RIG.yaml", help="micad-rig/1 file")
    pn.add_argument(
        "--calibration-set", action="store_true", required=True, help="render a calibration set"
    )
    pn.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder")
    pn.add_argument("--seed", type=arguments.seed, default=0, help="seed (default 0)")
    pn.add_argument(
        "--views",
        type=arguments.within("--views"),
        default=20,
        help="board views per camera (default 20)",
    )
    pn.set_defaults(handler=run_render)


# ------------------------------------------------------------------------------ cameras


class _World:
    """A simulated world for 'sim' cameras, started only when the rig has some."""

    def __init__(self, rig, scene_path: str | None, seed: int):
        self.rig, self.scene_path, self.seed = rig, scene_path, seed
        self.scene = None
        self.fleet = None
        self.factory = None
        if scene_path:
            from plans.scene import load_scene

            self.scene = load_scene(scene_path)

    def sim(self, stack: ExitStack):
        if self.factory is None:
            from drivers.camera.source import CameraError
            from drivers.sim.fleet import SimulatedFleet
            from drivers.sim.ir_camera import SimCameraFactory

            if self.scene is None:
                raise CameraError(SIM_HINT)
            self.fleet = stack.enter_context(SimulatedFleet(self.scene, seed=self.seed))
            self.factory = SimCameraFactory(self.fleet, self.rig, self.scene, seed=self.seed)
        return self.factory


def _open_all(rig, world: _World, stack: ExitStack) -> list:
    from drivers.camera.source import open_camera

    sources = []
    for cam in rig.cameras:
        sim = world.sim(stack) if cam.source == "sim" else None
        src = open_camera(
            cam.source,
            cam.id,
            clock=time.monotonic,
            settings=cam.settings,
            base_dir=Path(rig.source).parent,
            sim=sim,
        )
        stack.callback(src.close)
        sources.append(src)
    return sources


def _load_rig(path: str):
    from calibration.rig import load_rig

    return load_rig(path)


# ------------------------------------------------------------------------------ preview


def run_preview(args: argparse.Namespace) -> int:
    rig = _load_rig(args.rig)
    world = _World(rig, args.scene, args.seed)
    out = Path(args.output)
    plan = None
    if args.plan:
        from plans.plan import load_plan

        plan = load_plan(args.plan)
    scene = world.scene if world.scene is not None else (plan.scene if plan else None)
    map_path = out / "rig-map.png"
    save_png(draw_rig_map(rig, scene, plan, title=f"rig {Path(args.rig).name}"), map_path)
    print(f"wrote {map_path}")
    if args.no_frames:
        return 0
    with ExitStack() as stack:
        for src in _open_all(rig, world, stack):
            frame = src.read(args.timeout)
            blobs = _blobs(frame.image)
            path = out / f"{src.camera_id}.png"
            save_png(draw_frame(frame, blobs), path)
            good = sum(1 for b in blobs if b.rejected is None)
            print(
                f"{src.camera_id}: {frame.image.shape[1]}x{frame.image.shape[0]} "
                f"{frame.image.dtype}, {good} LED-like blobs, {len(blobs) - good} rejected; "
                f"wrote {path}"
            )
    return 0


def _blobs(image: np.ndarray):
    from runtime.localization.blobs import detect_blobs

    return detect_blobs(image, keep_rejected=True)


def display_image(image: np.ndarray) -> np.ndarray:
    """An IR frame as BGR for the eye: square-root stretch (dim background, LEDs not blown)."""
    import cv2
    import numpy as np

    full = float(np.iinfo(image.dtype).max)
    lut_in = image.astype(np.float32) / full
    gray = np.sqrt(lut_in) * 255.0
    return cv2.cvtColor(gray.astype(np.uint8), cv2.COLOR_GRAY2BGR)


def _banner(
    width_px: int, lines: list[tuple[str, tuple[int, int, int]]], scale: float
) -> np.ndarray:
    """A dark band of text lines, `width_px` wide, to stack above a frame (hiding none of it)."""
    import cv2
    import numpy as np

    font, th = cv2.FONT_HERSHEY_SIMPLEX, max(1, int(round(scale * 2)))
    sizes = [cv2.getTextSize(t, font, scale, th)[0] for t, _ in lines]
    line_h = max(h for _, h in sizes) + int(12 * scale)
    band = np.full((line_h * len(lines) + 12, width_px, 3), 30, np.uint8)
    for k, (t, color) in enumerate(lines):
        cv2.putText(band, t, (10, line_h * (k + 1)), font, scale, color, th, cv2.LINE_AA)
    return band


#: Border round a previewed frame (px: left, top, right, bottom): a blob at the edge keeps its
#: whole circle and label, and the pixel axes have room.
FRAME_BORDER_PX = (56, 16, 16, 48)
#: Pixel ticks along the frame's left and bottom edges, every this many pixels.
FRAME_TICK_PX = 256


def draw_frame(frame, blobs) -> np.ndarray:
    """The frame with accepted blobs circled in the blob colour and rejected ones in the problem
    colour (with why; runtime/records/palette.py), inside a border with pixel axes, under a band
    saying what it is."""
    import cv2
    import numpy as np

    left, top, right, bottom = FRAME_BORDER_PX
    h, w = frame.image.shape
    img = np.full((h + top + bottom, w + left + right, 3), 255, np.uint8)
    img[top : top + h, left : left + w] = display_image(frame.image)
    from runtime.records.drawing import BLOB_COLOR, PROBLEM_COLOR

    font = cv2.FONT_HERSHEY_SIMPLEX
    for k, b in enumerate(blobs):
        c = (left + int(round(b.x_px)), top + int(round(b.y_px)))
        color = BLOB_COLOR if b.rejected is None else PROBLEM_COLOR
        r = max(10, int(round(3 * max(b.sigma_px, 1.0))) + 6)
        cv2.circle(img, c, r, color, 2, cv2.LINE_AA)
        label = str(k) if b.rejected is None else f"{k}: {b.rejected}"
        (tw, th), _ = cv2.getTextSize(label, font, 0.5, 1)
        x = c[0] + r + 3 if c[0] + r + 3 + tw <= left + w else c[0] - r - 3 - tw  # inside the frame
        y = min(max(c[1] + th // 2, top + th + 2), top + h - 3)
        cv2.putText(img, label, (x, y), font, 0.5, color, 1, cv2.LINE_AA)
    ink = (60, 60, 60)
    cv2.rectangle(img, (left - 1, top - 1), (left + w, top + h), ink, 1)
    for x in range(0, w + 1, FRAME_TICK_PX):
        cv2.line(img, (left + x, top + h), (left + x, top + h + 5), ink, 1)
        (tw, th), _ = cv2.getTextSize(str(x), font, 0.4, 1)
        cv2.putText(
            img, str(x), (left + x - tw // 2, top + h + 8 + th), font, 0.4, ink, 1, cv2.LINE_AA
        )
    for y in range(0, h + 1, FRAME_TICK_PX):
        cv2.line(img, (left - 6, top + y), (left - 1, top + y), ink, 1)
        (tw, th), _ = cv2.getTextSize(str(y), font, 0.4, 1)
        cv2.putText(img, str(y), (left - 9 - tw, top + y + th // 2), font, 0.4, ink, 1, cv2.LINE_AA)
    (tw, th), _ = cv2.getTextSize("x (px)", font, 0.4, 1)
    cv2.putText(
        img, "x (px)", (left + w - tw, top + h + 2 * th + 16), font, 0.4, ink, 1, cv2.LINE_AA
    )
    cv2.putText(  # between the first two ticks, clear of their labels
        img, "y (px)", (4, top + FRAME_TICK_PX // 2), font, 0.4, ink, 1, cv2.LINE_AA
    )
    good = sum(1 for b in blobs if b.rejected is None)
    band = _banner(
        img.shape[1],
        [
            (
                f"camera {frame.camera}  frame {frame.index}  t = {frame.t_s:.3f} s  "
                f"({w}x{h} px, {frame.image.dtype})",
                (255, 255, 255),
            ),
            (
                f"{good} LED-like blobs (yellow, numbered), {len(blobs) - good} rejected "
                f"(red, with why); brightness shown square-root stretched",
                (255, 255, 255),
            ),
        ],
        0.7,
    )
    return np.vstack([band, img])


def save_png(image: np.ndarray, path: Path) -> None:
    import cv2

    from plans.fields import write_atomic_bytes
    from runtime.records.drawing import DrawingError

    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise DrawingError(f"{path}: OpenCV could not encode the picture as PNG")
    try:
        write_atomic_bytes(Path(path), buf.tobytes())
    except OSError as exc:
        raise DrawingError(f"{path}: cannot write ({exc.strerror})") from None


def draw_rig_map(rig, scene, plan=None, *, title: str, px_per_m: float = 80.0) -> np.ndarray:
    """The floor plan with each camera's footprint on the LED plane and their overlaps (the
    paper's Fig. 21(a)), the scene and the plan's robot targets in the robots' colours: title,
    axes in metres and a legend, all inside the picture."""
    from shapely.geometry import Polygon as ShapelyPolygon

    from calibration.projection import footprint_on_plane
    from runtime.records import drawing
    from runtime.records.drawing import Canvas, legend_width_px

    feet = [
        ShapelyPolygon(footprint_on_plane(c.calibration, rig.led_height_m)) for c in rig.cameras
    ]
    boxes = [f.bounds for f in feet] + ([scene.workspace] if scene is not None else [])
    bounds = (
        math.floor(min(b[0] for b in boxes)) - 0.5,
        math.floor(min(b[1] for b in boxes)) - 0.5,
        math.ceil(max(b[2] for b in boxes)) + 0.5,
        math.ceil(max(b[3] for b in boxes)) + 0.5,
    )
    overlaps = [
        (rig.cameras[i].id, rig.cameras[j].id, feet[i].intersection(feet[j]))
        for i in range(len(feet))
        for j in range(i + 1, len(feet))
        if feet[i].intersection(feet[j]).area > 0
    ]
    entries = _rig_legend(rig, scene, plan, overlaps)
    canvas = Canvas(
        bounds, px_per_m, margin_px=(70, 56, legend_width_px(entries), 56), scale="px_per_m"
    )
    for x in range(math.ceil(bounds[0]), math.floor(bounds[2]) + 1):  # a grid every metre
        canvas.polyline([(x, bounds[1]), (x, bounds[3])], (235, 235, 235), 1)
    for y in range(math.ceil(bounds[1]), math.floor(bounds[3]) + 1):
        canvas.polyline([(bounds[0], y), (bounds[2], y)], (235, 235, 235), 1)
    for i, foot in enumerate(feet):
        canvas.shape(foot, camera_color(i), fill=True, alpha=0.12)
    for _, _, inter in overlaps:
        canvas.shape(inter, OVERLAP_COLOR, fill=True, alpha=0.25)
    if scene is not None:
        _draw_scene(canvas, scene)
    if plan is not None:
        for step in plan.steps:
            for k, p in enumerate(step.robots):
                canvas.point(p, drawing.ROBOT_COLORS[k % 3], 1.5)
    _draw_cameras(canvas, rig, feet)
    canvas.title(f"{title}: camera footprints on the LED plane (z = {rig.led_height_m:g} m)")
    canvas.axes(1.0)
    canvas.legend(entries)
    return canvas.image


#: Cameras' colours on the floor map (BGR), not those of robots: cam-1 is not scout-1.
CAMERA_COLORS = ((189, 103, 148), (75, 86, 140), (194, 119, 227), (34, 189, 188), (127, 127, 127))
OVERLAP_COLOR = (110, 60, 110)
GOAL_COLOR = (60, 60, 60)


def camera_color(index: int) -> tuple[int, int, int]:
    return CAMERA_COLORS[index % len(CAMERA_COLORS)]


def _rig_legend(rig, scene, plan, overlaps) -> list[tuple[str, tuple[int, int, int], str]]:
    from runtime.records import drawing
    from runtime.robot_names import fleet_robot_ids

    entries = [
        (
            f"{c.id}: {c.calibration.image_size[0]}x{c.calibration.image_size[1]} px, {c.source}",
            camera_color(i),
            "line",
        )
        for i, c in enumerate(rig.cameras)
    ]
    entries.append(("camera centre: id, height above the floor", drawing.BLACK, "dot"))
    entries += [
        (f"overlap {a} / {b}: {inter.area:.1f} m^2", OVERLAP_COLOR, "fill")
        for a, b, inter in overlaps
    ]
    if scene is not None:
        entries += [
            ("obstacle", drawing.OBSTACLE_COLOR, "fill"),
            ("object at start", drawing.OBJECT_COLOR, "fill"),
            ("object at goal", GOAL_COLOR, "line"),
        ]
    if plan is not None:
        entries += [
            (f"{rid}: its targets in the plan", drawing.ROBOT_COLORS[k % 3], "dot")
            for k, rid in enumerate(fleet_robot_ids())
        ]
    return entries


def _draw_scene(canvas, scene) -> None:
    from plans.geometry import to_world
    from runtime.records import drawing

    x0, y0, x1, y1 = scene.workspace
    canvas.polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], drawing.BLACK, 2)
    for o in scene.obstacles:
        canvas.polygon(o.array(), drawing.OBSTACLE_COLOR, fill=True)
    body = scene.object.array()
    canvas.polygon(to_world(scene.start, body), drawing.OBJECT_COLOR, fill=True, alpha=0.8)
    canvas.polygon(to_world(scene.goal, body), GOAL_COLOR, 2)


def _draw_cameras(canvas, rig, feet) -> None:
    """Each footprint's outline, and each camera's centre labelled with its id and height, on a
    white box over everything else."""
    import cv2

    from calibration.projection import camera_centre_m

    font = cv2.FONT_HERSHEY_SIMPLEX
    for i, (cam, foot) in enumerate(zip(rig.cameras, feet)):
        color = camera_color(i)
        canvas.shape(foot.exterior, color, 3)
        c = camera_centre_m(cam.calibration)
        canvas.point(c[:2], color, 6)
        col, row = canvas.to_px([c[:2]])[0]
        text = f"{cam.id}, {c[2]:.2f} m up"
        (tw, th), _ = cv2.getTextSize(text, font, 0.6, 2)
        x, y = int(col) + 10, int(row) - 10
        cv2.rectangle(canvas.image, (x - 3, y - th - 4), (x + tw + 3, y + 5), (255, 255, 255), -1)
        cv2.rectangle(canvas.image, (x - 3, y - th - 4), (x + tw + 3, y + 5), color, 1)
        cv2.putText(canvas.image, text, (x, y), font, 0.6, color, 2, cv2.LINE_AA)


# ------------------------------------------------------------------------------- record


def run_record(args: argparse.Namespace) -> int:
    from drivers.camera.frames_folder import FramesWriter
    from drivers.camera.source import CameraError

    rig = _load_rig(args.rig)
    world = _World(rig, args.scene, args.seed)
    problems: dict[str, str] = {}
    counts: dict[str, int] = {}
    with ExitStack() as stack:
        sources = _open_all(rig, world, stack)
        writer = stack.enter_context(FramesWriter(args.output))
        end = time.monotonic() + args.seconds

        def record(src) -> None:
            counts[src.camera_id] = 0
            while time.monotonic() < end:
                try:
                    writer.write(src.read(args.timeout))
                except CameraError as exc:
                    problems[src.camera_id] = str(exc)
                    print(f"micad cameras record: {exc}", file=sys.stderr, flush=True)
                    return
                counts[src.camera_id] += 1

        threads = [threading.Thread(target=record, args=(s,), daemon=True) for s in sources]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    for cam in rig.cameras:
        n = counts.get(cam.id, 0)
        rate = n / args.seconds
        print(
            f"{cam.id}: {n} frames ({rate:.1f} fps)"
            + (f"; {problems[cam.id]}" if cam.id in problems else "")
        )
    print(f"wrote {args.output}/frames.jsonl")
    return 1 if problems or not all(counts.values()) else 0


# ------------------------------------------------------------------------------- render


def run_render(args: argparse.Namespace) -> int:
    from drivers.sim.calibration_views import render_calibration_set

    rig = _load_rig(args.rig)
    from plans.scene import load_scene

    scene = load_scene(args.scene)
    result = render_calibration_set(scene, rig, Path(args.output), seed=args.seed, views=args.views)
    print(result)
    return 0
