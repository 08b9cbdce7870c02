"""Keeps the recent frames of one camera, read on a thread of its own.

    grabber = FrameGrabber(open_camera(...)); grabber.start()
    frame = grabber.frame_after(since_s, timeout_s=0.5)   # first frame taken at or after since_s

A camera that stops delivering is reported once (`failed`, the log, `on_failed`) rather than
waited on: a stall (a read timing out) clears when frames come back, a dead camera (CameraError)
ends the grabber. Sources with `on_demand = True` (the simulated cameras, which render each
frame when it is read) are read only while someone waits in `frame_after`, so an idle run costs
nothing; others are read continuously, as a camera's driver delivers.
"""

from __future__ import annotations

import collections
import logging
import threading
from collections.abc import Callable

from drivers.camera.frame import Frame
from drivers.camera.source import CameraError, CameraSource, CameraTimeout

log = logging.getLogger("micad.camera")


class FrameGrabber:
    """One thread reading `source`; keeps its last `keep` frames; reads time out after
    `read_timeout_s` (a stall). `on_failed(reason)` is called once per failure, on the
    grabber's thread."""

    def __init__(
        self,
        source: CameraSource,
        *,
        keep: int = 8,
        read_timeout_s: float = 1.0,
        on_failed: Callable[[str], None] | None = None,
    ):
        if keep < 1:
            raise ValueError(f"keep {keep}: expected at least 1 frame")
        if not read_timeout_s > 0:
            raise ValueError(f"read_timeout_s {read_timeout_s}: expected a positive timeout (s)")
        self.source = source
        self.camera_id = source.camera_id
        self.read_timeout_s = read_timeout_s
        self.on_demand = bool(getattr(source, "on_demand", False))
        self._on_failed = on_failed
        self._frames: collections.deque[Frame] = collections.deque(maxlen=keep)
        self._cond = threading.Condition()
        self._waiting = 0
        self._failed: str | None = None
        self._dead = False
        self._closed = False
        self._thread: threading.Thread | None = None
        self.frames_read = 0

    def start(self) -> FrameGrabber:
        if self._thread is None:
            self._thread = threading.Thread(
                target=self._run, name=f"grabber-{self.camera_id}", daemon=True
            )
            self._thread.start()
        return self

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self.source.close()
        if self._thread is not None and threading.current_thread() is not self._thread:
            self._thread.join(self.read_timeout_s + 2.0)

    def __enter__(self) -> FrameGrabber:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def failed(self) -> str | None:
        """Why the camera is considered stalled or dead, else None."""
        return self._failed

    @property
    def dead(self) -> bool:
        return self._dead

    def latest(self) -> Frame | None:
        with self._cond:
            return self._frames[-1] if self._frames else None

    def _report(self, reason: str, *, dead: bool) -> None:
        with self._cond:
            first = self._failed is None
            self._failed = reason
        if first:
            log.warning("%s", reason)
            if self._on_failed is not None:
                try:
                    self._on_failed(reason)
                except Exception:  # noqa: BLE001 - a reporting hook must not kill the grabber
                    log.exception("on_failed hook of %s failed", self.camera_id)
        with self._cond:  # waiters on a dead camera wake after it has been reported
            self._dead = self._dead or dead
            self._cond.notify_all()

    def _run(self) -> None:
        while True:
            with self._cond:
                if self.on_demand:
                    self._cond.wait_for(lambda: self._waiting > 0 or self._closed)
                if self._closed:
                    return
            try:
                frame = self.source.read(self.read_timeout_s)
            except CameraTimeout as exc:
                if not self._closed:
                    self._report(f"{exc} (stalled)", dead=False)
                continue
            except CameraError as exc:
                if not self._closed:
                    self._report(f"{exc} (dead)", dead=True)
                return
            with self._cond:
                self._frames.append(frame)
                self.frames_read += 1
                if self._failed is not None and not self._dead:
                    log.info("camera %s delivers frames again", self.camera_id)
                    self._failed = None
                self._cond.notify_all()

    def _first_after(self, t_s: float) -> Frame | None:
        for f in self._frames:
            if f.t_s >= t_s:
                return f
        return None

    def frame_after(self, t_s: float, timeout_s: float) -> Frame | None:
        """The first kept frame with `frame.t_s >= t_s`, waiting at most `timeout_s` for it;
        None on timeout or when the camera is dead."""
        with self._cond:
            self._waiting += 1
            self._cond.notify_all()
            try:
                self._cond.wait_for(
                    lambda: self._first_after(t_s) is not None or self._dead or self._closed,
                    timeout_s,
                )
                return self._first_after(t_s)
            finally:
                self._waiting -= 1
