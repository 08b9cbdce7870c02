"""Simulated cameras served as MJPEG over HTTP, the way IP cameras serve their streams, so
`cv2.VideoCapture("http://127.0.0.1:PORT/cam-1.mjpg")` (and `open_camera`) reads them.

    GET /                 a plain-text list of the streams
    GET /<camera>.mjpg    multipart/x-mixed-replace stream of JPEG frames, one per frame tick
    GET /<camera>.jpg     one JPEG frame

Each connection opens its own simulated camera source (`SimCameraFactory.open`), which renders a
frame at every tick of the camera's fps while the client reads; 16-bit renders are sent as their
top 8 bits (JPEG is 8-bit). The server listens on loopback unless told otherwise, one thread
per connection (`http.server.ThreadingHTTPServer`).
"""

from __future__ import annotations

import logging
import threading
import time
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import cv2
import numpy as np

from drivers.camera.errors import CameraError

log = logging.getLogger("micad.sim.mjpeg")

BOUNDARY = "micadframe"
#: A client gets no frame for this long (s) -> the stream is ended.
READ_TIMEOUT_S = 5.0


def jpeg_bytes(image: np.ndarray, quality: int) -> bytes:
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise CameraError("OpenCV could not encode a frame as JPEG")
    return buf.tobytes()


class MjpegServer:
    """Serves every camera of `factory` (a `SimCameraFactory`) on http://host:port/."""

    def __init__(self, factory, host: str = "127.0.0.1", port: int = 0, quality: int = 90):
        self.factory = factory
        self.quality = quality
        self.camera_ids = [c.id for c in factory.rig.cameras]
        self._stop = threading.Event()
        self.frames_sent = 0
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.0"

            def log_message(self, fmt, *args):  # the log, not stderr
                log.debug("%s " + fmt, self.address_string(), *args)

            def do_GET(self):  # noqa: N802 - http.server's name
                server._serve(self)

        try:
            self._http = ThreadingHTTPServer((host, port), Handler)
        except OSError as exc:
            raise CameraError(
                f"cannot serve the cameras on {host}:{port} ({exc.strerror or exc})"
            ) from None
        self._http.daemon_threads = True
        self.host, self.port = self._http.server_address[:2]
        self._thread: threading.Thread | None = None

    def url(self, camera_id: str) -> str:
        return f"http://{self.host}:{self.port}/{camera_id}.mjpg"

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

    def __enter__(self) -> MjpegServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------------ requests
    def _serve(self, req: BaseHTTPRequestHandler) -> None:
        path = req.path.split("?", 1)[0]
        if path in ("/", "/index.txt"):
            body = "".join(f"{c} {self.url(c)}\n" for c in self.camera_ids).encode()
            self._reply(req, "text/plain; charset=utf-8", body)
            return
        name, _, ext = path.lstrip("/").rpartition(".")
        if name not in self.camera_ids or ext not in ("mjpg", "jpg"):
            req.send_error(
                HTTPStatus.NOT_FOUND, f"no such stream; try {self.url(self.camera_ids[0])}"
            )
            return
        source = self.factory.open(name, time.monotonic)
        try:
            if ext == "jpg":
                frame = source.read(READ_TIMEOUT_S)
                self._reply(req, "image/jpeg", jpeg_bytes(frame.image, self.quality))
                return
            self._stream(req, source)
        except CameraError as exc:
            log.warning("%s: %s", name, exc)
        finally:
            source.close()

    @staticmethod
    def _reply(req: BaseHTTPRequestHandler, kind: str, body: bytes) -> None:
        req.send_response(HTTPStatus.OK)
        req.send_header("Content-Type", kind)
        req.send_header("Content-Length", str(len(body)))
        req.end_headers()
        req.wfile.write(body)

    def _stream(self, req: BaseHTTPRequestHandler, source) -> None:
        req.send_response(HTTPStatus.OK)
        req.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        req.send_header("Cache-Control", "no-cache")
        req.send_header("Connection", "close")
        req.end_headers()
        while not self._stop.is_set():
            frame = source.read(READ_TIMEOUT_S)
            data = jpeg_bytes(frame.image, self.quality)
            head = (
                f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(data)}\r\n"
                f"X-Timestamp: {frame.t_s:.6f}\r\n\r\n"
            ).encode()
            try:
                req.wfile.write(head + data + b"\r\n")
                req.wfile.flush()
            except (BrokenPipeError, ConnectionResetError, OSError):
                return  # the client went away
            self.frames_sent += 1
