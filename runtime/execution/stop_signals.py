"""Ctrl-C and SIGTERM stop a run: while it runs on the main thread, both call the executive's
`interrupt`, which starts the stop at once, before the supervisor has unwound."""

from __future__ import annotations

import asyncio
import signal
import threading
from collections.abc import Callable

SIGNAL_NAMES = {signal.SIGINT: "SIGINT (Ctrl-C)", signal.SIGTERM: "SIGTERM"}


def install_stop_signals(
    loop: asyncio.AbstractEventLoop, interrupt: Callable[[int], None]
) -> list[Callable[[], None]]:
    """Route SIGINT and SIGTERM to `interrupt(signum)` on `loop`; returns the calls that put the
    previous handlers back (none off the main thread, where signals cannot be handled)."""
    if threading.current_thread() is not threading.main_thread():
        return []
    undo = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous = signal.getsignal(sig)
        loop.add_signal_handler(sig, interrupt, sig)

        def restore(sig=sig, previous=previous):
            loop.remove_signal_handler(sig)
            signal.signal(sig, previous if previous is not None else signal.SIG_DFL)

        undo.append(restore)
    return undo
