"""The admission race of issue 12 (item 2), as a repeatable probe over plain blocking sockets.

Controller A connects and is answered; B connects and waits (its gs is buffered by the
listener); A closes (FIN) and B resets at once (SO_LINGER 0 -> RST), in either order, so that
both often reach the listener's event loop in the same iteration. A listener that admitted the
vanished B would refuse every later controller.
"""

from __future__ import annotations

import random
import socket

from drivers.scout.protocol import command
from tests.tools.fault_relay import set_abortive

GS = command("gs").encode()
STATE_PACKET_BYTES = 48


def _recv_exactly(sock: socket.socket, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            break
        data += chunk
    return data


def abortive_cycles(addr: tuple[str, int], cycles: int, seed: int = 0) -> int:
    """Run `cycles` cycles against the listener at `addr`; returns the cycles survived: a cycle
    fails when its A is refused (closed without an answer) or not answered within 3 s."""
    rng = random.Random(seed)
    for i in range(cycles):
        a = socket.create_connection(addr, timeout=3.0)
        try:
            a.sendall(GS)
            if len(_recv_exactly(a, STATE_PACKET_BYTES)) != STATE_PACKET_BYTES:
                a.close()
                return i
        except OSError:
            a.close()
            return i
        b = socket.create_connection(addr, timeout=3.0)
        b.sendall(GS)
        if rng.random() < 0.5:  # vary which of the two the listener's loop sees first
            a.close()
            set_abortive(b)
            b.close()
        else:
            set_abortive(b)
            a.close()
            b.close()
    return cycles
