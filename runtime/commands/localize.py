"""`micad localize RIG.yaml FRAMES_DIR [--json]`: replay a frames folder through the localizer.

The folder is what `micad cameras record` or a run writes (`frames.jsonl` + PNG images).
Frames of different cameras closer in time than half a frame period (the rig cameras'
`settings.fps`, or `--fps`) form one frame set; each set is localized on its own, so a run can
be re-localized after a better calibration.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path

from runtime import arguments


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "localize",
        help="replay a frames folder through the IR-LED localizer",
        description="Localize the robots in every frame set of a frames folder (frames.jsonl + "
        "images) with the rig's calibrations and LED patterns. One fix per robot found per frame "
        "set; robots not found are absent. Exit 2 on an unreadable rig or frames folder, or "
        "images of another size than their camera's image_size.",
    )
    p.add_argument("rig", metavar="RIG.yaml", help="a micad-rig/1 file (cameras with poses)")
    p.add_argument("frames", metavar="FRAMES_DIR", help="a frames folder (frames.jsonl)")
    p.add_argument(
        "--fps", type=arguments.within("--fps"), help="frame rate for grouping (default: the rig's)"
    )
    p.add_argument(
        "--json",
        action="store_true",
        help='print one JSON list [{"t_s", "robot", "x_m", "y_m", "heading_rad", "bound_m", '
        '"leds", "cameras"}]',
    )
    p.set_defaults(handler=run)


def localize_folder(
    rig_path: str | Path,
    folder: str | Path,
    fps: float | None = None,
    report: Callable[[str], None] = lambda line: None,
) -> list[dict]:
    """The fixes of every frame set of a frames folder, in time order (plain values); a camera
    found moved is `report`ed once, in the line a run prints."""
    from calibration.rig import load_rig
    from drivers.camera.frames_folder import (
        FramesError,
        check_frame_sizes,
        frame_sets,
        load_frame,
        read_frames_index,
    )
    from runtime.localization.camera_health import CameraHealth
    from runtime.localization.led_localizer import (
        DEFAULT_LOCALIZER,
        localize_frame_set,
        rig_frame_period_s,
        still,
    )

    rig = load_rig(rig_path, require_pose=True)
    folder = Path(folder)
    if not folder.is_dir():
        raise FramesError(f"{folder}: not a frames folder (no such directory)")
    entries = read_frames_index(folder)
    if fps is not None and not (fps > 0 and math.isfinite(fps)):
        raise FramesError(f"--fps {fps}: expected a positive frame rate")
    period = 1.0 / fps if fps else rig_frame_period_s(rig)
    known = {c.id for c in rig.cameras}
    sizes = {
        c.id: (c.calibration.image_size, f"the image_size of {c.calibration_path}")
        for c in rig.cameras
    }
    check_frame_sizes(folder, entries, sizes)  # every image, before any is localized
    out = []
    health = CameraHealth()  # a camera found moved stays moved, as in the run
    # a run's frames (each naming its set) show robots that had stopped, as the run took them
    params = still(DEFAULT_LOCALIZER) if all("set" in e for e in entries) else DEFAULT_LOCALIZER
    for group in frame_sets(entries, period):
        unknown = sorted(set(group) - known)
        if unknown:
            raise FramesError(
                f"{folder / 'frames.jsonl'}: camera {unknown[0]!r} is not in the rig "
                f"{rig.source} (it has {sorted(known)})"
            )
        frames = {cid: load_frame(folder, e, sizes[cid][0]) for cid, e in group.items()}
        result = localize_frame_set(rig, frames, params, health)
        for why in result.newly_moved.values():
            report(why)
        for rid in sorted(result.fixes):
            f = result.fixes[rid]
            out.append(
                {
                    "t_s": f.time_s,
                    "robot": rid,
                    "x_m": f.x_m,
                    "y_m": f.y_m,
                    "heading_rad": f.heading_rad,
                    "bound_m": f.bound_m,
                    "leds": f.leds_used,
                    "cameras": list(f.cameras_used),
                }
            )
    return out


def run(args: argparse.Namespace) -> int:
    fixes = localize_folder(
        args.rig, args.frames, args.fps, report=lambda line: print(line, file=sys.stderr)
    )
    if args.json:
        print(json.dumps(fixes))
        return 0
    print(
        f"{'t_s':>10} {'robot':<10} {'x_m':>9} {'y_m':>9} {'heading_deg':>11} {'bound_mm':>9} {'leds':>4}  cameras"
    )
    for f in fixes:
        print(
            f"{f['t_s']:>10.3f} {f['robot']:<10} {f['x_m']:>9.4f} {f['y_m']:>9.4f} "
            f"{math.degrees(f['heading_rad']):>11.3f} {1e3 * f['bound_m']:>9.3f} {f['leds']:>4}  "
            f"{','.join(f['cameras'])}"
        )
    robots = sorted({f["robot"] for f in fixes})
    print(f"{len(fixes)} fixes of {len(robots)} robots ({', '.join(robots) or 'none'})")
    return 0
