"""OMPL runs seeded before any of its random numbers exist: each solve in a forked child process.

OMPL draws the seed of every random generator it creates (samplers, simplifier, nearest
neighbour pivots) from one process-wide seed generator; `ompl.util.RNG.setSeed` is only
deterministic when it comes before the first generator is created (later it prints "Random
number generation already started"). So the planning process itself never creates an OMPL
generator: `run_seeded(fn, seed)` forks, the child sets the seed as the first OMPL call of its
life, runs `fn` (which builds and solves the OMPL problem) and sends back its plain result
(numpy arrays, no OMPL objects) or its exception. The same seed therefore gives the same
samples in every call, in one process or many, whatever ran before.

Forking keeps the parent's prepared geometry (no pickling of checkers or scenes) and costs a
few milliseconds. Where `os.fork` does not exist the function runs in-process, seeding OMPL
once per process (then only the first solve of a process is reproducible; documented, not
used on Linux).
"""

from __future__ import annotations

import os
import pickle
import signal
import struct
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

#: OMPL ignores seed 0, so OMPL's seed is ours + 1.
SEED_OFFSET = 1
_in_process_seeded = False


def ompl_seed(seed: int) -> int:
    """The value handed to ompl.util.RNG.setSeed for a planner seed (OMPL rejects 0)."""
    if not (isinstance(seed, int) and 0 <= seed < 2**32 - 1):
        raise ValueError(f"seed must be an integer in [0, 2^32 - 2], got {seed!r}")
    return seed + SEED_OFFSET


def _seed_this_process(seed: int) -> None:
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)  # OMPL's info lines are noise; warnings and errors still show
    ou.RNG.setSeed(ompl_seed(seed))


def run_seeded(fn: Callable[[], T], seed: int) -> T:
    """fn() with OMPL seeded by `seed` before any OMPL random generator exists (see module doc).
    Returns fn's result or raises its exception; fn must return picklable plain data."""
    ompl_seed(seed)  # validate before forking
    if not hasattr(os, "fork"):
        return _run_in_process(fn, seed)
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # child: never returns into the caller's stack
        status = 0
        try:
            os.close(read_fd)
            # stdout carries results (`micad plan --json`): whatever OMPL's C++ side prints in
            # the child goes to stderr instead, at any log level.
            os.dup2(2, 1)
            try:
                _seed_this_process(seed)
                payload = (True, fn())
            except BaseException as exc:  # noqa: BLE001 - handed to the parent as it is
                payload = (False, exc)
            try:
                data = pickle.dumps(payload)
            except Exception as exc:  # noqa: BLE001 - an unpicklable result is a bug to report
                data = pickle.dumps(
                    (False, RuntimeError(f"OMPL child result not picklable: {exc}"))
                )
            with os.fdopen(write_fd, "wb") as out:
                out.write(struct.pack("<Q", len(data)))
                out.write(data)
        except BaseException:  # noqa: BLE001 - the parent reports the missing answer
            status = 1
        finally:
            os._exit(status)  # no atexit handlers, no nanobind leak report, no pytest teardown
    os.close(write_fd)
    try:
        with os.fdopen(read_fd, "rb") as inp:
            data = inp.read()
    except BaseException:  # interrupted (Ctrl-C): do not leave the child planning on
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        raise
    _, status = os.waitpid(pid, 0)
    if len(data) < 8:
        raise RuntimeError(f"OMPL child process {pid} died without an answer (status {status})")
    (n,) = struct.unpack("<Q", data[:8])
    ok, value = pickle.loads(data[8 : 8 + n])
    if ok:
        return value
    raise value


def _run_in_process(fn: Callable[[], T], seed: int) -> T:
    global _in_process_seeded
    if not _in_process_seeded:
        _seed_this_process(seed)
        _in_process_seeded = True
    return fn()
