"""Free loopback UDP ports, so several runs (and test sessions) can go side by side."""

from __future__ import annotations

import socket
from contextlib import ExitStack

__all__ = ["free_udp_ports"]


def free_udp_ports(count: int, host: str = "127.0.0.1") -> tuple[int, ...]:
    """Ports the kernel reports free on ``host`` right now, all different.

    Each port is found by binding to port 0 and reading back what the kernel chose; the sockets stay open
    until all ``count`` are chosen, so the ports differ. Another process could still take one before the
    caller binds it: the window is the few milliseconds until the simulator and the companion start.
    """
    if count < 1:
        raise ValueError(f"count: {count} < 1")
    with ExitStack() as stack:
        ports = []
        for _ in range(count):
            sock = stack.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
            sock.bind((host, 0))
            ports.append(int(sock.getsockname()[1]))
        return tuple(ports)
