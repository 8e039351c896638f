"""One episode over MAVLink: a SITL process in lockstep and the companion agent in this process.

The MAVLink counterpart of `etgoa.experiments.inprocess_episode.run_episode`, used by
`etgoa experiment --transport mavlink` and the transport-equivalence tests: for the same spec,
strategy and seed both must make the same goal choices at the same steps with the same outcome.

An episode that does not end (the SITL process exited early, or nothing happened for
`timeout_s`) raises `EpisodeError` with the SITL's last output: a truncated episode must never
pass for a result.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

from companion.live import Companion, CompanionSettings
from companion.vehicle_link import VehicleLink
from mission_specs import MissionSpec
from etgoa_msgs.ports import free_port
from etgoa.processes import stop


class EpisodeError(RuntimeError):
    """A MAVLink episode did not reach its end: why, at which step, and the SITL's stderr tail."""



def sitl_command(spec_path: str, companion_port: int, gcs_port: int, sysid: int, seed: int,
                 speedup: float = 0.0, lockstep: bool = True, extra: tuple[str, ...] = ()) -> list[str]:
    """`etgoa sitl` sending its onboard stream to a companion listening on `companion_port`; `extra`
    flags go on its command line (e.g. --obstacle-distance)."""
    return [sys.executable, "-m", "etgoa.cli", "sitl", str(spec_path), "--companion",
            f"udpout:127.0.0.1:{companion_port}", "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--sysid", str(sysid),
            "--seed", str(seed), "--speedup", str(speedup)] + (["--lockstep"] if lockstep else []) + list(extra)


def _tail(f, n: int = 800) -> str:
    f.flush()
    f.seek(0)
    return f.read().decode("utf-8", "replace")[-n:]


def _sitl_gone(proc, deadline: float, every_s: float = 0.1):
    """The companion loop's `stop`: the SITL exited, or the episode's time is up. The loop asks at
    every message, mid-step too; `proc.poll()` is a system call (wait4), where a loaded machine
    takes the CPU away, so the process is asked at most every `every_s`."""
    next_poll = [0.0]

    def stop() -> bool:
        now = time.monotonic()
        if now >= next_poll[0]:
            next_poll[0] = now + every_s
            proc.poll()
        return proc.returncode is not None or now > deadline
    return stop


def run_episode_mavlink(spec: MissionSpec, policies, strategy: str, seed: int, sysid: int = 1,
                        timeout_s: float = 120.0, feed=None, keep_agent: list | None = None,
                        on_start=None, hooks=None) -> dict:
    """Run one lockstep episode through a real SITL process; returns the companion's summary.

    `timeout_s` bounds the whole episode. `keep_agent`, a list, receives the Companion (for
    its core's history); `on_start(proc)` is called with the SITL process once it is started;
    `hooks` go to the Companion (bench/agent_bench.py times it through them).
    """
    port = free_port()
    link = VehicleLink(f"udpin:127.0.0.1:{port}")
    try:
        settings = CompanionSettings.of(spec, f"sysid{sysid}", seed=seed, strategy=strategy,
                                        policies=policies)
        agent = Companion(settings, link, feed=feed, hooks=hooks)
    except BaseException:
        link.close()
        raise
    if keep_agent is not None:
        keep_agent.append(agent)
    cmd = sitl_command(spec.path, port, free_port(), sysid, seed)
    err_path = os.environ.get("ETGOA_SITL_STDERR")
    stderr_file = open(err_path, "a+b") if err_path else tempfile.TemporaryFile()
    proc = subprocess.Popen(cmd, env=dict(os.environ, MAVLINK20="1"), stdout=subprocess.DEVNULL,
                            stderr=stderr_file)
    deadline = time.monotonic() + timeout_s
    try:
        if on_start:
            on_start(proc)
        outcome = agent.run(timeout_s=min(timeout_s, 30.0), linger_s=0.2, stop=_sitl_gone(proc, deadline))
        if agent.outcome is None:
            why = (f"the SITL exited with code {proc.returncode}" if proc.poll() is not None
                   else f"no end after {timeout_s:.0f} s")
            raise EpisodeError(f"episode seed {seed} ({strategy}) did not end: {why}; the companion was at step "
                               f"{agent.last_step} ({outcome}); SITL stderr: {_tail(stderr_file)}")
        return agent.summary()
    finally:
        stop(proc)
        agent.close()
        link.close()
        stderr_file.close()
