"""Worker threads that must be out of OpenCV before the interpreter finalizes.

A thread returning from an OpenCV call after finalization began is ended by CPython with
`pthread_exit`, which OpenCV's Python binding turns into SIGABRT (drivers/camera/video_source.py
has the story). So an object whose worker thread calls OpenCV (a camera's reader, the camera
views' encoder) is registered here before its thread starts, and at exit, before finalizing,
each one still registered is told to finish (`finish_at_exit()`) and waited for.

The wait is on the worker's own `done` event, set as the worker ends, never on `Thread.join`:
in CPython 3.11 a Ctrl-C that interrupts `join` marks a thread stopped that still runs.
"""

from __future__ import annotations

import atexit
import threading
import weakref
from typing import Protocol


class Worker(Protocol):
    def finish_at_exit(self) -> None:
        """Stop the worker and wait (bounded) for its `done` event."""


#: The objects whose worker thread may still run.
_RUNNING: weakref.WeakSet[Worker] = weakref.WeakSet()


def start(owner: Worker, thread: threading.Thread, done: threading.Event) -> None:
    """Start `owner`'s worker `thread`, registered first (a Ctrl-C inside `start`, which waits
    for the thread, leaves it to the exit hook). RuntimeError (no thread started): `done` is
    set, nothing is registered, and the error raised."""
    _RUNNING.add(owner)
    try:
        thread.start()
    except RuntimeError:
        done.set()
        _RUNNING.discard(owner)
        raise


def wait(owner: Worker, done: threading.Event, timeout_s: float | None) -> bool:
    """Wait up to `timeout_s` for `owner`'s worker to end; whether it has (then unregistered)."""
    if not done.wait(timeout_s):
        return False
    _RUNNING.discard(owner)
    return True


@atexit.register
def _finish_running() -> None:
    for owner in list(_RUNNING):
        owner.finish_at_exit()
