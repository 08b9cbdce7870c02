"""rerun's native allocator told to give freed memory back to the system at once.

rerun's native library allocates with mimalloc, which by default returns freed pages to the
system only some time later, and only when the thread that owned them allocates again. A run's
recording is written by threads that end with the run (camera readers, the localizer's workers,
the executive's), so what they freed stayed resident: a process running the lab plan five times
kept 140 MB more after the first run than after it, and how much varied from run to run
(`benchmarks/resources.py memory --plan lab --runs 5`: RSS 223 352 369 364 371 MB; with the
pages given back at once 224 229 233 227 231 MB).

mimalloc reads its options from the environment when the library is loaded, so this has to run
before the first `import rerun` of the process; `runtime.records` runs it on its own import,
which comes before any of its modules imports rerun. A value the environment already has is
kept: an operator can still choose another.
"""

from __future__ import annotations

import os
import sys

#: mimalloc's option: milliseconds between freeing pages and giving them back (0: at once)
PURGE_DELAY = "MIMALLOC_PURGE_DELAY"


def give_freed_memory_back() -> bool:
    """Set rerun's allocator to return freed pages at once; False when rerun's library is
    already loaded (too late: its options are read) or the environment chose a value."""
    if "rerun_bindings" in sys.modules or PURGE_DELAY in os.environ:
        return False
    os.environ[PURGE_DELAY] = "0"
    return True
