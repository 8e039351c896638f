"""Stopping child processes politely (SIGTERM, a grace period, SIGKILL), for commands, benchmarks
and the MAVLink episode runner; and a process tree read from /proc (Linux), for the benchmarks and
the tests that check no child is left behind."""
from __future__ import annotations

import subprocess
from pathlib import Path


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


def children(pid: int) -> list[int]:
    """The pids whose parent is `pid` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(d.name))
            except (OSError, IndexError, ValueError):
                pass
    return out


def running(pid: int) -> bool:
    """True while `pid` exists and is not a zombie (one that exited, its status not yet read)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def cmdline(pid: int) -> list[str]:
    """The argument vector of `pid` ([] once it is gone)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return []


def memory_kib(pid: int) -> dict[str, int]:
    """Resident memory of `pid` from /proc/<pid>/status, in KiB: VmRSS (now) and VmHWM (its peak);
    {} once it is gone."""
    try:
        lines = Path(f"/proc/{pid}/status").read_text().splitlines()
    except OSError:
        return {}
    out = {}
    for line in lines:
        name, _, value = line.partition(":")
        if name in ("VmRSS", "VmHWM"):
            out[name] = int(value.split()[0])
    return out
