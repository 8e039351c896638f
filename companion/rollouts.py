"""The world model M and its Monte Carlo rollouts, from which the GOA (`companion.goa`) is scored.

`Model` is the shared transition function over what the agent believes: one map (the certain
belief) or M sampled maps, each with its own motion noise (the probabilistic belief). `simulate`
rolls out every candidate goal at once; only the motion is sequential, the rest is read off the
whole path afterwards.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mission_specs.model.kernel import Grid, MapTables, noise_offsets, step_cells

from companion.map_samples import MapSamples
from companion.sampled_tables import SampledTables


@dataclass
class Model:
    """The world model M: the shared transition function over the agent's believed map."""

    grid: Grid
    next_cell: np.ndarray  # (C, 4)
    policies: np.ndarray  # (G, C) greedy actions
    reach: np.ndarray  # (G, C) bool: within reach of goal g
    action_noise: float
    dust_slip: float
    breaking_hits: int
    fov_radius: float
    tables: MapTables = field(default=None)
    # With a probabilistic belief each rollout drives through one of M sampled maps with its own
    # sampled motion noise: sampled tables (M * C,) and (p_a, p_d) per map; None with a certain map.
    sampled: SampledTables | None = field(default=None)
    noise: tuple[np.ndarray, np.ndarray] | None = field(default=None)
    compiled: bool = False  # the belief tabulates its samples on the compiled path (`belief_kernel`)

    @classmethod
    def for_spec(cls, spec, policies) -> "Model":
        grid = Grid(spec.world.width, spec.world.height)
        xy = grid.cell_xy()
        reach = spec.goal_table.reach_table(xy)
        v = spec.vehicle
        return cls(grid, grid.next_cell_table(), np.asarray(policies), reach, v.action_noise, v.dust_slip,
                   v.breaking_hits, v.fov_radius)

    def set_map(self, hazards: np.ndarray) -> None:
        self.tables = MapTables.build(self.grid, hazards, self.fov_radius)
        self.sampled, self.noise = None, None

    def set_samples(self, samples: MapSamples | SampledTables, action_noise: np.ndarray, dust_slip: np.ndarray) -> None:
        """Drive the next rollouts through sampled maps (or their tables, made already), each with its own (p_a, p_d)."""
        if isinstance(samples, SampledTables):
            self.sampled = samples
        else:
            self.sampled = SampledTables.build(self.grid, samples, self.fov_radius)
        self.noise = (np.asarray(action_noise, float), np.asarray(dust_slip, float))


@dataclass
class Rollouts:
    """Results of N rollouts per candidate goal, columns grouped by goal."""

    goals: np.ndarray  # (G,) goal indices
    n: int  # rollouts per goal
    path: np.ndarray  # (T, G*n) cells after each step
    delivered: np.ndarray  # (G*n,) bool
    final_hits: np.ndarray  # (G*n,)
    reach_step: np.ndarray  # (G*n,) steps to reach (T+1 if never)
    done_step: np.ndarray  # (G*n,) step at which the rollout ended (T if it ran out)
    map_offset: np.ndarray | None = None  # (G*n,) m * C of each rollout's sampled map (None: one map)

    def columns(self, j: int) -> slice:
        return slice(j * self.n, (j + 1) * self.n)


def _first_true(mask: np.ndarray, none: int) -> np.ndarray:
    """Index+1 of the first True along axis 0, or `none` where there is none."""
    any_ = mask.any(axis=0)
    return np.where(any_, mask.argmax(axis=0) + 1, none)


def simulate(model: Model, cell: int, hits: int, goals, n: int, steps: int, budget: int,
             rng: np.random.Generator) -> Rollouts:
    """Roll out M from (cell, hits) for every goal at once: G*n rollouts, `steps` steps.

    Only the motion is sequential; hits, reaching and ending are read off the whole path
    afterwards (what happens after a rollout ends is masked, not simulated differently).
    """
    goals = np.asarray(goals, np.int64)
    G, C = len(goals), model.grid.n_cells
    N = G * n
    offs = np.repeat(goals * C, n).astype(np.int32)
    pol = model.policies.reshape(-1)
    if model.sampled is None:
        t, map_off = model.tables, None
        p_a, p_d = model.action_noise, model.dust_slip
    else:  # rollout i of every goal drives sampled map i mod M: the goals meet the same maps
        t = model.sampled
        map_of = np.tile(np.arange(n) % t.n_maps, G)
        map_off = (map_of * C).astype(np.int32)
        p_a, p_d = model.noise[0][map_of], model.noise[1][map_of]
    u = rng.random((2, steps, N), dtype=np.float32)
    act_off = noise_offsets(u[0], p_a)  # all steps' noise at once, outside the loop
    dust_off = noise_offsets(u[1], p_d)
    path = np.empty((steps + 1, N), np.int32)
    path[0] = cell
    for k in range(steps):
        c = path[k]
        path[k + 1] = step_cells(c, np.take(pol, offs + c), act_off[k], dust_off[k], t.in_dust, model.next_cell,
                                 map_off)
    P = path[1:]
    hits_t = hits + np.cumsum(np.take(t.in_crater, P if map_off is None else P + map_off), axis=0,
                              dtype=np.int32)  # (T, N)
    never = steps + 1
    break_step = _first_true(hits_t >= model.breaking_hits, never)
    reach_step = _first_true(np.take(model.reach.reshape(-1), offs + P), never)
    delivered = (reach_step < break_step) & (reach_step <= budget)
    done_step = np.minimum(np.minimum(reach_step, break_step), steps)
    final_hits = np.minimum(hits_t[done_step - 1, np.arange(N)], model.breaking_hits) if steps else \
        np.full(N, hits)
    return Rollouts(goals, n, P, delivered, final_hits, reach_step, done_step, map_off)
