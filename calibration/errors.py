"""The error type of every calibration file and routine (exit status 2 via the CLI)."""

from __future__ import annotations

from plans.fields import DataFileError


class CalibrationError(DataFileError):
    """A calibration file, image or measurement that cannot be used; one line naming the file,
    the key path (or image) and what was expected."""
