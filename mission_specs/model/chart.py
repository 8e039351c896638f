"""The chart a mission is issued with: its a-priori hazard map, drawn on the truth's side.

The chart is the truth's initial map, drawn from the truth's map stream, which goes on to draw
the events and spawns. So whoever issues the chart holds the truth's keys, and the agent must not:
it is handed the chart as an array (EtGoaCore.reset), never the seeds that drew it.
"""
from __future__ import annotations

import numpy as np

from mission_specs.model.hazards import materialise
from mission_specs.model.seeds import truth_streams
from mission_specs import MissionSpec


def a_priori_map(spec: MissionSpec, episode_seed: int) -> np.ndarray:
    """The (K, 4) a-priori map of episode `episode_seed`: the initial hazards, as the truth draws them."""
    map_rng = truth_streams(spec.seed, episode_seed)[0]
    return materialise(spec.hazards, spec.world, spec.goals, map_rng)
