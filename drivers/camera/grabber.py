"""Keeps the recent frames of one camera, read on a thread of its own.

    grabber = FrameGrabber(open_camera(...)); grabber.start()
    frame = grabber.frame_after(since_s, timeout_s=0.5)   # first frame taken at or after since_s

A camera that stops delivering is reported once (`failed`, the log, `on_failed`) rather than
waited on: a stall (a read timing out, as while a live stream is being reopened) clears when
frames come back, a dead camera (CameraError: a recording's end) ends the grabber. Sources with `on_demand = True` (the simulated cameras, which render each
frame when it is read) are read only while someone waits in `frame_after`, so an idle run costs
nothing; others are read continuously, as a camera's driver delivers.

Given the camera's frame period, a frame stamped off the camera's frame clock (the grid of
period-spaced instants its other kept frames' stamps fall on) is not returned: its stamp does
not say when it was exposed (a frame stamped on arrival after a delay, as the simulated cameras'
`late_prob` fault does, 40 ms late), and a fix "from after a robot stopped" must not come from
an image of it still moving. A frame is judged once, as it arrives, against the stamps kept
with it (it is not used while fewer than `MIN_CLOCK_FRAMES`); a camera whose clock jumps
(restarted) is trusted again once most kept frames are on the new one.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
from collections.abc import Callable

from drivers.camera.errors import CameraError, CameraTimeout
from drivers.camera.frame import Frame
from drivers.camera.source import CameraSource

log = logging.getLogger("micad.camera")

#: A frame stamped more than this share of a frame period off its camera's frame clock is not
#: returned (15 % of 1/15 s: 10 ms, five times the simulated cameras' 2 ms stamp jitter).
CLOCK_TOLERANCE = 0.15
#: Stamps (the frame's own included) needed to judge a frame against the camera's clock.
MIN_CLOCK_FRAMES = 3


def clock_offset_s(t_s: float, stamps, period_s: float) -> float:
    """How far (s) the stamp `t_s` lies off the frame clock of period `period_s` that the
    `stamps` (it among them) keep: the median of their offsets from it, taken modulo the period
    into (-period/2, period/2], negated (robust to a minority of off-clock stamps)."""
    offsets = sorted(math.remainder(s - t_s, period_s) for s in stamps)
    n = len(offsets)
    median = offsets[n // 2] if n % 2 else 0.5 * (offsets[n // 2 - 1] + offsets[n // 2])
    return -median


class FrameGrabber:
    """One thread reading `source`; keeps its last `keep` frames; reads time out after
    `read_timeout_s` (a stall). `on_failed(reason)` is called once per failure, on the
    grabber's thread. `period_s`: the camera's frame period (s); given, frames stamped off the
    camera's frame clock are not returned (`off_clock` counts them)."""

    def __init__(
        self,
        source: CameraSource,
        *,
        keep: int = 8,
        read_timeout_s: float = 1.0,
        on_failed: Callable[[str], None] | None = None,
        period_s: float | None = None,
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
        #: the last `keep` frames, each with whether it may be passed on (its stamp on the clock)
        self._frames: collections.deque[tuple[Frame, bool]] = collections.deque(maxlen=keep)
        self._cond = threading.Condition()
        self._waiting = 0
        self._failed: str | None = None
        self._dead = False
        self._closed = False
        self._thread: threading.Thread | None = None
        self.frames_read = 0
        if period_s is not None and not period_s > 0:
            raise ValueError(f"period_s {period_s}: expected a positive frame period (s)")
        self.period_s = period_s
        self.off_clock = 0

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
                self._frames.append((frame, self._on_clock(frame)))
                self.frames_read += 1
                if self._failed is not None and not self._dead:
                    log.info("camera %s delivers frames again", self.camera_id)
                    self._failed = None
                self._cond.notify_all()

    def _first_after(self, t_s: float) -> Frame | None:
        """The first kept frame stamped at or after `t_s` that may be passed on."""
        for f, usable in self._frames:
            if usable and f.t_s >= t_s:
                return f
        return None

    def _on_clock(self, frame: Frame) -> bool:
        """Whether the arriving `frame` may be passed on: its stamp on the camera's frame clock
        as the kept frames' stamps and its own keep it (called under the lock, before it is
        kept)."""
        if self.period_s is None:
            return True
        stamps = [f.t_s for f, _ in self._frames] + [frame.t_s]
        if len(stamps) < MIN_CLOCK_FRAMES:
            return False
        offset = clock_offset_s(frame.t_s, stamps, self.period_s)
        if abs(offset) <= CLOCK_TOLERANCE * self.period_s:
            return True
        self.off_clock += 1
        log.info(
            "camera %s: frame %d stamped %.1f ms off the camera's frame clock: not used",
            self.camera_id,
            frame.index,
            1000 * offset,
        )
        return False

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
