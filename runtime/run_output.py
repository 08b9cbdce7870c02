"""What `micad run` and `micad demo` print about a run: the progress bar (stderr) and the summary.

The summary is made of `runtime.session.RunOutcome`; nothing here runs anything.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, TextIO

from plans.step_counts import StepCounts
from runtime.records.final_error import format_object_error

if TYPE_CHECKING:
    from runtime.session import RunOutcome


def format_summary(outcome: RunOutcome, *, hints: bool = True) -> str:
    """The summary of `outcome` (a `RunOutcome`) for a person; `hints`: how to review it."""
    s, r = outcome.summary, outcome.result
    lines = [
        wrap_reason(f"state:      {s['state']}: {r.reason}"),
        f"steps:      {StepCounts.from_json(s).progress(s['steps_done'])}"
        + (f" (this session from step {r.first_step})" if r.first_step else ""),
        f"duration:   {s['duration_s']:.1f} s (this session {r.session_s:.1f} s of wall time)",
        f"max disc:   {s['max_disc_radius_m']:.4f} m",
        "loop:       "
        + (
            f"closed, fixes from the cameras of {s['rig']}"
            if s.get("closed_loop") and "rig" in s
            else "closed (a given localizer)"
            if s.get("closed_loop")
            else "open (odometry only)"
        ),
        f"guarantee:  {'held' if s['guarantee_held'] else 'NOT held (--no-guarantee)'} at every "
        f"executed step; smallest slack margin {format_mm(s['smallest_slack_margin_m'])}",
        "fixes:      " + ", ".join(f"{k} {v}" for k, v in s["fixes"].items()),
        f"run folder: {s['run_dir']}",
        f"recording:  {s['rrd']}",
    ]
    error = format_object_error(s.get("sim"))
    if error is not None:
        lines.append(f"simulation: {error}")
    if s["state"] in ("paused", "failed", "canceled"):
        lines.append(resume_line(s["run_dir"]))
    if hints:
        lines.append(f"review:     micad review {s['rrd']}   (viewer: rerun {s['rrd']})")
    return "\n".join(lines)


def resume_line(run_dir) -> str:
    """The summary's line that says how to go on with a run that stopped short."""
    return f"resume:     micad run --resume {run_dir}"


class ProgressBar:
    """`step k/n [#####.....] elapsed 12.3 s ETA 4.5 s` on a terminal (redrawn in place), or a
    line every few seconds into a file or pipe."""

    WIDTH = 24
    EVERY_S = 2.0

    def __init__(self, stream: TextIO):
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self._last_print = -math.inf
        self._shown = False
        self._line = ""

    def update(self, done: int, steps: int, first: int, elapsed_s: float) -> None:
        rate_steps = done - first
        eta = elapsed_s / rate_steps * (steps - done) if rate_steps > 0 else float("nan")
        filled = int(self.WIDTH * done / steps) if steps else self.WIDTH
        eta_text = f"{eta:.1f} s" if math.isfinite(eta) else "?"
        self._line = (
            f"step {done}/{steps} [{'#' * filled}{'.' * (self.WIDTH - filled)}] "
            f"elapsed {elapsed_s:.1f} s ETA {eta_text}"
        )
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r" + self._line)
            self.stream.flush()
            self._shown = True
        elif now - self._last_print >= self.EVERY_S or done == steps:
            self.stream.write(self._line + "\n")
            self.stream.flush()
            self._last_print = now

    def finish(self) -> None:
        if self.tty and self._shown:
            self.stream.write("\n")
            self.stream.flush()


#: The longest line of a reason on screen; longer ones are broken after a "; ".
REASON_WIDTH = 300


def wrap_reason(text: str, width: int = REASON_WIDTH, indent: str = " " * 12) -> str:
    """`text` broken into lines of at most `width` characters after its "; " separators (a
    part longer than that stays whole), continuation lines indented."""
    lines: list[str] = []
    for part in text.split("; "):
        if lines and len(lines[-1]) + 2 + len(part) <= width:
            lines[-1] += "; " + part
        else:
            lines.append(part if not lines else indent + part)
    return "\n".join(lines)


def format_mm(value) -> str:
    """Metres shown in millimetres to the micrometre: slack margins are a few millimetres, or
    a few hundredths of one (a positive margin must not read as 0.00)."""
    return "-" if value is None else f"{value * 1000:.3f} mm"
