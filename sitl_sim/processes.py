"""Child processes and their loopback ports, for commands, benchmarks and the MAVLink episode
runner: free ports to hand them, and stopping them politely (SIGTERM, a grace period, SIGKILL)."""
from __future__ import annotations

import socket
import subprocess


def free_port(kind: int = socket.SOCK_DGRAM, host: str = "127.0.0.1") -> int:
    """A loopback port (UDP by default) that was free a moment ago."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def stop(proc: subprocess.Popen | None, grace_s: float = 5.0) -> None:
    """Terminate `proc` and reap it; kill it if it has not exited after `grace_s`."""
    if proc is None or proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(grace_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
