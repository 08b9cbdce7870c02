"""The camera package's errors: one line naming the camera and its source; the CLI prints it and
exits with 2."""

from __future__ import annotations


class CameraError(Exception):
    """A camera that cannot be opened, or that died."""


class CameraTimeout(CameraError):
    """No frame arrived within the read timeout (a stalled camera, or a stream being reopened)."""
