"""The agent's view of a mission: what a companion may know, built from a spec.

The truth world is given the whole `MissionSpec`; the agent is given an `AgentView`, which
has no field for what only the truth knows (the events, and the truth's own vehicle
parameters), so the companion cannot read them by accident. Its fields carry the spec's
names so that the model code reads the same for either.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from mission_specs.model.goals import GoalTable
from mission_specs.model.hazards import materialise
from mission_specs.model.seeds import episode_streams
from mission_specs import (
    Assessment,
    Episode,
    Goal,
    HazardSet,
    MissionSpec,
    Policy,
    Vehicle,
    World,
)


@dataclass(frozen=True)
class AgentView:
    name: str
    seed: int  # the spec's seed: with an episode seed it fixes the a-priori map
    world: World  # the task's geometry: grid, geo frame, start, reach radius
    goals: tuple[Goal, ...]
    vehicle: Vehicle  # the agent's model of its vehicle
    prior: HazardSet  # the a-priori map: explicit hazards and generators (never the events)
    episode: Episode  # step budget and delivery budget
    assessment: Assessment
    policy: Policy  # how the goal policies are trained
    belief: Belief  # which map and motion belief the agent keeps, and its priors

    @classmethod
    def of(cls, spec: MissionSpec) -> "AgentView":
        return cls(spec.name, spec.seed, spec.world, spec.goals, spec.vehicle, spec.hazards, spec.episode,
                   spec.assessment, spec.policy, spec.belief)

    @cached_property
    def goal_table(self) -> GoalTable:
        return GoalTable.of(self.goals, self.world.reach_radius)

    def known_map(self, episode_seed: int) -> np.ndarray:
        """The a-priori map of episode `episode_seed`: the initial hazards, drawn as the truth draws them."""
        map_rng = episode_streams(self.seed, episode_seed)[0]
        return materialise(self.prior, self.world, self.goals, map_rng)
