"""Loopback ports to hand to a process or a session: one helper for every command, test and bench."""
from __future__ import annotations

import socket

LOOPBACK = "127.0.0.1"


def free_port(kind: int = socket.SOCK_DGRAM, host: str = LOOPBACK) -> int:
    """A port (UDP by default) that was free a moment ago; the caller binds or hands it on at once."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def free_tcp_endpoint(host: str = LOOPBACK) -> str:
    """A zenoh endpoint `tcp/<host>:<port>` with a port that was free a moment ago."""
    return f"tcp/{host}:{free_port(socket.SOCK_STREAM, host)}"
