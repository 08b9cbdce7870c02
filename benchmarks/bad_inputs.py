"""How fast and how cheaply bad inputs are refused: median of RUNS refusals each, in this
process (no interpreter start), and the growth of the process's peak memory over all of them.

    python benchmarks/bad_inputs.py

- a 9.6 MB plan (valid, padded with comments): refused from its size (before: parsed for about
  55 s and 1.6 GB on the lab computer, then refused); the baseline printed beside it is the
  YAML parse rate measured here on the shipped corridor plan, times 9.6 MB: what reading it
  would have cost on this machine;
- /dev/zero as a plan, a FIFO as a rig (before: > 2.9 GB read, or blocked forever);
- a 30000 x 30000 RGB PNG (header only) as a frame of a 1280 x 1024 camera (before: > 2.9 GB
  allocated by the decoder);
- a frames index line of 200000 nested `[` (before: RecursionError).
"""

from __future__ import annotations

import os
import resource
import statistics
import struct
import sys
import tempfile
import time
import zlib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calibration.rig import load_rig  # noqa: E402
from drivers.camera.frames_folder import load_frame, read_frames_index  # noqa: E402
from plans.fields import DataFileError, parse_yaml  # noqa: E402
from plans.plan import load_plan  # noqa: E402

RUNS = 7


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def median_refusal_ms(fn) -> float:
    times = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        try:
            fn()
        except DataFileError:
            pass
        else:
            raise AssertionError("accepted")
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def png_header(width: int, height: int) -> bytes:
    chunk = b"IHDR" + struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + chunk + struct.pack(">I", zlib.crc32(chunk))
    )


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="bad-inputs-"))
    plan_text = (ROOT / "plans/examples/open.yaml").read_text()
    big = tmp / "big.yaml"
    big.write_text(plan_text + ("# " + "x" * 98 + "\n") * 95_000)
    fifo = tmp / "rig.yaml"
    os.mkfifo(fifo)
    frames = tmp / "frames"
    (frames / "cam-1").mkdir(parents=True)
    (frames / "cam-1/000000.png").write_bytes(png_header(30_000, 30_000) + b"\0" * 64)
    entry = {"camera": "cam-1", "t_s": 1.0, "file": "cam-1/000000.png"}
    nested = tmp / "nested"
    nested.mkdir()
    (nested / "frames.jsonl").write_text("[" * 200_000 + "]" * 200_000 + "\n")

    corridor = (ROOT / "plans/examples/corridor.yaml").read_text()
    t0 = time.perf_counter()
    parse_yaml(corridor, "corridor.yaml")
    rate = len(corridor) / (time.perf_counter() - t0)

    start_peak = peak_mb()
    rows = [
        (
            f"{big.stat().st_size / 1e6:.1f} MB plan",
            median_refusal_ms(lambda: load_plan(big)),
            f"parsing it: ~{big.stat().st_size / rate:.0f} s at this machine's "
            f"{rate / 1e6:.2f} MB/s",
        ),
        ("/dev/zero as a plan", median_refusal_ms(lambda: load_plan("/dev/zero")), ""),
        ("a FIFO as a rig", median_refusal_ms(lambda: load_rig(fifo)), "blocked forever"),
        (
            "30000x30000 PNG frame",
            median_refusal_ms(lambda: load_frame(frames, entry, (1280, 1024))),
            "2.7 GB decode",
        ),
        ("200000 nested [", median_refusal_ms(lambda: read_frames_index(nested)), ""),
    ]
    print(f"{'input':<24} {'refused in (ms)':>16}  before")
    for name, ms, before in rows:
        print(f"{name:<24} {ms:>16.3f}  {before}")
    print(
        f"peak memory growth over all refusals: {peak_mb() - start_peak:.1f} MB ({RUNS} runs each)"
    )


if __name__ == "__main__":
    main()
