"""`micad demo`: the main job on the simulated default (what `make demo` runs)."""
from __future__ import annotations

import argparse
from importlib.resources import files
from pathlib import Path

from plans.micad import scene_micads
from plans.scene import load_scene
from runtime.commands.micads import draw_micads


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("demo", help="run the demonstration on the shipped example scenes",
                              description="Compute and draw the MICaDs of every shipped example scene.")
    p.add_argument("--out", default="out", help="folder for the pictures (default: out/)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    for path in sorted(Path(str(files("plans") / "scenes")).glob("*.yaml")):
        scene = load_scene(path)
        m = scene_micads(scene)
        png = out / f"micads-{scene.name}.png"
        draw_micads(scene, m).save_png(png)
        print(f"{scene.name:<10} edges {list(m.edges)}  r = {m.radius_m:.5f} m  {m.method:<15} -> {png}")
    return 0
