"""Simulated cameras served as MJPEG over HTTP, the way IP cameras serve their streams, so
`cv2.VideoCapture("http://127.0.0.1:PORT/cam-1.mjpg")` (and `open_camera`) reads them.

    GET /                 a plain-text list of the streams, with their readers (now / cap)
    GET /<camera>.mjpg    multipart/x-mixed-replace stream of JPEG frames, one per frame tick
    GET /<camera>.jpg     one JPEG frame
    ...?key=KEY           the same, in a place kept for the controller (`controller_url`)

Each camera is rendered and JPEG-encoded once per frame, however many clients read it
(`drivers.sim.frame_broadcast`: rendering only while someone reads); 16-bit renders are sent as
their top 8 bits (JPEG is 8-bit). Each frame carries `X-Timestamp` (its stamp, s) and `X-Frame`
(the camera's frame counter). A camera serves at most `max_readers` readers at once (streams
and single frames); a client beyond that gets 503 with `Retry-After`, at once while refusals
come at most `REFUSALS_PER_S` a second, beyond that rate spaced to it (the others wait in the
kernel's queue, and so would a reader the server would admit). A reader that does not
take a frame within `slow_reader_s` (its socket stays full) is dropped; one that is merely slow
gets the newest frame each time and skips the rest, so no reader slows the camera, the other
readers or the physics. A client that has not sent its request within `REQUEST_TIMEOUT_S` is
disconnected. The server listens on loopback unless told otherwise, one thread per connection
(`http.server.ThreadingHTTPServer`).

A crowd that holds every place must not keep a run from its cameras (a run opens each camera to
check it, then again to run, and reopens one whose stream dropped): each camera keeps
`reserve` places (`CONTROLLER_PLACES`) beyond the cap for readers that show the server's key, a
random string made when it starts. `controller_url` carries it and `micad sim --write-rig` writes
those URLs into the rig the run reads; the index and the URLs printed for people do not.
"""

from __future__ import annotations

import hmac
import logging
import re
import secrets
import socket
import threading
import time
import urllib.parse
from collections.abc import Callable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import cv2
import numpy as np

from drivers.camera.errors import CameraError
from drivers.camera.frame import Frame
from drivers.sim.frame_broadcast import FrameBroadcast, Reader

log = logging.getLogger("micad.sim.mjpeg")

BOUNDARY = "micadframe"
#: A client gets no frame for this long (s) -> the stream is ended.
READ_TIMEOUT_S = 5.0
#: Readers each camera serves at once (`micad sim --camera-readers`).
DEFAULT_MAX_READERS = 8
#: A frame a reader's socket has not taken within this long (s): the reader is dropped.
SLOW_READER_S = 2.0
#: A client that has not sent its request line and headers within this long (s) is dropped.
REQUEST_TIMEOUT_S = 10.0
#: What a refused client is told to wait before trying again (s).
RETRY_AFTER_S = 5
#: Refusals of a full camera per second the server answers at once (a crowd of a few hundred
#: retrying every second); beyond that rate it waits after each, so however many clients try,
#: refusing costs a bounded share of a core. Up to REFUSAL_BURST at once after a quiet spell.
REFUSALS_PER_S = 250.0
REFUSAL_BURST = 250.0
#: Connections the kernel queues before the server accepts them (many clients at once).
LISTEN_BACKLOG = 128
#: Places per camera kept for readers that show the server's key (a run's own reader, its check
#: before the run and a reconnection, with room to spare).
CONTROLLER_PLACES = 4


def jpeg_bytes(image: np.ndarray, quality: int) -> bytes:
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise CameraError("OpenCV could not encode a frame as JPEG")
    return buf.tobytes()


_DONTWAIT = getattr(socket, "MSG_DONTWAIT", None)
#: A request for a stream, as the start of what a client sent: camera and extension.
_REQUEST = re.compile(rb"GET /([A-Za-z0-9_-]+)\.(mjpg|jpg)(?:\?([^ ]*))? ")


def send_parts(sock: socket.socket, parts: tuple[bytes, ...]) -> None:
    """Send `parts` in one system call when the socket takes them all (the usual case: one
    frame per call, no copy), else the rest after it; the socket's timeout bounds the whole."""
    sent = sock.sendmsg(parts)
    total = sum(len(p) for p in parts)
    if sent < total:
        sock.sendall(memoryview(b"".join(parts))[sent:])


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    request_queue_size = LISTEN_BACKLOG
    refuse_early: Callable[[socket.socket], bool] = staticmethod(lambda request: False)
    _tokens = REFUSAL_BURST
    _filled_at = 0.0

    def verify_request(self, request, client_address) -> bool:
        # Refusing a full camera here costs no thread and no parsing. Refusals beyond
        # REFUSALS_PER_S are spaced (a token bucket; the others wait in the kernel's queue): a
        # crowd retrying as fast as it can costs the server, and the physics beside it, a
        # bounded share of a core, while one retrying at a human pace is answered at once and
        # does not hold up the readers behind it in the queue.
        if not self.refuse_early(request):
            return True
        now = time.monotonic()
        self._tokens = min(REFUSAL_BURST, self._tokens + (now - self._filled_at) * REFUSALS_PER_S)
        self._filled_at = now
        if self._tokens >= 1.0:
            self._tokens -= 1.0
        else:
            time.sleep((1.0 - self._tokens) / REFUSALS_PER_S)
            self._tokens = 0.0
            self._filled_at = time.monotonic()
        return False


class MjpegServer:
    """Serves every camera of `factory` (a `SimCameraFactory`) on http://host:port/, each to at
    most `max_readers` readers at once; readers that stall `slow_reader_s` are dropped."""

    def __init__(
        self,
        factory,
        host: str = "127.0.0.1",
        port: int = 0,
        quality: int = 90,
        *,
        max_readers: int = DEFAULT_MAX_READERS,
        slow_reader_s: float = SLOW_READER_S,
        reserve: int = CONTROLLER_PLACES,
    ):
        if max_readers < 1:
            raise CameraError(f"camera readers {max_readers}: expected at least 1 per camera")
        if not slow_reader_s > 0:
            raise CameraError(f"slow_reader_s {slow_reader_s}: expected a positive time (s)")
        self.factory = factory
        self.quality = quality
        self.max_readers = int(max_readers)
        self.slow_reader_s = float(slow_reader_s)
        self.key = secrets.token_urlsafe(18)  # shown by the controller's readers (module doc)
        self.camera_ids = [c.id for c in factory.rig.cameras]
        self.broadcasts = {
            c: FrameBroadcast(
                c,
                lambda c=c: factory.open(c, time.monotonic),
                self._encode,
                self.max_readers,
                reserve,
            )
            for c in self.camera_ids
        }
        self._stop = threading.Event()
        self._count_lock = threading.Lock()
        self.frames_sent = 0
        self.dropped_slow = 0
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.0"
            timeout = REQUEST_TIMEOUT_S  # the socket's; a stream sets slow_reader_s instead

            def log_message(self, fmt, *args):  # the log, not stderr
                log.debug("%s " + fmt, self.address_string(), *args)

            def do_GET(self):  # noqa: N802 - http.server's name
                server._serve(self)

        try:
            self._http = _Server((host, port), Handler)
        except OSError as exc:
            raise CameraError(
                f"cannot serve the cameras on {host}:{port} ({exc.strerror or exc})"
            ) from None
        self._http.refuse_early = self._refuse_early
        self.host, self.port = self._http.server_address[:2]
        self._thread: threading.Thread | None = None

    def _encode(self, frame: Frame) -> bytes:
        return jpeg_bytes(frame.image, self.quality)

    def url(self, camera_id: str) -> str:
        """The stream's URL for anyone (a place among the `max_readers`)."""
        return f"http://{self.host}:{self.port}/{camera_id}.mjpg"

    def controller_url(self, camera_id: str) -> str:
        """The stream's URL with the server's key: a place kept for the controller."""
        return f"{self.url(camera_id)}?key={self.key}"

    @property
    def urls(self) -> dict[str, str]:
        return {c: self.url(c) for c in self.camera_ids}

    def start(self) -> MjpegServer:
        if self._thread is None:
            self._thread = threading.Thread(
                target=self._http.serve_forever,
                kwargs={"poll_interval": 0.2},
                daemon=True,
                name="mjpeg-server",
            )
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop accepting, end every stream, close the socket."""
        self._stop.set()
        if self._thread is not None:
            self._http.shutdown()
            self._thread.join(5.0)
            self._thread = None
        self._http.server_close()
        for b in self.broadcasts.values():
            b.close()

    def __enter__(self) -> MjpegServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------------ requests
    def index_text(self) -> str:
        """The streams, one line each: camera, URL, readers now / the cap."""
        return "".join(
            f"{c} {self.url(c)} readers {self.broadcasts[c].readers}/{self.max_readers}\n"
            for c in self.camera_ids
        )

    def _shows_key(self, query: str) -> bool:
        given = urllib.parse.parse_qs(query).get("key", [""])[0]
        return hmac.compare_digest(given.encode(), self.key.encode())

    def _serve(self, req: BaseHTTPRequestHandler) -> None:
        path, _, query = req.path.partition("?")
        if path in ("/", "/index.txt"):
            self._reply(req, "text/plain; charset=utf-8", self.index_text().encode())
            return
        name, _, ext = path.lstrip("/").rpartition(".")
        if name not in self.camera_ids or ext not in ("mjpg", "jpg"):
            req.send_error(
                HTTPStatus.NOT_FOUND, f"no such stream; try {self.url(self.camera_ids[0])}"
            )
            return
        try:
            reader = self.broadcasts[name].join(reserved=self._shows_key(query))
        except CameraError as exc:  # the camera cannot be opened
            log.warning("%s: %s", name, exc)
            self._refuse(req, f"camera {name}: {exc}")
            return
        if reader is None:
            self._refuse(req, f"camera {name} serves at most {self.max_readers} readers")
            return
        with reader:
            if ext == "jpg":
                shot = reader.next(READ_TIMEOUT_S)
                if shot is None:
                    self._refuse(req, f"camera {name}: no frame within {READ_TIMEOUT_S:g} s")
                else:
                    self._reply(req, "image/jpeg", shot.data)
                return
            self._stream(req, name, reader)

    def _refuse_early(self, request: socket.socket) -> bool:
        """On accepting: when the client's request has arrived already and asks for a camera
        that serves all the readers it may, answer 503 at once and close (True); else (False)
        the request goes to a handler thread as usual."""
        if _DONTWAIT is None:  # no non-blocking peek on this platform: the handler answers
            return False
        try:
            head = request.recv(1024, socket.MSG_PEEK | _DONTWAIT)
        except OSError:  # nothing yet (BlockingIOError) or gone: the handler finds out
            return False
        m = _REQUEST.match(head)
        if m is None or not head.endswith(b"\r\n\r\n"):
            return False
        broadcast = self.broadcasts.get(m.group(1).decode())
        reserved = self._shows_key((m.group(3) or b"").decode("ascii", "replace"))
        if broadcast is None or not broadcast.refuse(reserved):
            return False
        name = broadcast.camera_id
        body = f"camera {name} serves at most {self.max_readers} readers\n".encode()
        reply = (
            f"HTTP/1.0 503 Service Unavailable\r\nContent-Type: text/plain; charset=utf-8\r\n"
            f"Content-Length: {len(body)}\r\nRetry-After: {RETRY_AFTER_S}\r\n\r\n"
        ).encode() + body
        try:
            request.recv(len(head), _DONTWAIT)  # taken, so closing sends no reset
            request.send(reply, _DONTWAIT)
        except OSError:
            pass
        return True

    @staticmethod
    def _refuse(req: BaseHTTPRequestHandler, why: str) -> None:
        body = (why + "\n").encode()
        try:
            req.send_response(HTTPStatus.SERVICE_UNAVAILABLE)
            req.send_header("Content-Type", "text/plain; charset=utf-8")
            req.send_header("Content-Length", str(len(body)))
            req.send_header("Retry-After", str(RETRY_AFTER_S))
            req.end_headers()
            req.wfile.write(body)
        except OSError:
            pass  # the client went away first

    @staticmethod
    def _reply(req: BaseHTTPRequestHandler, kind: str, body: bytes) -> None:
        req.send_response(HTTPStatus.OK)
        req.send_header("Content-Type", kind)
        req.send_header("Content-Length", str(len(body)))
        req.end_headers()
        req.wfile.write(body)

    def _stream(self, req: BaseHTTPRequestHandler, name: str, reader: Reader) -> None:
        req.send_response(HTTPStatus.OK)
        req.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        req.send_header("Cache-Control", "no-cache")
        req.send_header("Connection", "close")
        req.end_headers()
        # A frame the client's socket cannot take within slow_reader_s ends its stream.
        req.connection.settimeout(self.slow_reader_s)
        while not self._stop.is_set():
            shot = reader.next(READ_TIMEOUT_S)
            if shot is None:
                return  # the camera stalled, died or is closing
            head = (
                f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(shot.data)}"
                f"\r\nX-Timestamp: {shot.t_s:.6f}\r\nX-Frame: {shot.index}\r\n\r\n"
            ).encode()
            try:
                send_parts(req.connection, (head, shot.data, b"\r\n"))
            except TimeoutError:
                with self._count_lock:
                    self.dropped_slow += 1
                log.info(
                    "%s: dropped a reader (%s) that took no frame within %g s",
                    name,
                    req.address_string(),
                    self.slow_reader_s,
                )
                return
            except OSError:
                return  # the client went away
            with self._count_lock:
                self.frames_sent += 1
