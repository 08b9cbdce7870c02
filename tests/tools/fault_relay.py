"""A TCP relay between a controller and a robot that injects link faults (for tests, benchmarks).

    relay = FaultRelay("127.0.0.1", robot_port, Faults(delay_s=0.02, corrupt_one_in=500))
    await relay.start()               # on the caller's loop; or ThreadedRelay(...) on its own
    async with ScoutClient(relay.url) as scout: ...
    relay.abort(refuse_s=1.0)         # RST both sides, then refuse connections for 1 s

Faults (each direction unless `directions` says otherwise):

* `delay_s`: every chunk is delivered this much later (order kept: one queue per direction);
* `corrupt_one_in`: each byte is replaced by a different random byte with probability 1/N;
* `drop_one_in`: each byte is left out with probability 1/N (a torn frame, as on a noisy line);
* `garble_next(direction, offset)`: corrupt exactly one byte, the one `offset` bytes from now in
  that direction (a deterministic fault: "the reply to the next st is garbled");
* `abort()`: abortive close (SO_LINGER 0, so both peers see a reset, not an orderly EOF);
  with `refuse_s`, the listener is closed for that long: connections are refused by the kernel
  (ECONNREFUSED), as from a robot whose computer is rebooting, then it listens again on the
  same port.

Randomness comes from `seed`, so a failing test replays the same faults. Counters
(`relayed_bytes`, `corrupted`, `dropped`, `connections`) tell a test what was injected;
`connected` (a threading.Event) is set when the first connection is accepted.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import random
import socket
import struct
import threading
from dataclasses import dataclass

TO_ROBOT, TO_CONTROLLER = "to_robot", "to_controller"
_CHUNK = 4096


@dataclass
class Faults:
    delay_s: float = 0.0
    corrupt_one_in: int = 0
    drop_one_in: int = 0
    directions: tuple[str, ...] = (TO_ROBOT, TO_CONTROLLER)
    seed: int = 0


def set_abortive(sock: socket.socket | None) -> None:
    """SO_LINGER 0: close() then sends a reset (RST) instead of an orderly FIN."""
    if sock is not None:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))


class _Pipe:
    """One direction of one relayed connection: read, inject faults, deliver after the delay."""

    def __init__(self, relay: FaultRelay, direction: str, reader, writer):
        self.relay, self.direction = relay, direction
        self.reader, self.writer = reader, writer
        self.queue: collections.deque = collections.deque()
        self.ready = asyncio.Event()

    def mangle(self, data: bytes) -> bytes:
        f, rng = self.relay.faults, self.relay.rng
        countdown = self.relay.garble.get(self.direction)
        if countdown is not None:
            if countdown < len(data):
                data = bytearray(data)
                data[countdown] ^= 0x55
                data = bytes(data)
                self.relay.corrupted += 1
                del self.relay.garble[self.direction]
            else:
                self.relay.garble[self.direction] = countdown - len(data)
        if self.direction not in f.directions or not (f.corrupt_one_in or f.drop_one_in):
            return data
        out = bytearray()
        for b in data:
            if f.drop_one_in and rng.randrange(f.drop_one_in) == 0:
                self.relay.dropped += 1
                continue
            if f.corrupt_one_in and rng.randrange(f.corrupt_one_in) == 0:
                b = (b + rng.randrange(1, 256)) % 256
                self.relay.corrupted += 1
            out.append(b)
        return bytes(out)

    async def pump_in(self) -> None:
        loop = asyncio.get_running_loop()
        try:
            while True:
                data = await self.reader.read(_CHUNK)
                delay = (
                    self.relay.faults.delay_s
                    if self.direction in self.relay.faults.directions
                    else 0.0
                )
                self.queue.append((loop.time() + delay, self.mangle(data) if data else None))
                self.ready.set()
                if not data:
                    return
        except (ConnectionError, OSError):
            self.queue.append((loop.time(), None))
            self.ready.set()

    async def pump_out(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            while not self.queue:
                self.ready.clear()
                await self.ready.wait()
            when, data = self.queue.popleft()
            if when > loop.time():
                await asyncio.sleep(when - loop.time())
            if data is None:
                with contextlib.suppress(OSError, RuntimeError):
                    if self.writer.can_write_eof():
                        self.writer.write_eof()
                return
            if data:
                self.relay.relayed_bytes += len(data)
                self.writer.write(data)
                with contextlib.suppress(ConnectionError, OSError):
                    await self.writer.drain()


class FaultRelay:
    """Listens on host:port (0: any free port) and relays each connection to target."""

    def __init__(
        self,
        target_host: str,
        target_port: int,
        faults: Faults | None = None,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
    ):
        self.target = (target_host, target_port)
        self.faults = faults or Faults()
        self.rng = random.Random(self.faults.seed)
        self.host, self.port = host, port
        self._server: asyncio.AbstractServer | None = None
        self._writers: set[asyncio.StreamWriter] = set()
        self._tasks: set[asyncio.Task] = set()
        self._reopen: asyncio.TimerHandle | None = None
        self.garble: dict[str, int] = {}
        self.relayed_bytes = self.corrupted = self.dropped = self.connections = 0
        self.connected = threading.Event()

    @property
    def url(self) -> str:
        return f"socket://{self.host}:{self.port}"

    async def start(self) -> None:
        self._server = await asyncio.start_server(
            self._serve, self.host, self.port, reuse_address=True
        )
        self.port = self._server.sockets[0].getsockname()[1]

    def set_faults(self, faults: Faults) -> None:
        self.faults = faults
        self.rng = random.Random(faults.seed)

    def garble_next(self, direction: str, offset: int = 0) -> None:
        """Corrupt the byte `offset` bytes from now in `direction` (once)."""
        self.garble[direction] = offset

    async def _serve(self, c_reader, c_writer) -> None:
        self.connections += 1
        self.connected.set()
        self._writers.add(c_writer)
        try:
            r_reader, r_writer = await asyncio.open_connection(*self.target)
        except OSError:
            set_abortive(c_writer.get_extra_info("socket"))
            c_writer.transport.abort()
            self._writers.discard(c_writer)
            return
        self._writers.add(r_writer)
        pipes = [
            _Pipe(self, TO_ROBOT, c_reader, r_writer),
            _Pipe(self, TO_CONTROLLER, r_reader, c_writer),
        ]
        tasks = [asyncio.ensure_future(p.pump_in()) for p in pipes]
        tasks += [asyncio.ensure_future(p.pump_out()) for p in pipes]
        self._tasks.update(tasks)
        try:
            # A side that is closed (EOF relayed) ends the connection once the other side
            # has also delivered what it had.
            await asyncio.gather(*tasks[2:], return_exceptions=True)
        except asyncio.CancelledError:
            pass  # the relay is closing: this handler ends quietly (asyncio logs a cancelled one)
        finally:
            for t in tasks:
                t.cancel()
                self._tasks.discard(t)
            for w in (c_writer, r_writer):
                w.close()
                self._writers.discard(w)

    def abort(self, refuse_s: float = 0.0) -> None:
        """Reset every relayed connection (both sides); with `refuse_s`, refuse connections
        (closed listener) for that long, then listen again on the same port."""
        for w in list(self._writers):
            set_abortive(w.get_extra_info("socket"))
            w.transport.abort()
        self._writers.clear()
        if refuse_s > 0 and self._server is not None:
            self._server.close()
            self._server = None
            loop = asyncio.get_running_loop()
            self._reopen = loop.call_later(refuse_s, lambda: asyncio.ensure_future(self.start()))

    async def close(self) -> None:
        if self._reopen is not None:
            self._reopen.cancel()
        for w in list(self._writers):
            w.transport.abort()
        for t in list(self._tasks):
            t.cancel()
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None


class ThreadedRelay:
    """A `FaultRelay` on its own thread and event loop (for blocking-socket tests and for a
    client whose loop must not also carry the relay). Use as a context manager."""

    def __init__(self, target_host: str, target_port: int, faults: Faults | None = None):
        self.relay = FaultRelay(target_host, target_port, faults)
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True)

    def __enter__(self) -> ThreadedRelay:
        self._thread.start()
        self._run(self.relay.start())
        return self

    def __exit__(self, *exc) -> None:
        self._run(self.relay.close())
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5.0)
        self._loop.close()

    def _run(self, coro):
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(10.0)

    @property
    def url(self) -> str:
        return self.relay.url

    @property
    def port(self) -> int:
        return self.relay.port

    def abort(self, refuse_s: float = 0.0) -> None:
        self._call(self.relay.abort, refuse_s)

    def set_faults(self, faults: Faults) -> None:
        self._call(self.relay.set_faults, faults)

    def garble_next(self, direction: str, offset: int = 0) -> None:
        self._call(self.relay.garble_next, direction, offset)

    def _call(self, fn, *args) -> None:
        """Run `fn(*args)` on the relay's loop and wait until it has run."""

        async def do():
            fn(*args)

        self._run(do())
