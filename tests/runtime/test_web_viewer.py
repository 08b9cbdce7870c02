"""The web viewer of `--serve-web`: served on loopback on the ports the printed URL names, the run
streamed into it, and after any end of the run (completed, paused, Ctrl-C, SIGTERM, bad input,
a SIGKILL of ours) nothing it started is running or listening."""

from __future__ import annotations

import http.client
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest
from test_executive import push_plan

from runtime.records.review import review_recording
from runtime.records.web_viewer import PARENT_ENV, WebViewer, WebViewerError, port_open

ROOT = Path(__file__).resolve().parents[2]
OPEN_PLAN = ROOT / "plans" / "examples" / "open.yaml"


def viewer_ports(url: str) -> tuple[str, int, int]:
    """(host, page port, gRPC port) of a printed viewer URL."""
    page = urlsplit(url)
    stream = urlsplit(unquote(page.query.removeprefix("url=")))
    assert stream.scheme == "rerun+http" and stream.path == "/proxy", url
    assert stream.hostname == page.hostname
    return page.hostname, page.port, stream.port


def viewers_started_by(pid: int) -> list[int]:
    """Processes still alive that a `WebViewer` of process `pid` started."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes().split(b"\0")
        except OSError:
            continue  # gone meanwhile, or not ours to read
        if f"{PARENT_ENV}={pid}".encode() in environ:
            found.append(int(entry.name))
    return found


class Served:
    """A `micad` command with --serve-web as a process; its stderr lines as they come."""

    def __init__(self, *args: str, web_port: int = 0) -> None:
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "runtime.cli",
                *args,
                "--serve-web",
                "--web-port",
                str(web_port),
            ],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.err: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def wait_line(self, prefix: str, timeout_s: float = 180.0) -> str:
        """The first stderr line starting with `prefix` (every line before it kept in `err`)."""
        deadline = time.monotonic() + timeout_s
        while True:
            line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            assert line is not None, f"ended without a line {prefix!r}: {self.err}"
            self.err.append(line)
            if line.startswith(prefix):
                return line

    def finish(self, timeout_s: float = 400.0) -> tuple[int, str]:
        out, _ = self.proc.communicate(timeout=timeout_s)
        while (line := self.lines.get(timeout=10)) is not None:
            self.err.append(line)
        return self.proc.returncode, out


def assert_nothing_left(served: Served, url: str) -> None:
    host, page, grpc = viewer_ports(url)
    assert not port_open(host, page) and not port_open(host, grpc), url
    assert viewers_started_by(served.proc.pid) == []


def test_port_0_names_listening_loopback_ports_and_close_ends_the_group():
    viewer = WebViewer(bind="127.0.0.1", port=0).start()
    try:
        host, page, grpc = viewer_ports(viewer.url)
        assert host == "127.0.0.1" and page > 0 and grpc > 0
        assert viewer.grpc_url == f"rerun+http://127.0.0.1:{grpc}/proxy"
        conn = http.client.HTTPConnection(host, page, timeout=10)
        conn.request("GET", "/")
        assert conn.getresponse().status == 200  # the viewer's page
        assert port_open(host, grpc)
        assert viewers_started_by(os.getpid()) == [viewer.pid]
    finally:
        viewer.close()
    assert not port_open(host, page) and not port_open(host, grpc)
    assert viewers_started_by(os.getpid()) == []


def test_a_taken_port_is_one_clear_error_and_leaves_nothing(tmp_path):
    with WebViewer(port=0) as first:
        _, page, _ = viewer_ports(first.url)
        with pytest.raises(WebViewerError, match=f"web viewer on 127.0.0.1:{page}"):
            WebViewer(port=page).start()
        assert viewers_started_by(os.getpid()) == [first.pid]


def test_a_refused_plan_exits_2_and_leaves_nothing(tmp_path):
    plan = push_plan(tmp_path / "push.yaml", dx_m=0.6, n_push=3)
    served = Served("run", str(plan.source), "--speed", "max", "--runs-dir", str(tmp_path))
    url = served.wait_line("view: ").removeprefix("view: ")
    status, _ = served.finish()
    assert status == 2  # its certificate fails: refused in one line, nothing moved
    assert_nothing_left(served, url)


@pytest.mark.parametrize("how", ["completed", "paused", "ctrl-c", "sigterm"])
def test_after_any_end_of_a_served_run_nothing_it_started_listens(tmp_path, how):
    runs = tmp_path / "runs"
    args = ["run", str(OPEN_PLAN), "--speed", "max", "--runs-dir", str(runs)]
    if how == "paused":
        args.append("--open-loop")  # the discs outgrow the slack within a few steps
    served = Served(*args)
    url = served.wait_line("view: ").removeprefix("view: ")
    assert not any(line.startswith("step ") for line in served.err)  # before anything moved
    host, page, grpc = viewer_ports(url)
    assert host == "127.0.0.1" and port_open(host, page) and port_open(host, grpc)
    if how in ("ctrl-c", "sigterm"):
        served.wait_line("step ")  # a step completed: mid-run
        served.proc.send_signal(signal.SIGINT if how == "ctrl-c" else signal.SIGTERM)
    status, _ = served.finish()
    expected = {"completed": 0, "paused": 1, "ctrl-c": 130, "sigterm": 143}[how]
    assert status == expected, served.err[-5:]
    assert_nothing_left(served, url)
    rv = review_recording(next(runs.glob("*/recording.rrd")))
    assert (
        not rv.truncated
        and rv.state
        == {
            "completed": "completed",
            "paused": "paused",
            "ctrl-c": "canceled",
            "sigterm": "canceled",
        }[how]
    )


def test_review_serves_a_finished_run_until_sigterm_then_ends_it(tmp_path):
    runs = tmp_path / "runs"
    done = subprocess.run(
        [sys.executable, "-m", "runtime.cli", "run", str(OPEN_PLAN), "--open-loop"]
        + ["--speed", "max", "--runs-dir", str(runs)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 1, done.stderr  # paused
    served = Served("review", str(next(runs.iterdir())))
    url = served.wait_line("view: ").removeprefix("view: ")
    served.wait_line("micad: serving")
    host, page, grpc = viewer_ports(url)
    assert port_open(host, page) and port_open(host, grpc)
    served.proc.send_signal(signal.SIGTERM)
    status, out = served.finish()
    assert status == 143 and "paused" in out
    assert_nothing_left(served, url)


def test_a_killed_micad_takes_its_viewer_with_it(tmp_path):
    served = Served("review", str(ROOT / "no-such-run"))
    status, _ = served.finish()
    assert status == 2  # bad input: one line, before anything is served
    runs = tmp_path / "runs"
    served = Served("run", str(OPEN_PLAN), "--speed", "1", "--runs-dir", str(runs))
    url = served.wait_line("view: ").removeprefix("view: ")
    served.proc.kill()  # SIGKILL: no clean-up of ours runs; the kernel tells the child
    served.finish()
    host, page, grpc = viewer_ports(url)
    # the kernel ends the child on its own time: its environment goes before its last thread
    # closes the sockets, so wait for both the process and its ports to be gone
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and (
        viewers_started_by(served.proc.pid) or port_open(host, page) or port_open(host, grpc)
    ):
        time.sleep(0.05)
    assert_nothing_left(served, url)
