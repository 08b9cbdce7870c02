"""Link faults during a run (issue 12, items 5 and 8), through fault relays (tests/tools): a link
that breaks is noticed the moment its socket says so and the other robots are stopped at once; the
robots still connected are kept polled while a lost one is waited for."""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path

import pytest
from test_executive import push_plan, rows_of

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # for tests.tools
    sys.path.insert(0, str(ROOT))

from drivers.scout.client import ScoutClient  # noqa: E402
from drivers.sim.fleet import SimulatedFleet  # noqa: E402
from plans.scene import load_scene  # noqa: E402
from runtime.records.review import read_rows  # noqa: E402
from runtime.session import RunHooks, RunRequest, run_plan  # noqa: E402
from tests.tools.fault_relay import FaultRelay  # noqa: E402
from tests.tools.link_cut import LinkCutProbe, relays_for, socket_fleet  # noqa: E402

pytestmark = pytest.mark.timeout(120)

#: Generous on a loaded 2-core CI; benchmarks/faults.py reports the real figures (~10 ms).
STOP_BOUND_S = 0.5
OPEN_SCENE = ROOT / "plans" / "scenes" / "open.yaml"


def run_with_cuts(tmp_path, probe_args, *, timeouts, speed=2.0, wait_reconnect_s=5.0):
    plan = push_plan(tmp_path / "push.yaml", dx_m=0.3, n_push=2)
    with SimulatedFleet(plan.scene, [tuple(p) for p in plan.steps[0].robots], speed=speed) as sim:
        with relays_for(sim.urls) as relays:
            probe = LinkCutProbe(relays, **probe_args)
            try:
                outcome = run_plan(
                    RunRequest(
                        plan.source,
                        fleet=socket_fleet([r.url for r in relays], timeouts=timeouts),
                        runs_dir=tmp_path / "runs",
                        wait_reconnect_s=wait_reconnect_s,
                        no_guarantee=True,
                        hooks=RunHooks(on_started=probe),
                    )
                )
            finally:
                probe.cancel()
        watchdogs = [scout.watchdog_fired for scout in sim.scouts]
    return outcome, probe, watchdogs


def test_client_reports_a_reset_link_without_any_request_waiting():
    """The reader watches the socket between requests: the loss is reported by itself (before,
    it surfaced only at the next request, i.e. the next poll)."""

    async def go():
        with SimulatedFleet(load_scene(OPEN_SCENE), speed=None) as sim:
            host, port = sim.urls[0].removeprefix("socket://").split(":")
            relay = FaultRelay(host, int(port))
            await relay.start()
            lost = asyncio.Event()
            client = ScoutClient(relay.url, on_lost=lambda exc: lost.set())
            await client.connect()
            await client.state()
            relay.abort()
            await asyncio.wait_for(lost.wait(), 5.0)
            connected = client.connected
            await client.close()
            await relay.close()
            return connected

    assert asyncio.run(go()) is False


def test_a_link_cut_mid_motion_stops_the_other_robots_long_before_the_next_poll(tmp_path):
    """Heartbeat 1 s: waiting for the next poll to notice the cut would take up to a second; the
    st of both other robots must be acknowledged within STOP_BOUND_S of every cut (executive's
    clock), and the run, reconnecting each time, still completes."""
    timeouts = {"heartbeat_s": 1.0, "reply_s": 0.5, "watchdog_s": 3}
    outcome, probe, _ = run_with_cuts(
        tmp_path, {"victim": 1, "cuts": 3, "delay_s": (0.05, 0.2), "seed": 3}, timeouts=timeouts
    )
    assert outcome.result.state == "completed", outcome.result.reason
    assert len(probe.cuts) == 3 and len(probe.latencies_s) == 3, probe.cuts
    assert any(c.others_moving for c in probe.cuts)  # the cuts came while the others moved
    assert max(probe.latencies_s) < STOP_BOUND_S, probe.latencies_s
    rows = read_rows(outcome.rrd)[0]
    stops = [r.values for r in rows_of(rows, "events") if r.values.get("kind") == "stopped"]
    assert sum("after_fault_s" in v for v in stops) >= 3  # the recording says how fast, too


def test_robots_still_connected_are_kept_polled_through_a_reconnection_pause(tmp_path):
    """The lost robot's relay refuses reconnections for 2.5 s, more than twice the 1 s
    watchdog: the two others are polled all along, so their watchdogs never fire, and the
    pause says so."""
    timeouts = {"heartbeat_s": 0.1, "reply_s": 0.3, "watchdog_s": 1}
    outcome, probe, watchdogs = run_with_cuts(
        tmp_path,
        {"victim": 1, "cuts": 1, "delay_s": (0.05, 0.1), "refuse_s": 2.5},
        timeouts=timeouts,
    )
    assert outcome.result.state == "completed", outcome.result.reason
    assert len(probe.cuts) == 1
    assert watchdogs[0] == 0 and watchdogs[2] == 0, watchdogs
    rows = read_rows(outcome.rrd)[0]
    changes = [
        (r.time_s, r.values["to_state"], r.values["reason"])
        for r in rows_of(rows, "events")
        if r.values.get("kind") == "state"
    ]
    (paused_at, _, reason), (resumed_at, _, _) = (
        [c for c in changes if c[1] == "paused"][0],
        [c for c in changes if c[1] == "underway"][1],
    )
    assert "kept polled" in reason and "scout-1" in reason and "scout-3" in reason
    assert resumed_at - paused_at > 2.0  # the pause did last past the watchdog
    for rid in ("scout-1", "scout-3"):
        polls = [
            r.time_s
            for r in rows_of(rows, f"robots/{rid}/commands")
            if paused_at < r.time_s < resumed_at and r.values["TextLog:text"].startswith("gs")
        ]
        gaps = [b - a for a, b in zip([paused_at, *polls], [*polls, resumed_at])]
        assert max(gaps) < 1.0, (rid, gaps)  # never a watchdog's worth of silence
