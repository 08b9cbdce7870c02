"""What streaming a run to the web viewer (`micad run --serve-web`) costs the executive.

The same simulated closed-loop run (plans/examples/open.yaml, 28 steps, the simulator as fast as
it goes) is made without and with a live stream to a served viewer (runtime/records/web_viewer.py;
no browser attached: the proxy buffers for late viewers, as when nobody watches yet). Measured
per step, on the executive's thread: the time spent inside the recorder (every log call and
flush: what the run waits for), and the step's wall time. Printed: median and p90 of each, with
and without the stream, and the difference.

Run: .venv/bin/python benchmarks/live_view.py [--rounds N]   (default 2 rounds of each: ~3 min
on a loaded machine; the wall times are noisy there, the recorder times much less)
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from runtime.records import recorder as recorder_module  # noqa: E402
from runtime.records.web_viewer import WebViewer  # noqa: E402
from runtime.session import RunHooks, RunRequest, SimSettings, run_plan  # noqa: E402

PLAN = ROOT / "plans" / "examples" / "open.yaml"
#: The recorder's leaf calls: every log and flush goes through one of them, none calls another.
LEAVES = ("_log", "_log_static", "flush", "_send_blueprint")


class RecorderClock:
    """Seconds spent in the recorder's leaf calls on the main (executive) thread, by step."""

    def __init__(self) -> None:
        self.by_step: dict[int, float] = defaultdict(float)
        self.flush_by_step: dict[int, float] = defaultdict(float)
        self._originals = {n: getattr(recorder_module.Recorder, n) for n in LEAVES}

    def __enter__(self) -> RecorderClock:
        main = threading.main_thread()
        for name, original in self._originals.items():

            def timed(rec, *args, _original=original, _name=name, **kwargs):
                if threading.current_thread() is not main:
                    return _original(rec, *args, **kwargs)
                t0 = time.perf_counter()
                try:
                    return _original(rec, *args, **kwargs)
                finally:
                    dt = time.perf_counter() - t0
                    self.by_step[rec.step] += dt
                    if _name == "flush":
                        self.flush_by_step[rec.step] += dt

            setattr(recorder_module.Recorder, name, timed)
        return self

    def __exit__(self, *exc: object) -> None:
        for name, original in self._originals.items():
            setattr(recorder_module.Recorder, name, original)


def one_run(stream: bool, runs: Path) -> tuple[list[float], list[float], list[float]]:
    """(recorder s per step, of it flushing, wall s per step) of one run."""
    marks: list[float] = []
    viewer = WebViewer(port=0).start() if stream else None
    try:
        with RecorderClock() as clock:
            run_plan(
                RunRequest(
                    PLAN,
                    sim=SimSettings(speed=None, speed_given=True),
                    runs_dir=runs,
                    closed_loop=True,
                    hooks=RunHooks(
                        on_progress=lambda done, steps, first, elapsed: marks.append(
                            time.perf_counter()
                        )
                    ),
                    stream_url=viewer.grpc_url if viewer is not None else None,
                )
            )
    finally:
        if viewer is not None:
            viewer.close()
    walls = [b - a for a, b in zip(marks, marks[1:])]
    steps = sorted(clock.by_step)
    flushes = [clock.flush_by_step.get(k, 0.0) for k in steps]
    return [clock.by_step[k] for k in steps], flushes, walls


def p90(values: list[float]) -> float:
    return statistics.quantiles(values, n=10)[-1] if len(values) >= 2 else values[0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=2, help="runs of each kind (default 2)")
    args = ap.parse_args()
    figures: dict[str, tuple[list[float], list[float], list[float]]] = {
        "file only": ([], [], []),
        "streamed": ([], [], []),
    }
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.rounds):
            for kind in figures:  # alternated, so that the machine's load falls on both
                rec, flushes, wall = one_run(
                    kind == "streamed", Path(tmp) / f"{kind}-{i}".replace(" ", "-")
                )
                for into, values in zip(figures[kind], (rec, flushes, wall)):
                    into.extend(values)
                print(f"round {i + 1} {kind}: {len(wall) + 1} steps", flush=True)
    print(f"\nper step, {args.rounds} run(s) of each of {PLAN.name} (closed loop, --speed max):")
    print(f"{'':12} {'recorder':>22} {'of it flushing':>22} {'wall':>18}")
    print(f"{'':12} {'median':>10} {'p90':>11} {'median':>10} {'p90':>11} {'median':>8} {'p90':>9}")
    for kind, (rec, flushes, wall) in figures.items():
        print(
            f"{kind:12} {statistics.median(rec) * 1e3:7.1f} ms {p90(rec) * 1e3:8.1f} ms "
            f"{statistics.median(flushes) * 1e3:7.1f} ms {p90(flushes) * 1e3:8.1f} ms "
            f"{statistics.median(wall):6.2f} s {p90(wall):7.2f} s"
        )
    (r0, _, w0), (r1, _, w1) = figures["file only"], figures["streamed"]
    print(
        f"streaming adds {(statistics.median(r1) - statistics.median(r0)) * 1e3:+.1f} ms median "
        f"({(p90(r1) - p90(r0)) * 1e3:+.1f} ms p90) of recorder time per step; wall time per "
        f"step, streamed / file only: median {statistics.median(w1) / statistics.median(w0):.2f}, "
        f"p90 {p90(w1) / p90(w0):.2f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
