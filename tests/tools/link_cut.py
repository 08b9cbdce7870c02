"""Stop latency on link loss: cut one robot's link mid-motion, time the other robots' st.

    sim = SimulatedFleet(scene, starts, speed=1.0).start()
    with relays_for(sim.urls) as relays:                 # one fault relay per robot
        probe = LinkCutProbe(relays, victim=1, cuts=3)
        run_plan(RunRequest(plan, fleet=socket_fleet([r.url for r in relays]), wait_reconnect_s=5,
                            hooks=RunHooks(on_started=probe)))
    probe.latencies_s                                     # one figure per cut

`LinkCutProbe` is an `on_started(executive, sim)` hook. It watches every link's traffic (the
client's `on_traffic`, on the executive's loop and clock, `time.monotonic`): `delay_s` after the
victim's motion command (`pr`) goes out, a timer thread resets the victim's relay (abortive
close, SO_LINGER 0: the controller's socket gets an RST), refusing reconnections for `refuse_s`.
A cut's latency is from just before the reset (an upper bound: the relay resets a moment later)
to the last of the other robots' acknowledgements of `st` (its reply decoded by the client).
After a cut the probe arms again once the victim's link is reopened (its `conf_tm` re-armed by
`reconnect()`), until `cuts` cuts were made; with `interrupt_after_s`, the run is then
interrupted (as by Ctrl-C) that long after the last cut.
"""

from __future__ import annotations

import asyncio
import contextlib
import random
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

from tests.tools.fault_relay import Faults, ThreadedRelay


@dataclass
class Cut:
    """One cut: when (executive clock, s), whether another robot was moving then, and when each
    other robot acknowledged st after it (robot index -> s)."""

    t_s: float
    others_moving: bool
    acks_s: dict[int, float] = field(default_factory=dict)
    lost_s: float | None = None  # when the executive was told the link was lost (on_lost)

    @property
    def detected_s(self) -> float | None:
        """Cut -> the victim's link reported lost (s)."""
        return None if self.lost_s is None else self.lost_s - self.t_s

    def latency_s(self, others: Sequence[int]) -> float | None:
        if not all(j in self.acks_s for j in others):
            return None
        return max(self.acks_s[j] for j in others) - self.t_s


class LinkCutProbe:
    """Cuts robot `victim`'s relay `delay_s` (a (lo, hi) range, drawn per cut from `seed`) after
    each of its motion commands, up to `cuts` times; records each cut's st acknowledgements."""

    def __init__(
        self,
        relays: Sequence[ThreadedRelay],
        victim: int,
        *,
        cuts: int,
        delay_s: tuple[float, float] = (0.05, 0.25),
        refuse_s: float = 0.2,
        seed: int = 0,
        interrupt_after_s: float | None = None,
    ):
        self.relays = list(relays)
        self.victim = victim
        self.cuts_wanted = cuts
        self.delay_s = delay_s
        self.refuse_s = refuse_s
        self.rng = random.Random(seed)
        self.cuts: list[Cut] = []
        self.executive = None
        self.interrupt_after_s = interrupt_after_s
        self._loop: asyncio.AbstractEventLoop | None = None  # the executive's, seen in the hook
        self._armed = True
        self._lock = threading.Lock()
        self._timers: list[threading.Timer] = []
        self.all_done = threading.Event()

    @property
    def others(self) -> list[int]:
        return [j for j in range(len(self.relays)) if j != self.victim]

    @property
    def latencies_s(self) -> list[float]:
        """Per cut whose st reached every other robot: cut -> last acknowledgement (s)."""
        out = [c.latency_s(self.others) for c in self.cuts]
        return [x for x in out if x is not None]

    def __call__(self, executive, sim) -> None:
        self.executive = executive
        for i, link in enumerate(executive.links):
            link.client.on_traffic = self._hook(i, link.client.on_traffic)
        victim = executive.links[self.victim]
        victim.on_lost = self._lost_hook(victim.on_lost)

    def _lost_hook(self, inner):
        def on_lost(link, exc) -> None:
            now = time.monotonic()
            with self._lock:
                if self.cuts and self.cuts[-1].lost_s is None:
                    self.cuts[-1].lost_s = now
            if inner is not None:
                inner(link, exc)

        return on_lost

    def _hook(self, i: int, inner):
        def on_traffic(direction: str, name: str, value: object) -> None:
            if inner is not None:
                inner(direction, name, value)
            now = time.monotonic()
            self._loop = self._loop or asyncio.get_running_loop()
            if direction == "rx" and name == "st":
                with self._lock:
                    for c in self.cuts:
                        if now > c.t_s and i not in c.acks_s:
                            c.acks_s[i] = now
            elif direction == "tx" and i == self.victim:
                if name == "pr" and self._armed and len(self.cuts) < self.cuts_wanted:
                    self._armed = False
                    t = threading.Timer(self.rng.uniform(*self.delay_s), self._cut)
                    t.daemon = True
                    self._timers.append(t)
                    t.start()
                elif name == "conf_tm" and self.cuts:  # reconnect() re-arms the watchdog
                    self._armed = True

        return on_traffic

    def _cut(self) -> None:
        links = self.executive.links
        moving = any(links[j].moving for j in self.others)  # a plain bool read across threads
        with self._lock:
            self.cuts.append(Cut(time.monotonic(), moving))
        self.relays[self.victim].abort(self.refuse_s)
        if len(self.cuts) >= self.cuts_wanted:
            self.all_done.set()
            if self.interrupt_after_s is not None and self._loop is not None:
                self._loop.call_soon_threadsafe(
                    self._loop.call_later, self.interrupt_after_s, self.executive.interrupt
                )

    def cancel(self) -> None:
        for t in self._timers:
            t.cancel()


@contextlib.contextmanager
def relays_for(urls: Sequence[str], faults: Faults | None = None) -> Iterator[list[ThreadedRelay]]:
    """One `ThreadedRelay` (own thread and loop) in front of each socket:// robot URL."""
    from urllib.parse import urlsplit

    relays = []
    try:
        for url in urls:
            u = urlsplit(url)
            relay = ThreadedRelay(u.hostname, u.port, faults)
            relay.__enter__()
            relays.append(relay)
        yield relays
    finally:
        for relay in relays:
            relay.__exit__(None, None, None)


def socket_fleet(urls: Sequence[str], **sections):
    """The default fleet with robots at these socket:// URLs (driven as hardware), some sections
    overridden (e.g. timeouts={"heartbeat_s": 0.2})."""
    import copy

    from plans.fields import parse_yaml
    from runtime.config import DEFAULT_FLEET_YAML, fleet_from_dict

    data = parse_yaml(DEFAULT_FLEET_YAML, "<fleet>", ValueError)
    data["robots"] = [{"id": f"scout-{i + 1}", "url": url} for i, url in enumerate(urls)]
    for key, values in sections.items():
        data[key] = {**(data.get(key) or {}), **values}
    return fleet_from_dict(copy.deepcopy(data), "<socket fleet>")
