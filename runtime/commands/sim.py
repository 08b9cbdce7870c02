"""`micad sim SCENE.yaml [--cameras RIG.yaml]`: three simulated Scouts in a physics world (and
the rig's overhead IR cameras as MJPEG streams), until Ctrl-C."""

from __future__ import annotations

import argparse
import dataclasses
import math
import signal
import sys
import threading

from drivers.scout import defaults
from drivers.scout.access import DEFAULT_RESERVE_S, AccessRules
from runtime import arguments

#: The most readers per camera `--camera-readers` may ask for.


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sim",
        help="run three simulated Scouts (Ndirect protocol) in a physics world",
        description="Start the physics world of SCENE with three simulated Scouts placed at the "
        "scene's robots_start (or the MICaD contact positions of the start pose), print "
        "each robot's URL and serve them until Ctrl-C. Robot i listens on BASE_PORT + i.",
    )
    p.add_argument("scene", help="scene file (micad-scene/1)")
    p.add_argument(
        "--listen",
        default="127.0.0.1",
        metavar="ADDR",
        help="address to listen on (default 127.0.0.1; another address exposes the robots)",
    )
    p.add_argument(
        "--base-port",
        type=arguments.within("--base-port"),
        default=defaults.TCP_PORT,
        metavar="PORT",
        help=f"TCP port of robot 0; robot i gets PORT + i (default {defaults.TCP_PORT}; "
        "0 = ephemeral)",
    )
    p.add_argument(
        "--pty", action="store_true", help="serve each robot on a pseudo-terminal instead of TCP"
    )
    p.add_argument(
        "--speed",
        default="1",
        metavar="K",
        help="simulated seconds per wall second (default 1), or 'max' for as fast as possible",
    )
    p.add_argument(
        "--seed",
        type=arguments.seed,
        default=0,
        help="seed of the odometry error model (default 0)",
    )
    p.add_argument("--no-odometry-errors", action="store_true", help="perfect encoders (no drift)")
    p.add_argument(
        "--print-truth",
        type=arguments.within("--print-truth"),
        default=0.0,
        metavar="SECONDS",
        help="print the ground truth every SECONDS of simulated time (default: never)",
    )
    _add_camera_options(p)
    _add_access_options(p)
    p.set_defaults(handler=run)


def _add_camera_options(p: argparse.ArgumentParser) -> None:
    """The simulated overhead cameras: what is served, how, and the faults."""
    p.add_argument(
        "--cameras",
        metavar="RIG.yaml",
        help="also simulate the rig's overhead IR cameras and serve each as an MJPEG stream "
        "over HTTP (on --listen, from --camera-port), printing each camera's URL",
    )
    p.add_argument(
        "--camera-port",
        type=arguments.within("--camera-port"),
        default=8081,
        metavar="PORT",
        help="HTTP port of the camera streams (default 8081; 0 = ephemeral)",
    )
    p.add_argument(
        "--camera-readers",
        type=arguments.within("--camera-readers"),
        default=None,
        metavar="N",
        help="readers each camera stream serves at once (default 8, at most 1000); more get "
        "HTTP 503, and a reader that stops taking frames is dropped",
    )
    p.add_argument(
        "--exact-cameras",
        action="store_true",
        help="simulated cameras exactly as their calibration files say (default: a small "
        "seeded calibration error, ~1 mm / 0.05 deg / 0.05 %% focal, as a real calibration has)",
    )
    p.add_argument(
        "--write-rig",
        metavar="FILE",
        help="with --cameras: write the rig as `micad run --rig FILE` needs it against this "
        "simulator (each camera's source its stream URL, calibrations copied beside FILE)",
    )


def _add_access_options(p: argparse.ArgumentParser) -> None:
    """Who may drive the simulated robots (drivers/scout/access.py)."""
    p.add_argument(
        "--token-file",
        metavar="F",
        help="as scout-bridge --token-file: the robots move only for a controller that proves "
        "the secret in F",
    )
    p.add_argument(
        "--reserve",
        type=arguments.within("--reserve"),
        default=DEFAULT_RESERVE_S,
        metavar="S",
        help=f"keep a robot whose holder's link dropped reserved for it this long "
        f"(default {DEFAULT_RESERVE_S:g} s; 0: free at once)",
    )
    arguments.add_bump_camera(p, where=" (with --cameras)")


def _format_truth(t, names) -> str:
    """One line of ground truth: time, object and each robot (named as the fleet names it),
    x and y in metres, heading in degrees."""
    ox, oy, oth = t.object_pose
    robots = "  ".join(
        f"{name} {x:.3f} {y:.3f} {math.degrees(h):.1f}"
        for name, (x, y, h) in zip(names, t.robot_poses)
    )
    return f"t={t.sim_time_s:.2f}s object {ox:.3f} {oy:.3f} {math.degrees(oth):.1f}  {robots}"


def run(args: argparse.Namespace) -> int:
    from drivers.sim.fleet import Serving, SimulatedFleet
    from plans.scene import load_scene

    scene = load_scene(args.scene)
    speed = arguments.speed_factor(args.speed)
    rig = None
    if args.cameras:
        from calibration.rig import load_rig
        from runtime.closed_loop import check_bumps

        rig = load_rig(args.cameras)  # before anything starts: a bad rig is one line, exit 2
        check_bumps(rig, args.bump_camera)
    elif args.write_rig or args.camera_readers is not None or args.bump_camera:
        option = (
            "--write-rig"
            if args.write_rig
            else "--camera-readers"
            if args.camera_readers is not None
            else "--bump-camera"
        )
        raise arguments.UsageError(f"{option} needs --cameras RIG.yaml (the rig to serve)")
    from drivers.scout.handshake import read_token_file

    secret = read_token_file(args.token_file) if args.token_file else None  # bad: exit 2
    fleet = SimulatedFleet(
        scene,
        speed=speed,
        seed=args.seed,
        odometry_errors=not args.no_odometry_errors,
        serving=Serving(
            "pty" if args.pty else "tcp",
            args.listen,
            args.base_port,
            AccessRules(args.reserve, secret),
        ),
    )
    from runtime.config import default_fleet

    names = default_fleet().ids  # the robots are called what the built-in fleet calls them
    if args.print_truth > 0:
        fleet.on_ground_truth(
            lambda t: print(_format_truth(t, names), flush=True), args.print_truth
        )
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    signal.signal(signal.SIGINT, signal.default_int_handler)  # even when started in the background
    with fleet:
        truth = fleet.ground_truth()
        for i, url in enumerate(fleet.urls):
            x, y, h = truth.robot_poses[i]
            print(
                f"{names[i]}  {url}  at ({x:.3f}, {y:.3f}) heading {math.degrees(h):.1f} deg",
                flush=True,
            )
        server = _serve_cameras(fleet, rig, scene, args) if rig is not None else None
        pace = "as fast as possible" if speed is None else f"x{speed:g} real time"
        try:
            if args.write_rig:
                _write_served_rig(rig, server, scene, args.write_rig)
            print(
                f"scene {scene.name}: simulating {pace}; odometry starts at (0, 0, 0) on each "
                f"robot; Ctrl-C to stop",
                flush=True,
            )
            threading.Event().wait()
        except KeyboardInterrupt:
            print("micad sim: stopped", file=sys.stderr)
        finally:
            if server is not None:
                server.close()
    return 0


def _serve_cameras(fleet, rig, scene, args):
    """Serve the rig's cameras over the running fleet; prints one line per camera."""
    from drivers.sim.ir_camera import DEFAULT_CALIBRATION_ERROR, SimCameraFactory
    from drivers.sim.mjpeg_server import DEFAULT_MAX_READERS, MjpegServer
    from runtime.config import default_fleet

    factory = SimCameraFactory(
        fleet,
        rig,
        scene,
        seed=args.seed,
        calibration_error=None if args.exact_cameras else DEFAULT_CALIBRATION_ERROR,
        bumps=tuple(args.bump_camera),
    )
    readers = DEFAULT_MAX_READERS if args.camera_readers is None else args.camera_readers
    server = MjpegServer(factory, host=args.listen, port=args.camera_port, max_readers=readers)
    server.start()
    names = default_fleet().ids
    ids = ", ".join(
        f"{name} wears the LEDs of {rid}" for name, rid in zip(names, factory.robot_ids)
    )
    for cam in rig.cameras:
        fps = factory.models[cam.id].params.fps
        print(
            f"{cam.id}  {server.url(cam.id)}  (simulated IR camera, {fps:g} fps, "
            f"at most {readers} readers)",
            flush=True,
        )
    print(f"rig {rig.source}: {ids}", flush=True)
    return server


def _write_served_rig(rig, server, scene, path) -> None:
    """Write `rig` with each camera's source the URL `server` streams it on (for `micad run
    --rig`); prints where."""
    from calibration.rig import save_rig

    served = dataclasses.replace(
        rig,
        # the URLs with the server's key: the run's readers always get in, however many
        # others read the streams (drivers/sim/mjpeg_server.py)
        cameras=tuple(
            dataclasses.replace(c, source=server.controller_url(c.id)) for c in rig.cameras
        ),
        scene=scene.name,  # these streams show this scene only
    )
    header = (
        f"# {rig.source} as `micad sim --cameras` serves it (scene {scene.name}): each "
        "camera's source is its stream\n"
    )
    print(f"rig for `micad run --rig`: {save_rig(served, path, header)}", flush=True)
