"""Progress on stderr that reads well on a terminal and in a log file.

A report starting with "\r" is progress: on a terminal it redraws the current line; into a file
or a pipe it becomes a whole line of its own (a log then holds one line per report, not one long
line of carriage returns). Other reports are whole lines, ending any progress line first.
"""

from __future__ import annotations

from typing import TextIO


class ProgressLine:
    """`say = ProgressLine(sys.stderr)`; `say(text)` for each report, `say.end()` at the end."""

    def __init__(self, stream: TextIO):
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self._open = False  # a progress line is on the terminal and not ended yet

    def __call__(self, text: str) -> None:
        if text.startswith("\r") and self.tty:
            self.stream.write(text)
            self._open = True
        else:
            self._end_open_line()
            self.stream.write(text.lstrip("\r") + "\n")
        self.stream.flush()

    def end(self) -> None:
        """End a progress line left open on the terminal (nothing to do in a log)."""
        self._end_open_line()
        self.stream.flush()

    def _end_open_line(self) -> None:
        if self._open:
            self.stream.write("\n")
            self._open = False
