"""The belief family: what the core reads of the agent's belief, and the one place a spec picks it.

    certain        the paper's: the a-priori map, corrected only in view (`BeliefMap`); the
                   rollouts drive that one map with the [vehicle] motion noise
    probabilistic  `ProbabilisticBelief`: the map belief (`MapBelief`) and, with `motion =
                   "learnt"`, the motion belief (`MotionBelief`), sampled afresh at every assessment

The core never asks which kind it holds: each belief loads the model's next rollouts itself.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from mission_specs.model.agent_view import AgentView

from companion.certain_belief import BeliefMap
from companion.map_belief import MapBelief, MapPrior
from companion.motion_belief import MotionBelief
from companion.rollouts import Model


class Belief(Protocol):
    """What the agent believes of the world it drives through, corrected from what the sensor reports."""

    motion: MotionBelief | None  # the motion noise learnt from the steps taken; None: the [vehicle] values

    @property
    def hazards(self) -> np.ndarray:
        """The most likely map, (K, 4) rows x, y, r, kind: what the operators are shown."""

    @property
    def out_of_date(self) -> bool:
        """Whether what the sensor reported has contradicted the a-priori map so far."""

    def update(self, x: float, y: float, detections, blind: bool = False, step: int | None = None) -> bool:
        """Fold step `step`'s detections in (`blind`: the sensor may have missed some); True if it changed."""

    def load(self, model: Model, rng: np.random.Generator) -> None:
        """Give the model what the next assessment's rollouts drive through."""


@dataclass
class ProbabilisticBelief:
    """Maps drawn from the map belief and motion noise from the motion belief, both per assessment."""

    map_belief: MapBelief
    motion: MotionBelief | None
    n_maps: int  # [belief] map_samples

    @property
    def hazards(self) -> np.ndarray:
        return self.map_belief.hazards

    @property
    def out_of_date(self) -> bool:
        return self.map_belief.out_of_date

    def update(self, x: float, y: float, detections, blind: bool = False, step: int | None = None) -> bool:
        return self.map_belief.update(x, y, detections, blind, step)

    def load(self, model: Model, rng: np.random.Generator) -> None:
        M = self.n_maps
        # the compiled path tabulates straight from the belief (`companion.belief_kernel`), no samples between
        drawn = self.map_belief.sampled_tables(M, rng) if model.compiled else self.map_belief.sample(M, rng)
        if self.motion is not None:
            p_a, p_d = self.motion.sample(M, rng)
        else:
            p_a, p_d = np.full(M, model.action_noise), np.full(M, model.dust_slip)
        model.set_samples(drawn, p_a, p_d)


def belief_for(view: AgentView, model: Model) -> Callable[[np.ndarray], Belief]:
    """A maker of the belief the spec's [belief] names, from an a-priori map: a fresh one at every start
    or resume, each of the same kind and priors."""
    v, b = view.vehicle, view.belief
    if b.kind == "certain":
        return lambda known_hazards: BeliefMap(known_hazards, v.fov_radius)
    if b.kind != "probabilistic":
        raise ValueError(f"unknown belief {b.kind!r}")
    prior, size = MapPrior.of(b), (model.grid.width, model.grid.height)

    def fresh(known_hazards: np.ndarray) -> ProbabilisticBelief:
        motion = MotionBelief(v.action_noise, v.dust_slip, b.motion_strength, b.motion_dust_strength,
                              b.motion_shift, b.motion_dust_shift, b.motion_components) if b.motion == "learnt" else None
        return ProbabilisticBelief(MapBelief(known_hazards, v.fov_radius, size, prior, view.goal_table.xy,
                                             model.compiled), motion,
                                   b.map_samples)
    return fresh
