"""One in-process episode: the truth world and the ET-GOA core, wired by direct calls.

This is the reference the MAVLink transport must reproduce decision for decision: the
same seeds give the same map, the same motion noise and the same rollouts.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable

from companion.core import AssessmentRecord, Decision, EtGoaCore, new_core
from companion.position import PositionEstimator
from mission_specs.model.agent_view import AgentView
from mission_specs.model.chart import a_priori_map
from mission_specs.model.goals import delivered
from mission_specs.model.observation import Observation
from mission_specs import MissionSpec
from sitl_sim.world import DeliveryWorld

# what a record measures of the machine rather than of the episode: the same seed gives other values
TIMING_KEYS = ("compute_ms", "wall_ms", "assess_cpu_ms", "watch_cpu_ms", "core_cpu_ms")


@dataclass
class EpisodeResult:
    seed: int
    strategy: str
    delivered: bool
    broken: bool
    steps: int
    hits: int
    goal: str  # the goal being driven to at the end
    assessments: list[AssessmentRecord] = field(default_factory=list)
    goals_per_step: list[int] = field(default_factory=list)
    watch_cpu_ms: float = 0.0  # process CPU of watching for a trigger (EtGoaCore.watch_cpu_ms)
    core_cpu_ms: float = 0.0  # process CPU of the whole core (reset and every update): belief, watching, assessing

    @property
    def trigger_steps(self) -> list[int]:
        return [a.step for a in self.assessments]

    @property
    def compute_ms(self) -> float:
        return sum(a.compute_ms for a in self.assessments)

    @property
    def assess_cpu_ms(self) -> float:
        return sum(a.cpu_ms for a in self.assessments)

    def summary(self) -> dict:
        return {"seed": self.seed, "strategy": self.strategy, "delivered": self.delivered, "broken": self.broken,
                "steps": self.steps, "hits": self.hits, "goal": self.goal, "assessments": len(self.assessments),
                "trigger_steps": self.trigger_steps, "compute_ms": round(self.compute_ms, 3),
                "assess_cpu_ms": round(self.assess_cpu_ms, 3), "watch_cpu_ms": round(self.watch_cpu_ms, 3),
                "core_cpu_ms": round(self.core_cpu_ms, 3),
                "initial_success_probability": (self.assessments[0].chosen_assessment.success_probability
                                                if self.assessments and self.assessments[0].step == 0 else None)}


def sensed(world: DeliveryWorld, obs: Observation, position: PositionEstimator) -> Observation:
    """The observation as the agent has it: at the cell its position filter estimates from the
    (dust-degraded) reported position, as the companion does with the vehicle's sensor frame."""
    x, y = position.update(*world.measured, obs.in_dust)
    return obs if (x, y) == (obs.x, obs.y) else replace(obs, x=x, y=y)


class SensedWorld:
    """The truth world as the agent senses it: every observation at its position filter's cell."""

    def __init__(self, world: DeliveryWorld, view: AgentView):
        self.world, self.view = world, view

    def reset(self, seed: int, noise_seed: int | None = None) -> Observation:
        obs = self.world.reset(seed, noise_seed)
        self.position = PositionEstimator.for_view(self.view, *self.world.measured)
        return sensed(self.world, obs, self.position)

    def step(self, target) -> Observation:
        return sensed(self.world, self.world.step(target), self.position)


def agent_for(spec: MissionSpec, policies, strategy: str | None, seed: int) -> tuple[EtGoaCore, object]:
    """The agent of episode `seed` and the chart it is issued: all it is given of the mission.

    The core gets the agent's view (no seeds, no condition name), its own generator and the
    a-priori map as an array; nothing here depends on the truth's noise.
    """
    view = AgentView.of(spec)
    return new_core(view, policies, strategy, seed), a_priori_map(spec, seed)


def run_episode(spec: MissionSpec, policies, strategy: str, seed: int,
                on_step: Callable[[Observation, Decision], None] | None = None,
                noise_seed: int | None = None, sensed_world: type[SensedWorld] = SensedWorld) -> EpisodeResult:
    """One episode; `noise_seed` (default `seed`) changes the truth's motion and sensor noise alone.
    `sensed_world`: how the agent senses the truth (default: as the dialect reports it;
    etgoa.experiments.obstacle_sensing.ObstacleWorld: through OBSTACLE_DISTANCE)."""
    core, chart = agent_for(spec, policies, strategy, seed)
    world = sensed_world(DeliveryWorld(spec, policies), core.view)  # the position filter is the agent's
    obs = world.reset(seed, noise_seed)
    c0 = time.process_time()
    dec = core.reset(obs, chart)
    core_cpu = time.process_time() - c0
    goals = [dec.goal]
    if on_step:
        on_step(obs, dec)
    for _ in range(spec.episode.steps):
        obs = world.step(dec.goal)
        if obs.reached or obs.broken:
            if on_step:
                on_step(obs, None)
            break
        c0 = time.process_time()
        dec = core.update(obs)
        core_cpu += time.process_time() - c0
        goals.append(dec.goal)
        if on_step:
            on_step(obs, dec)
    return EpisodeResult(seed, core.strategy, delivered(obs.reached, obs.broken, obs.step, spec.episode.delivery_budget), obs.broken, obs.step, obs.hits,
                         spec.goals[dec.goal].name, list(core.history), goals, core.watch_cpu_ms, core_cpu * 1e3)
