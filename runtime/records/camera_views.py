"""What the localizer saw, kept for review: camera images in the recording, frames on disk.

`CameraViewLog` follows the run's event stream (runtime/events.py): the localizer publishes
every frame set it processed (`FrameSetLocalized`, every time a fix was asked), and the step
under way comes from `StepStarted`. For every frame set it

- logs each camera's image JPEG-encoded under `cameras/<camera id>/image` with the accepted
  blobs, the rejected ones (strays) and the blobs matched to LEDs, on the step and time of the
  request, and one `localizer/frame_sets` line with the fixes and refusals;
- writes the frames losslessly to `RUN_DIR/frames/` (`frames.jsonl` + PNGs, the frames-folder
  format of `drivers/camera/frames_folder.py`), each line naming its frame set, so that
  `micad localize RIG RUN_DIR/frames` replays exactly the sets the run used, e.g. after a
  better calibration. `keep` chooses which: "all" (every set the localizer used, whatever its
  fix's fate), "fixes" (the sets that gave at least one fix), "none". When the disk's free
  space falls below `LOW_DISK_BYTES` the frames stop (said once, in the log and the recording):
  the journal and the recording, small, keep that room.

`frames_need_bytes` estimates what a run's frames take, for refusing a run the disk cannot hold.

Encoding and writing take tens of milliseconds per frame set; they run on a worker thread so
the executive's loop never waits for them. `close()` drains the queue.
"""

from __future__ import annotations

import logging
import queue
import shutil
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from runtime.localization.led_localizer import FrameSetResult
    from runtime.records.recorder import Recorder

import cv2
import numpy as np

from drivers.camera import opencv_workers
from drivers.camera.frames_folder import FramesWriter
from runtime.events import EventStream, FrameSetLocalized, StepStarted
from runtime.localization.blobs import pixels_read

log = logging.getLogger("micad.camera-views")

#: JPEG quality of the images in the recording, for viewing (the pixels the localizer read are
#: on disk, lossless): a noisy 1280 x 1024 frame takes 17 KB at 60, 58 KB at 85, and the LEDs
#: and overlays look the same.
JPEG_QUALITY = 60
#: At most this many frame sets wait for the worker; past it the oldest views are not recorded
#: (the run never blocks on its own bookkeeping), and the drop is logged.
MAX_QUEUED = 16
#: Which frame sets are written to RUN_DIR/frames (`micad run --keep-frames`).
KEEP_FRAMES = ("all", "fixes", "none")
#: Below this much free disk no more frames are written (the journal and recording need little).
LOW_DISK_BYTES = 200_000_000
#: Bytes per pixel of a frame's read pixels as PNG (measured ~0.02: 24 KB for 1280 x 1024 with
#: a robot or two in view) and of its JPEG in the recording (~0.013), with headroom for crowded
#: or glinting views.
PNG_BYTES_PER_PX = 0.05
JPEG_BYTES_PER_PX = 0.03
#: Frame sets per plan step (measured: 24-40 sets over the open plan's 28 steps): with headroom.
SETS_PER_STEP = 3.0


def frames_need_bytes(steps: int, image_sizes: list[tuple[int, int]], keep: str) -> int:
    """Disk a run of `steps` plan steps takes for its frames (`keep`) and camera views, with
    cameras of `image_sizes` (w, h px), plus the free space it keeps."""
    px = sum(w * h for w, h in image_sizes)
    per_px = JPEG_BYTES_PER_PX + (0.0 if keep == "none" else PNG_BYTES_PER_PX)
    return int(steps * SETS_PER_STEP * px * per_px) + LOW_DISK_BYTES


def check_free_disk(runs_dir: Path, plan, rig, keep: str) -> None:
    """Refuse (UsageError: one line, exit 2, before anything starts) a run of `plan` over the
    cameras of `rig` whose frames `runs_dir`'s disk cannot hold."""
    from runtime.arguments import UsageError

    if keep not in KEEP_FRAMES:
        raise UsageError(f"--keep-frames {keep}: expected one of {', '.join(KEEP_FRAMES)}")
    where = Path(runs_dir).absolute()
    while not where.exists() and where != where.parent:
        where = where.parent
    sizes = [tuple(int(v) for v in c.calibration.image_size) for c in rig.cameras]
    need = frames_need_bytes(len(plan.steps), sizes, keep)
    free = shutil.disk_usage(where).free
    if free < need:
        raise UsageError(
            f"{where}: {free / 1e6:.0f} MB free, but this run needs about {need / 1e6:.0f} MB "
            f"({len(plan.steps)} steps, {len(sizes)} cameras, --keep-frames {keep}); free some "
            "space or keep fewer frames (--keep-frames fixes|none)"
        )


def to_8bit(image: np.ndarray) -> np.ndarray:
    """An 8-bit copy for viewing: 16-bit images scaled so their brightest pixel is white."""
    if image.dtype == np.uint8:
        return image
    top = float(image.max()) if image.size else 0.0
    scale = 255.0 / top if top > 0 else 0.0
    return np.clip(image.astype(np.float32) * scale, 0, 255).astype(np.uint8)


def summarise(result: FrameSetResult) -> dict[str, Any]:
    """Plain values of a `FrameSetResult` for the recording's text log."""
    return {
        "t_s": round(result.t_s, 4),
        "cameras": sorted(result.views),
        "missing": dict(result.missing),
        "refused": list(result.refused),
        "moved": sorted(getattr(result, "moved", {})),
        "fixes": {
            rid: {
                "x_m": round(f.x_m, 5),
                "y_m": round(f.y_m, 5),
                "heading_rad": round(f.heading_rad, 5),
                "bound_m": round(f.bound_m, 5),
                "leds": f.leds_used,
                "cameras": list(f.cameras_used),
            }
            for rid, f in sorted(result.fixes.items())
        },
    }


class CameraViewLog:
    """Records frame sets to `recorder` and writes their frames into `frames_dir`, on the step
    and run time of the fix request (`follow` the run's events for them)."""

    def __init__(self, recorder: Recorder, frames_dir: str | Path, keep: str = "all"):
        if keep not in KEEP_FRAMES:
            raise ValueError(f"keep frames {keep!r}: expected one of {', '.join(KEEP_FRAMES)}")
        self.recorder = recorder
        self.frames_dir = Path(frames_dir)
        self.keep = keep
        self.disk_low = False
        self._step = recorder.step  # until a step begins: where the recorder starts
        self._writer: FramesWriter | None = None
        self._queue: queue.Queue = queue.Queue(maxsize=MAX_QUEUED)
        self._done = threading.Event()  # set by the worker as it ends (not Thread.join: close)
        self._closing = False
        self._thread = threading.Thread(target=self._work, name="camera-views", daemon=True)
        opencv_workers.start(self, self._thread, self._done)
        self.recorded = 0
        self.dropped = 0

    def follow(self, events: EventStream) -> None:
        """Record the frame sets `events` carries, each on the step under way."""
        events.subscribe(self._step_started, StepStarted)
        events.subscribe(lambda e: self(e.result), FrameSetLocalized)

    def _step_started(self, event: StepStarted) -> None:
        self._step = event.step

    def __call__(self, result: FrameSetResult) -> None:
        """One frame set (on the executive's loop): queue it, never wait."""
        item = (result, self.recorder.time_s(), self._step)
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.dropped += 1
            log.warning("camera views: worker behind, frame set at %.3f s not recorded", result.t_s)

    def close(self, timeout_s: float | None = None) -> None:
        """Record what is queued, then stop the worker: wait for its `done` event, not
        `Thread.join` (a Ctrl-C inside a 3.11 join marks a thread ended that is still in
        cv2.imencode; the interpreter finalizing under it aborts the process: the exit hook
        below waits on the event instead, drivers/camera/video_source.py has the story)."""
        if not self._closing:
            self._closing = True
            self._queue.put(None)
        if opencv_workers.wait(self, self._done, timeout_s) and self._writer is not None:
            self._writer.close()

    def finish_at_exit(self) -> None:
        """Before the interpreter finalizes (a run cut short by Ctrl-C): write what is queued
        and end outside OpenCV (drivers/camera/opencv_workers.py)."""
        self.close(timeout_s=EXIT_WAIT_S)

    def _work(self) -> None:
        try:
            while True:
                item = self._queue.get()
                if item is None:
                    return
                try:
                    self._record(*item)
                except Exception:  # bookkeeping must never take the run down
                    log.exception("camera views: could not record a frame set")
        finally:
            self._done.set()

    def _keeps(self, result: FrameSetResult, time_s: float, step: int) -> bool:
        """Whether this set's frames go to disk (once the disk runs low, never again)."""
        if self.keep == "none" or (self.keep == "fixes" and not result.fixes) or self.disk_low:
            return False
        free = shutil.disk_usage(self.frames_dir.parent).free
        if free >= LOW_DISK_BYTES:
            return True
        self.disk_low = True
        text = (
            f"disk low ({free / 1e6:.0f} MB free in {self.frames_dir.parent}): frames are no "
            "longer kept; the journal and recording go on"
        )
        log.warning("camera views: %s", text)
        self.recorder.log_localization({"warning": text}, time_s=time_s, step=step)
        return False

    def _record(self, result: FrameSetResult, time_s: float, step: int) -> None:
        keep = self._keeps(result, time_s, step)
        if self._writer is None and keep:
            self._writer = FramesWriter(self.frames_dir)
        # the set's id: its time in microseconds on the executive's clock (monotonic, shared by
        # the sessions of a resumed run, so their sets never collide in one frames folder)
        set_id = round(result.t_s * 1e6)
        views = sorted(result.views.items())
        # only the pixels the localizer read: a replay gives the same blobs, at ~4 % of the bytes
        read = pixels_read([v.frame.image for _, v in views]) if keep else []
        for k, (camera_id, view) in enumerate(views):
            if keep and self._writer is not None:
                self._writer.write(view.frame, frame_set=set_id, pixels=read[k])
            ok, jpeg = cv2.imencode(
                ".jpg", to_8bit(view.frame.image), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]
            )
            if not ok:
                continue
            accepted = [b for b in view.blobs if b.rejected is None]
            rejected = [b for b in view.blobs if b.rejected is not None]
            leds = [(view.blobs[m.blob_index], m) for m in view.matched]
            self.recorder.log_camera_view(
                camera_id,
                jpeg=jpeg.tobytes(),
                blobs_px=np.array([(b.x_px, b.y_px) for b in accepted], dtype=float),
                rejected_px=np.array([(b.x_px, b.y_px) for b in rejected], dtype=float),
                leds_px=np.array([(b.x_px, b.y_px) for b, _ in leds], dtype=float),
                led_labels=[f"{m.robot_id}:{m.led_index}" for _, m in leds],
                time_s=time_s,
                step=step,
            )
        self.recorder.log_localization(summarise(result), time_s=time_s, step=step)
        self.recorded += 1


#: Longest wait (s) at interpreter exit for the worker to write what is queued.
EXIT_WAIT_S = 10.0
