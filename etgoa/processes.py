"""Stopping child processes politely (SIGTERM, a grace period, SIGKILL), for commands, benchmarks
and the MAVLink episode runner."""
from __future__ import annotations

import subprocess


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
