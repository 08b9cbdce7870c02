"""One camera's frames, rendered and encoded once, shared by every reader of its stream.

    broadcast = FrameBroadcast("cam-1", lambda: factory.open("cam-1"), encode, max_readers=8)
    reader = broadcast.join()          # None: `max_readers` readers are already served
    shot = reader.next(timeout_s=5.0)  # the newest frame this reader has not had, or None
    reader.leave()

One thread per camera reads the camera source while at least one reader is joined (an idle
camera renders nothing), encodes each frame once and publishes it. A reader takes the newest
published frame it has not had: one that falls behind skips frames (`Reader.skipped`) and never
holds the camera, the physics or the other readers back; what the broadcast keeps is one frame,
whatever the number of readers. The number of readers is capped, so the work of serving a
camera is bounded however many clients try; a few places beyond the cap can be kept for readers
that claim them (`reserve`: the controller's, drivers/sim/mjpeg_server.py).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass

from drivers.camera.errors import CameraError, CameraTimeout
from drivers.camera.frame import Frame

log = logging.getLogger("micad.sim.mjpeg")

#: How long (s) one read of the camera source may wait before the thread looks again whether
#: anyone is still joined.
SOURCE_READ_S = 1.0


@dataclass(frozen=True)
class Shot:
    """One published frame: `seq` counts publications (1, 2, ...), `index` is the camera's
    frame counter, `t_s` the frame's stamp on the camera's clock, `data` the encoded bytes."""

    seq: int
    index: int
    t_s: float
    data: bytes


class Reader:
    """One joined reader of a `FrameBroadcast` (made by `FrameBroadcast.join`)."""

    def __init__(self, broadcast: FrameBroadcast, last_seq: int, reserved: bool = False):
        self._broadcast = broadcast
        self._last = last_seq
        #: whether it holds one of the places kept for the controller's readers
        self.reserved = reserved
        self._left = False
        self.taken = 0
        #: frames published while this reader was busy with an earlier one (not sent to it)
        self.skipped = 0

    def next(self, timeout_s: float) -> Shot | None:
        """The newest frame published after the last one this reader took, waiting at most
        `timeout_s` for it; None on timeout, or when the camera is closed or dead."""
        b = self._broadcast
        with b._cond:
            b._cond.wait_for(
                lambda: (
                    (b._shot is not None and b._shot.seq > self._last)
                    or b._closed
                    or b.error is not None
                ),
                timeout_s,
            )
            shot = b._shot
            if shot is None or shot.seq <= self._last or b._closed:
                return None
            if self.taken:
                self.skipped += shot.seq - self._last - 1
            self._last = shot.seq
            self.taken += 1
            return shot

    def leave(self) -> None:
        """Free this reader's place (idempotent)."""
        b = self._broadcast
        with b._cond:
            if not self._left:
                self._left = True
                b.readers -= 1
                b.reserved_readers -= self.reserved
                b._cond.notify_all()

    def __enter__(self) -> Reader:
        return self

    def __exit__(self, *exc) -> None:
        self.leave()


class FrameBroadcast:
    """Camera `camera_id` (its source made by `open_source()` at the first join) served to at
    most `max_readers` readers at once, and besides them to at most `reserve` readers that
    claim a reserved place (the controller's: however many others try, a run's own readers and
    their reconnections get in); `encode(frame) -> bytes` runs once per frame."""

    def __init__(
        self,
        camera_id: str,
        open_source: Callable[[], object],
        encode: Callable[[Frame], bytes],
        max_readers: int,
        reserve: int = 0,
    ):
        if max_readers < 1:
            raise ValueError(f"max_readers {max_readers}: expected at least 1 reader")
        if reserve < 0:
            raise ValueError(f"reserve {reserve}: expected 0 or more readers")
        self.camera_id = camera_id
        self.max_readers = int(max_readers)
        self.reserve = int(reserve)
        self._open_source = open_source
        self._encode = encode
        self._source = None
        self._cond = threading.Condition()
        self._shot: Shot | None = None
        self._closed = False
        self._thread: threading.Thread | None = None
        #: readers joined now (of them in reserved places); frames published; readers served
        #: in all and refused (full)
        self.readers = 0
        self.reserved_readers = 0
        self.published = 0
        self.served = 0
        self.refused = 0
        #: why the camera died (its source raised CameraError), else None
        self.error: str | None = None

    def _place(self, reserved: bool) -> bool | None:
        """The place a new reader would get (True: a reserved one, False: an open one), or None
        when there is none (or the broadcast is closed or its camera dead). Lock held."""
        if self._closed or self.error is not None:
            return None
        if reserved and self.reserved_readers < self.reserve:
            return True
        return False if self.readers - self.reserved_readers < self.max_readers else None

    def refuse(self, reserved: bool = False) -> bool:
        """Whether a new reader (claiming a reserved place or not) would be refused now (and if
        so, count it as refused)."""
        with self._cond:
            full = self._place(reserved) is None
            self.refused += full
            return full

    def join(self, reserved: bool = False) -> Reader | None:
        """A new reader of the frames published from now on, or None when the places it may
        take are all held (or the broadcast is closed or its camera dead). A reader claiming a
        reserved place takes an open one when the reserved ones are held."""
        with self._cond:
            place = self._place(reserved)
            if place is None:
                self.refused += 1
                return None
            if self._thread is None:
                self._source = self._open_source()
                self._thread = threading.Thread(
                    target=self._run, name=f"broadcast-{self.camera_id}", daemon=True
                )
                self._thread.start()
            self.readers += 1
            self.reserved_readers += place
            self.served += 1
            self._cond.notify_all()
            return Reader(self, self._shot.seq if self._shot is not None else 0, place)

    def close(self) -> None:
        """Stop rendering, wake every reader (they get None), close the source."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
            thread = self._thread
        if self._source is not None:
            self._source.close()
        if thread is not None and thread is not threading.current_thread():
            thread.join(SOURCE_READ_S + 2.0)

    def _run(self) -> None:
        source = self._source
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self.readers > 0 or self._closed)
                if self._closed:
                    return
            try:
                frame = source.read(SOURCE_READ_S)
                data = self._encode(frame)
            except CameraTimeout:
                continue
            except CameraError as exc:
                with self._cond:
                    if not self._closed:
                        self.error = str(exc)
                        log.warning("%s: %s", self.camera_id, exc)
                    self._cond.notify_all()
                return
            with self._cond:
                self.published += 1
                self._shot = Shot(self.published, frame.index, frame.t_s, data)
                self._cond.notify_all()
