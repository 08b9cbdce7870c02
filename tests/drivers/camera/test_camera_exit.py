"""VideoSource at interpreter exit (drivers/camera/video_source.py, module doc): a source still
open when the program ends is closed by the exit hook, which waits for its reader to release
the capture before the interpreter finalizes (a reader returning from OpenCV then dies of
SIGABRT), also when a Ctrl-C interrupted the source's close and so CPython 3.11 marked the
reader's thread stopped while it was still inside `release`.

Each case runs in a Python of its own (`EXITING` below) with a stand-in capture whose `release`
says when it ends; a hook registered before the camera module is imported runs after the
module's own (atexit runs hooks last in, first out) and prints what it finds: the reader's
`release` done or not."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]

EXITING = """
import atexit, signal, sys, threading, time

released = threading.Event()
atexit.register(lambda: print("released" if released.is_set() else "still in release"))

import numpy as np
from drivers.camera.video_source import VideoSource

signal.signal(signal.SIGINT, signal.default_int_handler)  # whatever the parent left
interrupt = sys.argv[1] == "interrupted-close"
let_go = threading.Event()


class Capture:
    # one frame, then the reader waits for it to be taken (a file: no frame dropped)
    def grab(self):
        return True

    def retrieve(self):
        return True, np.zeros((4, 4), np.uint8)

    def release(self):
        if interrupt:  # a Ctrl-C reaches the main thread while it waits in close
            signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
            let_go.wait()
        released.set()


source = VideoSource(Capture(), "cam-1", live=False, clock=time.monotonic, where="cam-1")
if interrupt:
    atexit.register(let_go.set)  # runs first: the reader ends only once the exit has begun
    try:
        source.close(join_timeout_s=60.0)
    except KeyboardInterrupt:
        pass
    else:
        sys.exit("close was not interrupted")
"""


def _exit_report(tmp_path: Path, case: str) -> str:
    script = tmp_path / "exiting.py"
    script.write_text(EXITING)
    done = subprocess.run(
        [sys.executable, str(script), case],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


@pytest.mark.timeout(120)
def test_a_camera_source_left_open_is_released_by_its_reader_before_the_interpreter_finalizes(
    tmp_path,
):
    assert _exit_report(tmp_path, "left-open") == "released"


@pytest.mark.timeout(120)
def test_a_ctrl_c_during_a_camera_close_still_has_the_exit_wait_for_its_reader_to_release(
    tmp_path,
):
    assert _exit_report(tmp_path, "interrupted-close") == "released"
