"""A camera read through OpenCV's `cv2.VideoCapture`: a device, a URL or a video file.

`VideoCapture.read` blocks (a stalled USB camera, an IP camera that stops sending), so one
reader thread per camera grabs, stamps and converts frames, and `read(timeout_s)` waits on a
condition with a timeout. Each frame is stamped on the given clock right after `grab()` returns
(before decoding), i.e. when the frame reached this computer.

Live sources (devices, URLs) keep only the newest frame: a slow reader gets the latest view,
never a stale backlog. A video file is read without dropping a frame (the thread waits until the
previous frame is taken), as fast as the caller reads; its end is a CameraError.

A live stream that ends or fails after it was opened (an IP camera rebooting, a server
restarted, a cable pulled) is reopened by the reader thread with backoff (`REOPEN_FIRST_S`
doubling up to `REOPEN_MAX_S`, each try bounded by the open timeout) for as long as the source
is open: meanwhile `read` times out (CameraTimeout, saying the stream is being reopened), and
once it is open again frames flow as before (`reopened` counts the times).

At interpreter exit every source still open is closed and waited for (the `atexit` hook of
drivers/camera/opencv_workers.py, which runs before the interpreter starts finalizing): a
reader thread returning from OpenCV (`grab`, `retrieve`, `release`) after finalization began
would be ended by CPython with `pthread_exit`, whose forced unwinding OpenCV's Python binding
either catches (`catch (...)`) without rethrowing ("FATAL: exception not rethrown") or meets in
the destructor that takes the GIL back, which may not throw ("terminate called without an
active exception"): SIGABRT either way. A source left open by a KeyboardInterrupt between
being opened and being handed to its owner is one way to get there; a close whose wait timed
out is another.

The wait is on the reader's own `done` event, set once the reader has released its capture,
never on `Thread.join`: in CPython 3.11 a KeyboardInterrupt (a Ctrl-C) that interrupts
`join` marks the thread stopped although it still runs (bpo-45274's handler releases the lock
the running thread holds), after which every later `join` and `is_alive` say it is gone. A
Ctrl-C while a source was being closed would thus let the exit hook pass a reader still inside
`release`.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from drivers.camera import opencv_workers
from drivers.camera.errors import CameraError, CameraTimeout
from drivers.camera.frame import Clock, Frame

#: Rig `settings` keys -> (CAP_PROP, conversion). exposure_us goes to CAP_PROP_EXPOSURE in the
#: V4L2 unit (100 us, `exposure_time_absolute`) after switching auto exposure off (V4L2: 1 = manual).
SETTINGS: dict[str, tuple[int, Any]] = {
    "fps": (cv2.CAP_PROP_FPS, float),
    "width": (cv2.CAP_PROP_FRAME_WIDTH, float),
    "height": (cv2.CAP_PROP_FRAME_HEIGHT, float),
    "exposure_us": (cv2.CAP_PROP_EXPOSURE, lambda us: float(us) / 100.0),
    "gain": (cv2.CAP_PROP_GAIN, float),
    "brightness": (cv2.CAP_PROP_BRIGHTNESS, float),
    "contrast": (cv2.CAP_PROP_CONTRAST, float),
    "buffer_size": (cv2.CAP_PROP_BUFFERSIZE, float),
    "fourcc": (cv2.CAP_PROP_FOURCC, lambda s: float(cv2.VideoWriter_fourcc(*str(s)[:4]))),
}
MANUAL_EXPOSURE_V4L2 = 1.0
#: The first wait (s) before reopening a live stream that ended; doubled per failed try up to
#: REOPEN_MAX_S.
REOPEN_FIRST_S = 0.25
REOPEN_MAX_S = 2.0

log = logging.getLogger("micad.camera")
#: Not a CAP_PROP: seconds from exposure to arrival (an IP camera's encode and transfer, measured
#: e.g. with benchmarks/cameras.py), subtracted from every grab stamp.
LATENCY_SETTING = "latency_s"

#: How long the exit hook waits (beyond the open timeout, which bounds a grab and a reopen try)
#: for each reader still running to leave OpenCV.
EXIT_JOIN_MARGIN_S = 1.0

# ffmpeg prints every refused connection on stderr; the CameraError says it in one line instead.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")


def to_gray(image: np.ndarray) -> np.ndarray:
    """A frame as 2-D grayscale (uint8 or uint16), whatever the backend delivered."""
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    elif image.ndim == 3:
        image = cv2.cvtColor(
            image, cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        )
    if image.dtype not in (np.uint8, np.uint16):
        image = np.clip(image, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(image)


def apply_settings(cap: cv2.VideoCapture, settings: dict[str, Any], where: str) -> tuple[str, ...]:
    """Set each setting through CAP_PROP_*; returns the names the backend refused."""
    refused = []
    for key, value in settings.items():
        if key == LATENCY_SETTING:
            continue
        if key not in SETTINGS:
            known = ", ".join([*SETTINGS, LATENCY_SETTING])
            raise CameraError(f"{where}: settings.{key}: unknown (known: {known})")
        prop, convert = SETTINGS[key]
        try:
            v = convert(value)
        except (TypeError, ValueError):
            raise CameraError(f"{where}: settings.{key}: cannot use {value!r}") from None
        if key == "exposure_us":
            cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, MANUAL_EXPOSURE_V4L2)
        if not cap.set(prop, v):
            refused.append(key)
    return tuple(refused)


class VideoSource:
    """One `cv2.VideoCapture` with its reader thread; see the module doc. Use `open`."""

    def __init__(
        self,
        cap: cv2.VideoCapture,
        camera_id: str,
        *,
        live: bool,
        clock: Clock,
        where: str,
        latency_s: float = 0.0,
        reopen: Callable[[], cv2.VideoCapture | None] | None = None,
        blocking_s: float = 5.0,
    ):
        self.camera_id = camera_id
        #: the longest one OpenCV call of the reader may block (a grab, a reopen try)
        self.blocking_s = float(blocking_s)
        self.where = where
        self.live = live
        self.refused_settings: tuple[str, ...] = ()
        self.latency_s = float(latency_s)
        #: times the live stream was reopened after it ended; why it is down now (else None)
        self.reopened = 0
        self.lost: str | None = None
        self._reopen = reopen if live else None
        self._cap = cap
        self._clock = clock
        self._cond = threading.Condition()
        self._frame: Frame | None = None
        self._error: CameraError | None = None
        self._closed = False
        self._count = 0
        #: set by the reader as it ends, its capture released: nothing of OpenCV runs on it after
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"camera-{camera_id}", daemon=True)
        opencv_workers.start(self, self._thread, self._done)

    @classmethod
    def open(
        cls,
        target: int | str | Path,
        camera_id: str,
        *,
        kind: str,
        clock: Clock,
        settings: dict[str, Any],
        open_timeout_s: float,
        description: str,
    ) -> VideoSource:
        where = f"camera {camera_id} ({description})"
        ms = int(max(1.0, open_timeout_s * 1000.0))
        cap = cls._capture(target, kind, ms)
        if not cap.isOpened():
            cap.release()
            raise CameraError(f"{where}: cannot be opened (OpenCV VideoCapture failed)")
        try:
            refused = apply_settings(cap, settings, where)
        except CameraError:
            cap.release()
            raise
        latency = settings.get(LATENCY_SETTING, 0.0)
        if (
            isinstance(latency, bool)
            or not isinstance(latency, (int, float))
            or not 0 <= latency < 10
        ):
            cap.release()
            raise CameraError(f"{where}: settings.{LATENCY_SETTING}: expected seconds in [0, 10)")

        def reopen() -> cv2.VideoCapture | None:
            again = cls._capture(target, kind, ms)
            if not again.isOpened():
                again.release()
                return None
            apply_settings(again, settings, where)
            return again

        source = cls(
            cap,
            camera_id,
            live=kind != "video",
            clock=clock,
            where=where,
            latency_s=latency,
            reopen=reopen,
            blocking_s=open_timeout_s,
        )
        source.refused_settings = refused
        return source

    @staticmethod
    def _capture(target: int | str | Path, kind: str, timeout_ms: int) -> cv2.VideoCapture:
        level = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)  # no WARN on failure
        try:
            return VideoSource._open_capture(target, kind, timeout_ms)
        finally:
            cv2.utils.logging.setLogLevel(level)

    @staticmethod
    def _open_capture(target: int | str | Path, kind: str, timeout_ms: int) -> cv2.VideoCapture:
        if kind == "url":
            # ffmpeg's own timeouts keep opening and reading a dead URL bounded.
            params = [
                cv2.CAP_PROP_OPEN_TIMEOUT_MSEC,
                timeout_ms,
                cv2.CAP_PROP_READ_TIMEOUT_MSEC,
                timeout_ms,
            ]
            return cv2.VideoCapture(str(target), cv2.CAP_FFMPEG, params)
        if kind == "video":
            return cv2.VideoCapture(str(target), cv2.CAP_FFMPEG)
        return cv2.VideoCapture(target if isinstance(target, int) else str(target))

    def _run(self) -> None:
        cap, error = self._cap, None
        try:
            while True:
                with self._cond:
                    if not self.live:  # a file: never drop a frame
                        self._cond.wait_for(lambda: self._frame is None or self._closed)
                    if self._closed:
                        break
                ok = cap.grab()
                t_s = self._clock() - self.latency_s
                if ok:
                    ok, image = cap.retrieve()
                if not ok or image is None:
                    what = (
                        f"end of the video after {self._count} frames"
                        if not self.live
                        else f"the stream ended after {self._count} frames"
                    )
                    if self._reopen is None:
                        error = CameraError(f"{self.where}: {what}")
                        break
                    cap.release()
                    cap = self._reopened(what)
                    if cap is None:
                        break  # closed meanwhile
                    continue
                frame = Frame(self.camera_id, t_s, to_gray(image), self._count)
                with self._cond:
                    self._frame = frame
                    self._count += 1
                    self._cond.notify_all()
        except Exception as exc:  # noqa: BLE001 - an OpenCV failure becomes a dead camera
            error = CameraError(f"{self.where}: {type(exc).__name__}: {exc}".splitlines()[0])
        finally:
            if cap is not None:
                cap.release()
            with self._cond:
                self._error = error or CameraError(f"{self.where}: closed")
                self._cond.notify_all()
            self._done.set()

    def _reopened(self, why: str) -> cv2.VideoCapture | None:
        """The live stream opened again after `why`, trying with backoff until it opens; None
        when the source is closed first."""
        with self._cond:
            self.lost = why
        log.info("%s: %s; reopening it", self.where, why)  # the grabber reports the stall
        wait_s, tries = REOPEN_FIRST_S, 0
        while True:
            with self._cond:
                if self._cond.wait_for(lambda: self._closed, wait_s):
                    return None
            tries += 1
            try:
                cap = self._reopen()
            except CameraError:
                cap = None
            if cap is not None:
                with self._cond:
                    self.lost = None
                    self.reopened += 1
                log.info("%s: stream reopened (after %d tries)", self.where, tries)
                self._cap = cap
                return cap
            wait_s = min(2.0 * wait_s, REOPEN_MAX_S)

    def read(self, timeout_s: float) -> Frame:
        with self._cond:
            self._cond.wait_for(
                lambda: self._frame is not None or self._error is not None or self._closed,
                timeout_s,
            )
            if self._frame is not None:
                frame, self._frame = self._frame, None
                self._cond.notify_all()
                return frame
            if self._error is not None:
                raise self._error
            if self._closed:
                raise CameraError(f"{self.where}: closed")
            if self.lost is not None:
                raise CameraTimeout(
                    f"{self.where}: no frame within {timeout_s:g} s ({self.lost}; reopening it)"
                )
            raise CameraTimeout(f"{self.where}: no frame within {timeout_s:g} s")

    def close(self, join_timeout_s: float = 2.0) -> None:
        """Stop the reader and wait up to `join_timeout_s` for it to end (its `done` event, not
        `Thread.join`: module doc); the capture is released by the reader thread itself (never
        while it is inside a blocking grab). A grab stuck in the driver is left to its daemon
        thread (and to the exit hook)."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        own = threading.current_thread() is self._thread
        opencv_workers.wait(self, self._done, 0.0 if own else join_timeout_s)

    def finish_at_exit(self) -> None:
        """Close, waiting for the reader to leave OpenCV (drivers/camera/opencv_workers.py)."""
        self.close(join_timeout_s=self.blocking_s + EXIT_JOIN_MARGIN_S)

    def __enter__(self) -> VideoSource:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
