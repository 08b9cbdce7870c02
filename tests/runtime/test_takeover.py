"""A takeover during a run's reconnect window, end to end: another controller waiting on a
robot's port reads it, the run's link to it drops, and the other controller's pr is answered
with NAK while the run reconnects (proving its claim token) and completes. Real TCP to the
in-process simulated Scouts, the intruder's bytes written by hand from the protocol's fact sheet."""

from __future__ import annotations

import socket
import sys
import threading
from pathlib import Path
from urllib.parse import urlsplit

import pytest
from test_executive import make_fleet as run_fleet
from test_executive import push_plan, rows_of

from runtime.records.review import read_rows
from runtime.session import RunHooks, RunRequest, SimSettings, run_plan
from tests.tools.raw_request import exchange

pytestmark = pytest.mark.timeout(120)

ROOT = Path(__file__).resolve().parents[2]

GS = bytes.fromhex("01 02 00 07 0A 5C")
NAK = bytes.fromhex("01 02 00 08 0B 5C")


def pr(right: int, left: int) -> bytes:
    """pr(right, left, 0) framed by hand: sign-magnitude s16 fields (all positive here)."""
    payload = b"".join(bytes([v % 256, v // 256]) for v in (right, left, 0))
    head = bytes([0x01, len(payload) + 2, 0x00, 0x03]) + payload
    return head + bytes([sum(head) % 256, 0x5C])


class Intruder:
    """Another controller waiting on robot `robot`'s port during a run: when step `step` begins,
    it reads the robot (answered), the run's link drops, and it sends pr at once."""

    def __init__(self, robot: int, step: int):
        self.robot, self.step = robot, step
        self.sim = None
        self.replies: list[bytes] = []
        self.done = threading.Event()

    def __call__(self, executive, sim):
        self.sim = sim

    def on_progress(self, done, steps, first, elapsed):
        if done == self.step and not self.done.is_set():
            threading.Thread(target=self._intrude, daemon=True).start()

    def _intrude(self) -> None:
        u = urlsplit(self.sim.urls[self.robot])
        with socket.create_connection((u.hostname, u.port), timeout=5.0) as s:
            self.replies.append(exchange(s, GS))
            self.sim.cut_link(self.robot)  # the run's link drops
            self.replies.append(exchange(s, pr(400, 400)))
        self.done.set()


def test_a_takeover_during_a_runs_reconnect_is_refused_and_the_run_completes(tmp_path):
    plan = push_plan(tmp_path / "push.yaml", dx_m=0.6, n_push=4)
    fleet = run_fleet(timeouts={"reply_s": 0.3, "heartbeat_s": 0.1, "watchdog_s": 1})
    intruder = Intruder(robot=1, step=2)
    outcome = run_plan(
        RunRequest(
            plan.source,
            fleet=fleet,
            sim=SimSettings(speed=20.0),
            runs_dir=tmp_path / "runs",
            wait_reconnect_s=5.0,
            hooks=RunHooks(on_progress=intruder.on_progress, on_started=intruder),
            no_guarantee=True,
        )
    )
    assert intruder.done.wait(10.0)
    read, refused = intruder.replies
    assert read[3] == 7 and refused == NAK  # read answered; the takeover's pr NAKed
    assert outcome.result.state == "completed", outcome.result.reason
    assert intruder.sim._endpoints[1].refused == 1
    changes = [
        (row.values["to_state"], row.values["reason"])
        for row in rows_of(read_rows(outcome.rrd)[0], "events")
        if row.values.get("kind") == "state"
    ]
    assert [c[0] for c in changes] == ["queued", "underway", "paused", "underway", "completed"]
    assert "scout-2 reconnected after" in changes[3][1]  # the run's own reconnect was admitted


def _token_file(path, secret: str):
    path.write_text(secret + "\n")
    path.chmod(0o600)
    return path


def test_a_run_proves_its_fleets_token_file_and_a_wrong_one_is_refused_before_anything_moves(
    tmp_path,
):
    from drivers.scout.access import AccessRules
    from drivers.scout.handshake import read_token_file
    from drivers.sim.fleet import Serving, SimulatedFleet
    from runtime.execution.preflight import preflight

    sys.path.insert(0, str(ROOT))  # for tests.tools
    from tests.tools.link_cut import socket_fleet

    plan = push_plan(tmp_path / "push.yaml", dx_m=0.3, n_push=2)
    right = _token_file(tmp_path / "right.token", "right-" + "5" * 30)
    wrong = _token_file(tmp_path / "wrong.token", "wrong-" + "5" * 30)
    starts = [tuple(p) for p in plan.steps[0].robots]
    with SimulatedFleet(
        plan.scene,
        starts,
        speed=2.0,
        serving=Serving(access=AccessRules(secret=read_token_file(right))),
    ) as sim:
        refused = preflight(socket_fleet(sim.urls, defaults={"token_file": str(wrong)}), plan)
        unset = preflight(socket_fleet(sim.urls), plan)
        outcome = run_plan(
            RunRequest(
                plan.source,
                fleet=socket_fleet(sim.urls, defaults={"token_file": str(right)}),
                runs_dir=tmp_path / "runs",
                no_guarantee=True,
            )
        )
    assert len(refused.problems) == 3
    assert all(
        "refused the secret of token_file" in p and "wrong.token" in p for p in refused.problems
    )
    assert all("set token_file" in p for p in unset.problems) and len(unset.problems) == 3
    assert outcome.result.state == "completed", outcome.result.reason
