"""`micad run` takes SIGINT itself, from its first line, whatever its parent left it.

A shell's background job (`micad run ... &`) or `nohup` starts a program with SIGINT ignored;
Python then leaves it ignored. A run started so would ignore an early Ctrl-C or `kill -INT` and
obey a later one, once the executive routes SIGINT to its stop (stop_signals.py). The rule
instead: `take_sigint` installs this module's handler at the start of `micad run`, so SIGINT
always stops the run the same way, exit 130. While the executive drives, its own handler stops
every robot (it puts this one back when it ends); before it (inputs, pre-flight, placement
fixes, run folder, cameras) and after it (the robots stopped), the handler raises
`RunInterrupted`, and nothing has moved or is moving. `sigint_deferred` holds a Ctrl-C back
over a few lines that must not be cut (a new run folder before it names its fleet and rig: its
resume line would drive other robots).
"""

from __future__ import annotations

import contextlib
import signal
import threading


class RunInterrupted(KeyboardInterrupt):
    """SIGINT outside the executive's handling. `run_dir`: the run folder, once it exists (the
    session sets it), so that the command prints the resume line.

    A subclass, not KeyboardInterrupt itself: when exactly KeyboardInterrupt leaves code run
    from a string (the `__init__` that `@dataclass` builds with `exec`, while a module is being
    imported), CPython 3.11 marks it unhandled for good, and a `python -m` program then kills
    itself with SIGINT at exit although the exception was caught (exit -2, not 130)."""

    run_dir = None


def _raise_interrupted(signum, frame) -> None:
    raise RunInterrupted()


def take_sigint() -> None:
    """From now on SIGINT raises `RunInterrupted`, whether it was inherited as default or as
    ignored (main thread only: no other thread can install a handler)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _raise_interrupted)


@contextlib.contextmanager
def sigint_deferred():
    """A SIGINT inside the block raises `RunInterrupted` at its end (when the block ended
    without an exception; one that did raise goes on instead). Only where `take_sigint`'s
    handler is in force."""
    if signal.getsignal(signal.SIGINT) is not _raise_interrupted:
        yield
        return
    received = []
    signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, _raise_interrupted)
    if received:
        raise RunInterrupted()
