"""Bounded camera serving: a real-time run over TCP + MJPEG with and without a crowd of readers
at `micad sim --cameras` (median of a few rounds).

    .venv/bin/python benchmarks/camera_serving.py [--rounds 2] [--readers 200] [--camera-readers 8]

Each round starts `micad sim` on a short scene (the open scene with a nearer goal: the object
moves 0.6 m and turns 0.3 rad; planned once into a temporary folder) serving its two cameras,
and `micad run` of that plan against it (`--fleet` over TCP, `--rig` the served streams), at
real time, closed loop. A probe reader per camera measures the frames it receives per second;
in the crowd rounds `--readers` more readers (spread over the cameras, one thread of this
process reading them all; a refused one tries again 1 s later) start first and hold every open
place (the server's index counts them) before the run starts, and keep trying until it ends:
the run's readers get in through the places the server keeps for the rig's URLs. Baseline and
crowd rounds alternate.

Prints per round: the run's state and duration (`duration_s` of its summary) and wall time,
the probes' fps per camera, the readers served / refused, the simulator's peak RSS; then the
medians per condition and the crowd / baseline ratio of the run's duration (target <= 1.05).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import yaml  # noqa: E402

from tests.tools.mjpeg_readers import ReaderCrowd  # noqa: E402

PYTHON = sys.executable
SCENE = ROOT / "plans" / "scenes" / "open.yaml"
RIG = ROOT / "plans" / "rigs" / "open.yaml"
SHORT_GOAL = [2.1, 2.0, 0.3]


def micad(*args: str) -> list[str]:
    return [PYTHON, "-m", "runtime.cli", *args]


def short_plan(tmp: Path) -> Path:
    scene = yaml.safe_load(SCENE.read_text())
    scene["goal"] = SHORT_GOAL
    path = tmp / "open.yaml"
    path.write_text(yaml.safe_dump(scene))
    plan = tmp / "short-plan.yaml"
    subprocess.run(
        micad("plan", str(path), "-o", str(plan)), cwd=ROOT, check=True, stdout=subprocess.DEVNULL
    )
    return path, plan


def start_sim(scene: Path, tmp: Path, camera_readers: int):
    sim = subprocess.Popen(
        micad(
            "sim",
            str(scene),
            "--cameras",
            str(RIG),
            "--base-port",
            "0",
            "--camera-port",
            "0",
            "--camera-readers",
            str(camera_readers),
            "--write-rig",
            str(tmp / "rig" / "open.yaml"),
        ),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    robots, cameras = [], {}
    for line in sim.stdout:
        if m := re.match(r"(scout-\d)\s+(socket://\S+)", line):
            robots.append(m.group(2))
        if m := re.match(r"(cam-\d)\s+(http://\S+)", line):
            cameras[m.group(1)] = m.group(2)
        if line.startswith("scene "):
            break
    fleet = tmp / "fleet.yaml"
    fleet.write_text(
        "format: micad-fleet/1\nrobots:\n"
        + "".join(f"  - {{id: scout-{i + 1}, url: '{u}'}}\n" for i, u in enumerate(robots))
    )
    return sim, fleet, cameras


def readers_now(index_url: str) -> dict[str, int]:
    text = urllib.request.urlopen(index_url, timeout=5).read().decode()
    return {
        line.split()[0]: int(line.split()[-1].split("/")[0]) for line in text.splitlines() if line
    }


def peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def cpu_s(pid: int) -> float:
    """CPU seconds (user + system) process `pid` has used so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def one_round(scene: Path, plan: Path, tmp: Path, crowd_size: int, camera_readers: int) -> dict:
    sim, fleet, cameras = start_sim(scene, tmp, camera_readers)
    host, port = re.match(r"http://([^:/]+):(\d+)/", next(iter(cameras.values()))).groups()
    index = f"http://{host}:{port}/"
    runs = tmp / "runs"
    try:
        sim_cpu0, own_cpu0 = cpu_s(sim.pid), time.process_time()
        crowd = ReaderCrowd(host, int(port), retry_s=1.0)
        probes = {c: crowd.add(c)[0] for c in cameras}
        ids = sorted(cameras)
        for i in range(crowd_size):
            crowd.add(ids[i % len(ids)])
        with crowd:
            # the crowd first: every open place is taken before the run opens its cameras,
            # which it does through the places kept for the rig's URLs (mjpeg_server.py)
            full = camera_readers if crowd_size else 1
            deadline = time.monotonic() + 60
            while min(readers_now(index).values()) < full and time.monotonic() < deadline:
                time.sleep(0.05)
            started = time.monotonic()
            run = subprocess.Popen(
                micad(
                    "run",
                    str(plan),
                    "--fleet",
                    str(fleet),
                    "--rig",
                    str(tmp / "rig" / "open.yaml"),
                    "--runs-dir",
                    str(runs),
                    "--json",
                ),
                cwd=ROOT,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            out, err = run.communicate(timeout=600)
            wall_s = time.monotonic() - started
            fps = {c: crowd.fps(probe) for c, probe in probes.items()}
            with crowd.cond:
                others = crowd.readers[len(probes) :]
                served = sum(1 for r in others if r.status == 200)
                refused = sum(r.attempts for r in others) - served
        summary = json.loads(out) if out.strip() else {"state": f"no summary: {err[-300:]}"}
        rss = peak_rss_mb(sim.pid)
        sim_cpu, crowd_cpu = cpu_s(sim.pid) - sim_cpu0, time.process_time() - own_cpu0
    finally:
        sim.terminate()
        sim.wait(10)
    return {
        "state": summary.get("state"),
        "duration_s": summary.get("duration_s"),
        "wall_s": wall_s,
        "fps": fps,
        "served": served,
        "refused": refused,
        "rss_mb": rss,
        "sim_cpu_s": sim_cpu,
        "crowd_cpu_s": crowd_cpu,
        "load": os.getloadavg()[0],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2, help="rounds per condition (default 2)")
    ap.add_argument("--readers", type=int, default=200, help="readers of the crowd (default 200)")
    ap.add_argument("--camera-readers", type=int, default=8, help="the server's cap (default 8)")
    args = ap.parse_args()
    results: dict[str, list[dict]] = {"baseline": [], "crowd": []}
    with tempfile.TemporaryDirectory(prefix="micad-camera-serving-") as t:
        tmp = Path(t)
        scene, plan = short_plan(tmp)
        for k in range(args.rounds):
            for name, size in (("baseline", 0), ("crowd", args.readers)):
                r = one_round(scene, plan, tmp / f"{name}-{k}", size, args.camera_readers)
                results[name].append(r)
                fps = "  ".join(f"{c} {v:.1f} fps" for c, v in sorted(r["fps"].items()))
                print(
                    f"{name:8s} round {k + 1}: {r['state']}, run {r['duration_s']} s "
                    f"(wall {r['wall_s']:.1f} s), probe {fps}, crowd served {r['served']} / "
                    f"refused {r['refused']} requests, sim peak RSS {r['rss_mb']:.0f} MB, "
                    f"CPU of the sim {r['sim_cpu_s']:.1f} s and of the readers "
                    f"{r['crowd_cpu_s']:.1f} s, load average {r['load']:.1f}",
                    flush=True,
                )
    med = {}
    for name, rs in results.items():
        ok = [r for r in rs if r["state"] == "completed"]
        med[name] = statistics.median(r["duration_s"] for r in ok) if ok else float("nan")
        cams = sorted(rs[0]["fps"])
        fps = "  ".join(f"{c} {statistics.median(r['fps'][c] for r in rs):.1f} fps" for c in cams)
        print(
            f"{name}: {len(ok)}/{len(rs)} completed, median run {med[name]:.2f} s, probe {fps}, "
            f"median sim peak RSS {statistics.median(r['rss_mb'] for r in rs):.0f} MB, "
            f"median sim CPU {statistics.median(r['sim_cpu_s'] for r in rs):.1f} s"
        )
    ratio = med["crowd"] / med["baseline"]
    print(
        f"run duration with {args.readers} readers trying / without: {ratio:.3f} "
        f"(target <= 1.05: {'met' if ratio <= 1.05 else 'NOT met'}); {args.rounds} rounds each"
    )


if __name__ == "__main__":
    main()
