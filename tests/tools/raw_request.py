"""One Ndirect request written by hand on a TCP connection of its own, as another terminal or
controller would send it: the tests' view of a robot's listener from outside the run."""

from __future__ import annotations

import socket
from urllib.parse import urlsplit


def exchange(s: socket.socket, packet: bytes) -> bytes:
    """Send `packet` on `s` and read one whole frame back (its length from its header)."""
    s.sendall(packet)
    data = b""
    while len(data) < 3 or len(data) < (data[1] | data[2] << 8) + 4:
        chunk = s.recv(64)
        assert chunk, "connection closed"
        data += chunk
    return data


def request_once(url: str, packet: bytes, timeout_s: float = 5.0) -> bytes:
    """`exchange` on a fresh connection to the listener at socket://host:port `url`."""
    u = urlsplit(url)
    with socket.create_connection((u.hostname, u.port), timeout=timeout_s) as s:
        return exchange(s, packet)
