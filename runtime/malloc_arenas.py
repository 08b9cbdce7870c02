"""Few glibc malloc arenas for a long-running controller process.

glibc gives threads their own malloc arena (up to 8 per core) and keeps what those arenas once
held: a run starts and ends threads (camera readers, the localizer, the views writer, the
simulator), and over runs in one process the freed memory of ever more arenas stays resident
(the open plan 8 times in one process, `benchmarks/resources.py memory --plan open --runs 8`:
+76 MB after the first run with glibc's default, +57 MB with two arenas set at the session's
start; +19 MB over 6 runs with MALLOC_ARENA_MAX=2 from the process's start). The threads that allocate are few and mostly hold
the GIL, so two arenas cost no contention worth measuring. Elsewhere (not glibc) nothing is
done.
"""

from __future__ import annotations

import ctypes
import sys

#: glibc's mallopt parameter M_ARENA_MAX (malloc.h).
_M_ARENA_MAX = -8
#: The arenas a micad process keeps.
ARENAS = 2


def few_malloc_arenas(arenas: int = ARENAS) -> bool:
    """Cap glibc's malloc arenas at `arenas` (new threads share them); whether it was done."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        return bool(ctypes.CDLL(None).mallopt(_M_ARENA_MAX, int(arenas)))
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
