"""One episode over MAVLink: a SITL process in lockstep and the companion agent in this process.

The MAVLink counterpart of `companion.episode.run_episode`, used by
`etgoa experiment --transport mavlink` and the transport-equivalence tests: for the same spec,
strategy and seed both must make the same goal choices at the same steps with the same outcome.
"""
from __future__ import annotations

import os
import socket
import subprocess
import sys

from sitl_sim.spec import MissionSpec

from .agent import Companion
from .vehicle_link import VehicleLink


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_episode_mavlink(spec: MissionSpec, policies, strategy: str, seed: int, sysid: int = 1,
                        timeout_s: float = 120.0) -> dict:
    """Run one lockstep episode through a real SITL process; returns the companion's summary."""
    port = _free_udp_port()
    link = VehicleLink(f"udpin:127.0.0.1:{port}")
    gcs_port = _free_udp_port()
    cmd = [sys.executable, "-m", "companion.cli", "sitl", spec.path, "--companion", f"udpout:127.0.0.1:{port}",
           "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--sysid", str(sysid), "--seed", str(seed), "--lockstep",
           "--speedup", "0"]
    stderr_file = open(os.environ.get("ETGOA_SITL_STDERR", os.devnull), "a")
    proc = subprocess.Popen(cmd, env=dict(os.environ, MAVLINK20="1"), stdout=subprocess.DEVNULL,
                            stderr=stderr_file, text=True)
    agent = Companion(spec, link, f"sysid{sysid}", seed=seed, strategy=strategy, policies=policies)
    try:
        agent.run(timeout_s=min(timeout_s, 30.0), linger_s=0.2,
                  stop=lambda: proc.poll() is not None)
        rec = agent.summary()
        history = agent.core.history if agent.core else []
        rec["compute_ms"] = round(sum(a.compute_ms for a in history), 3)
        rec["initial_success_probability"] = (history[0].chosen_assessment.success_probability
                                              if history and history[0].step == 0 else None)
        rec["records"] = [{"step": a.step, "trigger": a.trigger, "goal": spec.goals[a.chosen].name,
                           "confidence": float(a.chosen_assessment.confidence),
                           "success_probability": float(a.chosen_assessment.success_probability),
                           "compute_ms": round(float(a.compute_ms), 3)} for a in history]
        return rec
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
        agent.close()
        link.close()
        stderr_file.close()
