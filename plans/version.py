"""The installed version of the micad package, as plan files record it and `micad --version`
prints it."""

from __future__ import annotations

import os
import sys


def package_version() -> str:
    """The installed version: read from the name of the `micad-X.Y.Z.dist-info` folder on
    sys.path (importing importlib.metadata alone costs more than the 0.15 s start budget of the
    CLI on a busy machine), else from importlib.metadata, else "0+unknown" (a source tree never
    installed)."""
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for name in names:
            if name.startswith("micad-") and name.endswith(".dist-info"):
                return name[len("micad-") : -len(".dist-info")]
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("micad")
    except PackageNotFoundError:
        return "0+unknown"
