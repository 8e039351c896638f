"""The MAVLink transport: each episode through a real SITL process in lockstep and the companion.

Same record as the in-process transport (`inprocess.py`), so `--transport mavlink` results can
be compared with in-process ones episode by episode.
"""
from __future__ import annotations

from etgoa.experiments.inprocess_transport import assessment_records, policies_for
from etgoa.experiments.mavlink_episode import run_episode_mavlink
from mission_specs import MissionSpec


def run(spec: MissionSpec, strategy: str, seed: int) -> dict:
    """Transport contract: (spec, strategy, episode seed) -> episode record."""
    kept: list = []
    rec = run_episode_mavlink(spec, policies_for(spec), strategy, seed, keep_agent=kept)
    history = kept[0].core.history if kept and kept[0].core else []
    rec["compute_ms"] = round(sum(a.compute_ms for a in history), 3)
    rec["initial_success_probability"] = (history[0].chosen_assessment.success_probability
                                          if history and history[0].step == 0 else None)
    rec["records"] = assessment_records(history, spec)
    return rec
