"""The agent's view of a mission: what a companion may know, built from a spec.

The truth world is given the whole `MissionSpec`; the agent is given an `AgentView`, which
has no field for what only the truth knows (the events, the truth's own vehicle parameters, the
seeds that key the truth's map, event and noise draws) nor the spec's name (the label of the
experimental condition), so the companion cannot read them by accident. The a-priori map comes
to the agent as an array (mission_specs.model.chart), its own random draws from a seed that
shares no stream with the truth's (mission_specs.model.seeds.agent_rng). Its fields carry the
spec's names so that the model code reads the same for either.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from mission_specs.model.goals import GoalTable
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
        return cls(spec.world, spec.goals, spec.vehicle, spec.hazards, spec.episode,
                   spec.assessment, spec.policy, spec.belief)

    @cached_property
    def goal_table(self) -> GoalTable:
        return GoalTable.of(self.goals, self.world.reach_radius)
