"""The MAVLink transport: each episode through a real SITL process in lockstep and the companion.

Same record as the in-process transport (`inprocess.py`), so `--transport mavlink` results can
be compared with in-process ones episode by episode.
"""
from __future__ import annotations

from companion.mavlink_episode import run_episode_mavlink
from sitl_sim.spec import MissionSpec

from .inprocess import policies_for


def run(spec: MissionSpec, strategy: str, seed: int) -> dict:
    """Transport contract: (spec, strategy, episode seed) -> episode record."""
    return run_episode_mavlink(spec, policies_for(spec), strategy, seed)
