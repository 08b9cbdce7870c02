"""Few glibc malloc arenas for a long-running controller process.

glibc gives threads their own malloc arena (up to 8 per core) and keeps what those arenas once
held; a run starts and ends threads (camera readers, the localizer, the views writer, the
simulator). Capped at two from the session's start, glibc's heap stays flat over runs in one
process (26 MB in use, 41 MB of arena over the lab plan run 5 times). Most of the growth once
seen over runs was not glibc's but rerun's (runtime/records/rerun_allocator.py and
blueprint.send_layout), so this cap is a bound on glibc, not the fix of that growth. The threads
that allocate are few and mostly hold the GIL, so two arenas cost no contention worth
measuring. Elsewhere (not glibc) nothing is done.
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
