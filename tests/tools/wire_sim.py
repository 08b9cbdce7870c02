"""A lab on the wire for tests and benchmarks: `micad sim SCENE --cameras RIG --write-rig`
in a subprocess (three simulated Scouts on TCP, the rig's cameras as MJPEG over HTTP), and the
fleet file that drives its robots, exactly as an operator would set it up.

    with WireLab(tmp_path, "open") as lab:
        micad(["run", PLAN, "--fleet", lab.fleet, "--rig", lab.rig])
        lab.truth()          # the simulator's ground truth (from `--print-truth`)

`jog(robot, forward_m=..., turn_deg=...)` runs `micad scout jog` against one robot; `stop(robot)`
runs `micad scout stop`; `fleet_stop()` runs `micad fleet stop`. Nothing here reaches into the
simulator: only its wire, its streams and what it prints.
"""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
IDS = ("scout-1", "scout-2", "scout-3")


class WireLab:
    """`micad sim` of `scene` (plans/scenes/<scene>.yaml, cameras of plans/rigs/<scene>.yaml) at
    `speed`, its fleet file `fleet` and served rig `rig` under `folder`."""

    def __init__(self, folder: Path, scene: str = "open", *, speed: float = 1.0, extra=()):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.rig = self.folder / "rig" / f"{scene}.yaml"
        self.fleet = self.folder / "fleet.yaml"
        self.scene = scene
        self.speed = speed
        self.extra = list(extra)
        self.urls: dict[str, str] = {}
        self._truth: list[str] = []
        self._lock = threading.Condition()
        self.proc: subprocess.Popen | None = None

    def __enter__(self) -> WireLab:
        cmd = [
            *micad_command(),
            "sim",
            str(ROOT / "plans" / "scenes" / f"{self.scene}.yaml"),
            "--cameras",
            str(ROOT / "plans" / "rigs" / f"{self.scene}.yaml"),
            "--base-port",
            "0",
            "--camera-port",
            "0",
            "--write-rig",
            str(self.rig),
            "--speed",
            f"{self.speed:g}",
            "--print-truth",
            "0.5",
            *self.extra,
        ]
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT
        )
        for line in self.proc.stdout:
            if line.startswith("scout-"):
                rid, url = line.split()[:2]
                self.urls[rid] = url
            if line.startswith("scene "):
                break
        if sorted(self.urls) != list(IDS):
            self.__exit__()
            raise RuntimeError(f"micad sim did not start: {self.proc.stderr.read()}")
        self.fleet.write_text(
            "format: micad-fleet/1\nrobots:\n"
            + "".join(f"  - {{id: {rid}, url: '{self.urls[rid]}'}}\n" for rid in IDS)
            # a machine shared with other work answers late now and then: room for it
            + "timeouts: {reply_s: 3.0, watchdog_s: 5}\ngating: {fix_timeout_s: 3.0}\n"
        )
        threading.Thread(target=self._read_truth, daemon=True).start()
        return self

    def __exit__(self, *exc) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(10)

    def _read_truth(self) -> None:
        for line in self.proc.stdout:
            if line.startswith("t="):
                with self._lock:
                    self._truth.append(line)
                    self._lock.notify_all()

    def truth(self) -> dict[str, tuple[float, float, float]]:
        """The latest printed ground truth: {"object": (x, y, deg), robot id: (x, y, deg)}."""
        with self._lock:
            line = self._truth[-1]
        words = line.split()
        out = {"object": tuple(float(w) for w in words[2:5])}
        for rid in IDS:
            at = words.index(rid)
            out[rid] = tuple(float(w) for w in words[at + 1 : at + 4])
        return out

    def fresh_truth(self, timeout_s: float = 30.0) -> dict[str, tuple[float, float, float]]:
        """The next ground truth the simulator prints from now on."""
        with self._lock:
            n = len(self._truth)
            if not self._lock.wait_for(lambda: len(self._truth) > n, timeout_s):
                raise TimeoutError("micad sim printed no ground truth")
        return self.truth()

    def jog(self, rid: str, *, forward_m: float | None = None, turn_deg: float | None = None):
        how = ["--forward", f"{forward_m:.3f}"] if forward_m is not None else []
        how += ["--turn", f"{turn_deg:.1f}"] if turn_deg is not None else []
        return cli(["scout", "jog", self.urls[rid], *how, "--speed", "0.3"])

    def fleet_stop(self):
        return cli(["fleet", "stop", str(self.fleet)])

    def run_args(self, plan: Path, runs: Path) -> list[str]:
        """`micad run PLAN` on these robots and cameras (the arguments after `micad`)."""
        return [
            "run",
            str(plan),
            "--fleet",
            str(self.fleet),
            "--rig",
            str(self.rig),
            "--runs-dir",
            str(runs),
        ]


def micad_command() -> list[str]:
    return [sys.executable, "-m", "runtime.cli"]


def cli(args, **kw) -> subprocess.CompletedProcess:
    """`micad ARGS` in a subprocess from the repository root."""
    return subprocess.run(
        [*micad_command(), *args], capture_output=True, text=True, cwd=ROOT, timeout=300, **kw
    )
