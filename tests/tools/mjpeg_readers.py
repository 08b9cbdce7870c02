"""Many MJPEG readers of one server on one thread (for tests and benchmarks): each a raw socket
sending `GET /<camera>.mjpg`, reading the reply's status and counting the frames of a stream by
their `X-Frame` headers, without decoding a JPEG (cheap enough that 200 of them do not load the
machine they measure).

    crowd = ReaderCrowd("127.0.0.1", port)
    crowd.add("cam-1", 200)                  # 200 readers, connecting at once
    crowd.add("cam-2", 1, reads=False)       # one that never reads (its socket fills up)
    with crowd:                              # the thread reading them all
        crowd.wait(lambda c: c.answered() == 201, timeout_s=20)

A refused reader (any status but 200) is closed once its status is read; with `retry_s` it
tries again that long after (a client that keeps trying). Counters are read under `crowd.cond`.
"""

from __future__ import annotations

import errno
import re
import selectors
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

_FRAME = re.compile(rb"X-Frame: (\d+)\r\n")
_LENGTH = re.compile(rb"Content-Length: (\d+)\r\n")


@dataclass
class StreamReader:
    camera: str
    reads: bool = True
    #: the URL's query (for example "key=..."), none when empty
    query: str = ""
    sock: socket.socket | None = None
    status: int | None = None
    #: the X-Frame of every frame received, in order
    frames: list[int] = field(default_factory=list)
    #: when each of them arrived (time.monotonic, s)
    arrived: list[float] = field(default_factory=list)
    closed: bool = False
    attempts: int = 0
    connecting: bool = False
    retry_at: float | None = None
    _buf: bytearray = field(default_factory=bytearray)
    _skip: int = 0  # body bytes of the current frame still to skip

    def feed(self, data: bytes) -> None:
        if self._skip:
            n = min(self._skip, len(data))
            self._skip -= n
            data = data[n:]
        self._buf += data
        while True:
            if self._skip:
                n = min(self._skip, len(self._buf))
                del self._buf[:n]
                self._skip -= n
                if self._skip:
                    return
            end = self._buf.find(b"\r\n\r\n")
            if end < 0:
                return
            head = bytes(self._buf[: end + 4])
            del self._buf[: end + 4]
            if self.status is None:
                self.status = int(head.split(b" ", 2)[1])
                if b"multipart" not in head:
                    return
                continue
            length = _LENGTH.search(head)
            frame = _FRAME.search(head)
            if frame is not None:
                self.frames.append(int(frame.group(1)))
                self.arrived.append(time.monotonic())
            self._skip = int(length.group(1)) + 2 if length else 0


class ReaderCrowd:
    """Readers of `host:port`'s streams, read on one thread; see the module docstring."""

    def __init__(self, host: str, port: int, *, retry_s: float | None = None, rcvbuf: int = 0):
        self.host, self.port = host, port
        self.retry_s = retry_s
        self.rcvbuf = rcvbuf
        self.readers: list[StreamReader] = []
        self.cond = threading.Condition()
        self._sel = selectors.DefaultSelector()
        self._stop = False
        self._thread: threading.Thread | None = None

    def add(
        self, camera: str, n: int = 1, *, reads: bool = True, query: str = ""
    ) -> list[StreamReader]:
        new = [StreamReader(camera, reads, query) for _ in range(n)]
        with self.cond:
            self.readers.extend(new)
            for r in new:
                r.retry_at = 0.0  # connect at once, on the crowd's thread
            self.cond.notify_all()
        return new

    def _connect(self, r: StreamReader) -> None:
        r.attempts += 1
        r.status, r.closed, r.retry_at = None, False, None
        r._buf.clear()
        r._skip = 0
        s = socket.socket()
        if self.rcvbuf or not r.reads:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self.rcvbuf or 4096)
        if r.reads:  # connect without waiting: a server's full queue holds only this reader
            s.setblocking(False)
            if s.connect_ex((self.host, self.port)) not in (0, errno.EINPROGRESS):
                self._failed(r, s)
                return
            r.sock, r.connecting = s, True
            self._sel.register(s, selectors.EVENT_WRITE, r)
            return
        s.settimeout(5.0)
        try:
            s.connect((self.host, self.port))
            s.sendall(self._request(r))
        except OSError:
            self._failed(r, s)
            return
        r.sock = s
        r.status = _status_blocking(s)  # its status line only, then its socket fills up

    def _request(self, r: StreamReader) -> bytes:
        query = f"?{r.query}" if r.query else ""
        return f"GET /{r.camera}.mjpg{query} HTTP/1.0\r\n\r\n".encode()

    def _failed(self, r: StreamReader, s: socket.socket) -> None:
        s.close()
        r.sock, r.closed = None, True
        r.retry_at = None if self.retry_s is None else time.monotonic() + self.retry_s

    def _connected(self, r: StreamReader) -> None:
        """A connect that was under way has ended: send the request, or give up and retry."""
        r.connecting = False
        self._sel.unregister(r.sock)
        try:
            if r.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR):
                raise ConnectionRefusedError
            r.sock.send(self._request(r))
        except OSError:
            self._failed(r, r.sock)
            return
        self._sel.register(r.sock, selectors.EVENT_READ, r)

    def _close(self, r: StreamReader) -> None:
        if r.sock is not None:
            if r.reads and not r.connecting:
                self._sel.unregister(r.sock)
            r.sock.close()
            r.sock = None
        r.closed = True
        if self.retry_s is not None and r.status != 200:
            r.retry_at = time.monotonic() + self.retry_s

    def _run(self) -> None:
        while not self._stop:
            now = time.monotonic()
            with self.cond:
                due = [r for r in self.readers if r.retry_at is not None and r.retry_at <= now]
            for r in due:
                self._connect(r)
            if self._sel.get_map():
                events = self._sel.select(0.05)
            else:
                events = []
                time.sleep(0.01)
            with self.cond:
                for key, _ in events:
                    r = key.data
                    if r.connecting:
                        self._connected(r)
                        continue
                    try:
                        data = r.sock.recv(1 << 18)
                    except (BlockingIOError, InterruptedError):
                        continue
                    except OSError:
                        data = b""
                    if data:
                        r.feed(data)
                    if not data or (r.status is not None and r.status != 200):
                        self._close(r)
                self.cond.notify_all()

    def __enter__(self) -> ReaderCrowd:
        self._thread = threading.Thread(target=self._run, name="reader-crowd", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop = True
        if self._thread is not None:
            self._thread.join(5.0)
        for r in self.readers:
            if r.sock is not None:
                r.sock.close()
                r.sock = None

    def wait(self, condition: Callable[[ReaderCrowd], bool], timeout_s: float) -> bool:
        """Wait until `condition(self)` holds (checked whenever data arrived); False on timeout."""
        with self.cond:
            return self.cond.wait_for(lambda: condition(self), timeout_s)

    def answered(self, status: int | None = None) -> int:
        """Readers whose reply status has arrived (that status only, when given)."""
        return sum(1 for r in self.readers if r.status is not None and status in (None, r.status))

    def fps(self, reader: StreamReader) -> float:
        """The frames per second `reader` received, from its first frame to its last."""
        with self.cond:
            t = reader.arrived
            return (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else 0.0

    def served(self) -> list[StreamReader]:
        return [r for r in self.readers if r.status == 200 and not r.closed]


def _status_blocking(s: socket.socket) -> int | None:
    s.settimeout(5.0)
    head = b""
    try:
        while b"\r\n" not in head:
            chunk = s.recv(64)
            if not chunk:
                return None
            head += chunk
    except OSError:
        return None
    s.setblocking(False)
    return int(head.split(b" ", 2)[1])
