"""Example-map data for Fig. 1: one episode's truth hazards per phase and the rover's path.

In-process only (it needs the truth world): the initial map, then the map after each
event, with the rover where it stood when the event fired.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from etgoa.experiments.inprocess_episode import run_episode
from etgoa.experiments.inprocess_transport import policies_for
from etgoa.experiments.traces import event_steps
from sitl_sim.world import DeliveryWorld


@dataclass
class Phase:
    title: str
    hazards: np.ndarray  # (K, 4) truth at the start of the phase
    path: np.ndarray  # (n, 2) rover cells during the phase
    rover: tuple[int, int]  # where the phase starts


@dataclass
class ExampleMap:
    name: str
    seed: int
    strategy: str
    start: tuple[int, int]
    goals: list[tuple[str, int, int]]
    reach_radius: float
    fov_radius: float
    size: tuple[int, int]
    delivered: bool
    phases: list[Phase]


def _xy(row) -> tuple[int, int]:
    return int(row[0]), int(row[1])


def example_map(spec, seed: int, strategy: str) -> ExampleMap:
    policies = policies_for(spec)
    path: list[tuple[int, int]] = []
    result = run_episode(spec, policies, strategy, seed, on_step=lambda obs, dec: path.append((obs.x, obs.y)))
    P = np.array(path, int)
    world = DeliveryWorld(spec, policies)
    world.reset(seed)
    events = event_steps(spec)
    ends = [min(e - 1, len(P) - 1) for e in events] + [len(P) - 1]  # rover's index when each event fires
    phases = [Phase("t = 0", world.hazards.copy(), P[: ends[0] + 1], _xy(P[0]))]
    for k, step in enumerate(events):
        world.cell = world.grid.cell(*P[ends[k]])  # events fire before the move of their step
        world.apply_events(step)
        phases.append(Phase(f"after the step-{step} event", world.hazards.copy(),
                            P[ends[k]: ends[k + 1] + 1], _xy(P[ends[k]])))
    w = spec.world
    return ExampleMap(spec.name, seed, strategy, tuple(w.start), [(g.name, g.x, g.y) for g in spec.goals],
                      w.reach_radius, spec.vehicle.fov_radius, (w.width, w.height), result.delivered, phases)
