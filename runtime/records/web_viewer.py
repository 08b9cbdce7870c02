"""rerun's web viewer, served by the `rerun` CLI of the installed rerun-sdk as a child process.

    with WebViewer(bind="127.0.0.1", port=0) as viewer:   # 0: a free port
        print(f"view: {viewer.url}")                      # the page to open in a browser
        Recorder(..., stream_url=viewer.grpc_url)         # the run streams into it live

The child is rerun's own binary (the one `.venv/bin/rerun` wraps: killing the wrapper would
leave the binary listening) started as `rerun --serve-web --bind ADDR --web-viewer-port W
--port 0 [RECORDING.rrd ...]`: a gRPC proxy the run streams to and the page of the viewer that
reads from it, both on ADDR only (the SDK's own `serve_grpc`/`serve_web_viewer` listen on every
interface). Its ports are read back from its log, so port 0 names a real port in the URL.

The child runs in its own process group (a Ctrl-C at the terminal reaches only us, and we end
it) and is told by the kernel to end if we die first (PR_SET_PDEATHSIG: a SIGKILL of ours
leaves nothing behind). `close()` ends the whole group, waits for it, and checks that both ports
are closed; it runs on every exit path through `with`.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TextIO
from urllib.parse import quote

from runtime.arguments import UsageError, within

#: The port of the viewer's page unless --web-port says otherwise (rerun's own default).
DEFAULT_WEB_PORT = 9090
#: Longest wait (s) for the child to listen on both ports, and for it to end when told to.
READY_TIMEOUT_S = 20.0
STOP_TIMEOUT_S = 5.0
#: Lines of the child's log kept to explain a failure.
LOG_LINES = 20
_GRPC_LINE = re.compile(r"Listening for gRPC connections on (\S+):(\d+)")
_WEB_LINE = re.compile(r"Hosting a web-viewer at https?://(\S+?):(\d+)")
_PR_SET_PDEATHSIG = 1
#: Environment variable of the child: the pid of the process that started it.
PARENT_ENV = "MICAD_WEB_VIEWER_PARENT"


class WebViewerError(UsageError):
    """The viewer could not be started (port taken, binary missing) or did not stop (exit 2)."""


def add_web_options(parser: argparse.ArgumentParser, what: str = "the run") -> None:
    """--serve-web, --web-bind ADDR, --web-port P, the same for every command that serves."""
    parser.add_argument(
        "--serve-web",
        action="store_true",
        help=f"serve rerun's web viewer and show {what} in it live (prints `view: URL`)",
    )
    parser.add_argument(
        "--web-bind",
        default="127.0.0.1",
        metavar="ADDR",
        help="with --serve-web: the address the viewer listens on (default 127.0.0.1, this "
        "machine only; 0.0.0.0 for the lab network)",
    )
    parser.add_argument(
        "--web-port",
        type=within("--web-port"),
        default=DEFAULT_WEB_PORT,
        metavar="P",
        help=f"with --serve-web: the viewer page's port (default {DEFAULT_WEB_PORT}; 0: any "
        "free port, the printed URL names it)",
    )


@contextlib.contextmanager
def live_view(
    args: argparse.Namespace, out: TextIO, recordings: Sequence[str | Path] = ()
) -> Iterator[WebViewer | None]:
    """With `args.serve_web`: the viewer started, `view: URL` printed on `out`, and ended (with
    every process and port it opened) however the block ends; a SIGTERM meanwhile unwinds the
    block like Ctrl-C does. Without: None."""
    if not getattr(args, "serve_web", False):
        yield None
        return
    previous = None
    on_main = threading.current_thread() is threading.main_thread()
    if on_main:
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        with WebViewer(bind=args.web_bind, port=args.web_port, recordings=recordings) as viewer:
            print(f"view: {viewer.url}", file=out, flush=True)
            yield viewer
    finally:
        if on_main:
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


def _raise_terminated(signum, frame):
    raise SystemExit(128 + signum)


def rerun_binary() -> Path:
    """The rerun viewer binary shipped in the rerun-sdk wheel (package `rerun_cli`)."""
    import rerun_cli

    path = Path(rerun_cli.__file__).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    if not path.is_file():
        raise WebViewerError(f"{path}: the rerun viewer binary of rerun-sdk is missing")
    return path


def compacted_copies(recordings: Sequence[str | Path], folder: Path) -> list[Path]:
    """Each recording compacted into `folder` by `rerun rrd optimize` (the same data in a few
    dozen chunks instead of thousands: the web viewer takes in about one chunk per frame it
    draws, so a run's file written as it went loads many times faster compacted)."""
    out = []
    for i, path in enumerate(recordings):
        target = Path(folder) / f"{i:02d}-{Path(path).name}"
        done = subprocess.run(
            [str(rerun_binary()), "rrd", "optimize", str(path), "-o", str(target)],
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            env={**os.environ, "NO_COLOR": "1"},
        )
        if done.returncode != 0 or not target.is_file():
            last = (done.stderr.strip().splitlines() or ["nothing said"])[-1]
            raise WebViewerError(f"{path}: rerun could not compact the recording: {last}")
        out.append(target)
    return out


def viewer_url(host: str, web_port: int, grpc_port: int) -> str:
    """The page that opens the stream of the proxy at `host:grpc_port`."""
    return f"http://{host}:{web_port}/?url={quote(grpc_url(host, grpc_port), safe='')}"


def grpc_url(host: str, grpc_port: int) -> str:
    return f"rerun+http://{host}:{grpc_port}/proxy"


def port_free(bind: str, port: int) -> bool:
    """Whether a server could listen on bind:port now (nothing listens there)."""
    family = socket.AF_INET6 if ":" in bind else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as servers do: TIME_WAIT is free
        try:
            s.bind((bind, port))
        except OSError:
            return False
    return True


def port_open(host: str, port: int) -> bool:
    """Whether something accepts TCP connections on host:port."""
    with contextlib.suppress(OSError), socket.create_connection((host, port), timeout=1.0):
        return True
    return False


class WebViewer:
    """rerun's web viewer on `bind`:`port` (0: a free one) and its gRPC proxy on a free port;
    `recordings` (.rrd files) are served too (review of a finished run)."""

    def __init__(
        self,
        *,
        bind: str = "127.0.0.1",
        port: int = DEFAULT_WEB_PORT,
        recordings: Sequence[str | Path] = (),
    ) -> None:
        if not 0 <= int(port) <= 65535:
            raise WebViewerError(f"--web-port {port}: expected a TCP port 0..65535 (0: any free)")
        self.bind = bind
        self.requested_port = int(port)
        self.recordings = tuple(str(p) for p in recordings)
        self.web_port: int | None = None
        self.grpc_port: int | None = None
        self._proc: subprocess.Popen | None = None
        self._log: deque[str] = deque(maxlen=LOG_LINES)
        self._ready = threading.Event()
        self._reader: threading.Thread | None = None

    # -- where it is -------------------------------------------------------------------------
    @property
    def host(self) -> str:
        """The address a browser on this machine uses (loopback when bound to every interface)."""
        return "127.0.0.1" if self.bind in ("0.0.0.0", "::", "") else self.bind

    @property
    def url(self) -> str:
        return viewer_url(self.host, self._port("web"), self._port("grpc"))

    @property
    def grpc_url(self) -> str:
        return grpc_url(self.host, self._port("grpc"))

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def _port(self, which: str) -> int:
        port = self.web_port if which == "web" else self.grpc_port
        if port is None:
            raise WebViewerError("the web viewer is not started")
        return port

    # -- life cycle --------------------------------------------------------------------------
    def start(self) -> WebViewer:
        """Start the child and wait until it listens on both ports (WebViewerError if it does
        not within READY_TIMEOUT_S, with the last lines it logged)."""
        if self.requested_port and not port_free(self.bind, self.requested_port):
            # said before the child starts: it logs the port before it fails to bind it, and
            # the port taken answers, so nothing later tells it from a viewer of its own
            raise WebViewerError(
                f"the rerun web viewer on {self.bind}:{self.requested_port}: the port is in use "
                "(--web-port 0 picks a free one)"
            )
        cmd = [
            str(rerun_binary()),
            "--serve-web",
            "--bind",
            self.bind,
            "--web-viewer-port",
            str(self.requested_port),
            "--port",
            "0",
            *self.recordings,
        ]
        # PARENT_ENV names who started it: a test can find every viewer a process left behind
        env = {**os.environ, "NO_COLOR": "1", "RUST_LOG": "info", PARENT_ENV: str(os.getpid())}
        self._proc = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,  # its own process group: ended as a whole by close()
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
        )
        self._reader = threading.Thread(target=self._read_log, name="rerun-web-log", daemon=True)
        self._reader.start()
        deadline = time.monotonic() + READY_TIMEOUT_S
        if not self._ready.wait(READY_TIMEOUT_S) or not self._accepting(deadline):
            why = self._why()
            self.close()
            raise WebViewerError(f"the rerun web viewer on {self.bind}:{self.requested_port} {why}")
        return self

    def _accepting(self, deadline: float) -> bool:
        """Whether both ports take connections before `deadline` (rerun logs a port before it
        listens on it: the URL is printed only once a browser can open it)."""
        assert self._proc is not None
        while self._proc.poll() is None:
            if all(port_open(self.host, p) for p in (self.web_port, self.grpc_port) if p):
                return True
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)  # polling the child's sockets: it says nothing when they listen
        return False

    def _read_log(self) -> None:
        """Reads the child's log to its end (a full pipe would stall it); takes the ports from it."""
        assert self._proc is not None and self._proc.stdout is not None
        for raw in self._proc.stdout:
            line = raw.decode("utf-8", "replace").rstrip()
            self._log.append(line)
            if (m := _GRPC_LINE.search(line)) is not None:
                self.grpc_port = int(m.group(2))
            elif (m := _WEB_LINE.search(line)) is not None:
                self.web_port = int(m.group(2))
            if self.grpc_port is not None and self.web_port is not None:
                self._ready.set()
        self._ready.set()  # the child ended: nobody waits for ports that never come

    def _why(self) -> str:
        assert self._proc is not None
        code = self._proc.poll()
        last = next((s for s in reversed(self._log) if s.strip()), "")
        state = "did not listen" if code is None else f"exited with status {code}"
        if "in use" in last.lower() or "address" in last.lower():
            state += " (port in use? --web-port 0 picks a free one)"
        return f"{state}: {last or 'nothing logged'}"

    def wait(self) -> int:
        """Block until the child ends (a signal raising in the main thread ends the wait)."""
        assert self._proc is not None
        return self._proc.wait()

    def close(self) -> None:
        """End the child's whole process group (SIGTERM, then SIGKILL past STOP_TIMEOUT_S) and
        check its ports are closed. Idempotent."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        _end_group(proc)
        if self._reader is not None:
            self._reader.join(STOP_TIMEOUT_S)
        if proc.stdout is not None:
            proc.stdout.close()
        still = [p for p in (self.web_port, self.grpc_port) if p and port_open(self.host, p)]
        if still:
            raise WebViewerError(f"the rerun web viewer still listens on port(s) {still}")

    def __enter__(self) -> WebViewer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()


def _end_group(proc: subprocess.Popen) -> None:
    pgid = proc.pid  # start_new_session: the child leads its own group
    for sig in (signal.SIGTERM, signal.SIGKILL):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(pgid, sig)
        try:
            proc.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            continue
        if not _group_alive(pgid):
            return
        deadline = time.monotonic() + STOP_TIMEOUT_S
        while _group_alive(pgid) and time.monotonic() < deadline:
            time.sleep(0.02)  # other members of the group (none today) end after their leader
        if not _group_alive(pgid):
            return
    if _group_alive(pgid):
        raise WebViewerError(f"the rerun web viewer's process group {pgid} did not end")


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _die_with_parent() -> None:
    """In the child before exec: the kernel sends it SIGTERM when this process dies."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
