"""The truth world for one episode: the spec's hazards, its events, one vehicle.

It steps the shared kernel (`mission_specs.model.kernel`) with N = 1 on the truth map; only this
module applies the spec's events, which the agent never sees, and it moves the truth's vehicle
(`spec.truth_vehicle`: `[vehicle]` with the spec's `[truth]` overrides), not the agent's model.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mission_specs.model.goals import in_reach
from mission_specs.model.navigation import line_policy
from mission_specs.model.hazards import KIND_CODE, apply_event, materialise
from mission_specs.model.kernel import (
    Grid,
    MapTables,
    detections,
    greedy_action_towards,
    transition_one,
)
from mission_specs.model.observation import Observation
from mission_specs.model.seeds import truth_streams
from mission_specs import MissionSpec


@dataclass
class DeliveryWorld:
    """The truth world for one episode: hazards, events, one vehicle. Gymnasium-like contract.

    reset(seed) -> Observation;  step(target) -> Observation, where target is a goal index,
    an (x, y) cell, or None (hold: time passes, the vehicle stays).
    """

    spec: MissionSpec
    policies: np.ndarray  # (G, C) greedy action per goal and cell
    grid: Grid = field(init=False)
    next_cell: np.ndarray = field(init=False)

    def __post_init__(self):
        w = self.spec.world
        self.grid = Grid(w.width, w.height)
        self.next_cell = self.grid.next_cell_table()
        self._reported: tuple = (None, [])  # (the hazards array, its rows' Hazards as made) the sensor reports from

    # -- episode
    def reset(self, seed: int = 0, noise_seed: int | None = None) -> Observation:
        """Episode `seed`; `noise_seed` (default: `seed`) keys the vehicle's slip and the sensor's noise
        alone, so the same map and events can meet other noise."""
        self.seed = seed
        map_rng, self.motion_rng, self.sensor_rng = truth_streams(self.spec.seed, seed)
        if noise_seed is not None and noise_seed != seed:
            _, self.motion_rng, self.sensor_rng = truth_streams(self.spec.seed, noise_seed)
        self.initial_hazards = materialise(self.spec.hazards, self.spec.world, self.spec.goals, map_rng)
        # Events are drawn now, from the map stream, so they do not depend on the path taken.
        self.event_maps = [(e, materialise(e.hazards, self.spec.world, self.spec.goals, map_rng)) for e in self.spec.events]
        self.spawned = self._draw_spawns(map_rng)  # step -> (K, 4): random appearances, drawn now for the same reason
        # the steps anything is scheduled for: most steps have none, and then there is nothing to look through
        self._event_steps = {e.step for e, _ in self.event_maps} | set(self.spawned)
        self._set_map(self.initial_hazards)
        sx, sy = self.spec.world.start
        self.t = 0
        self.fired: list = []
        self.cell = self.grid.cell(sx, sy)
        self.hits = 0
        self.broken = False
        self.reached = False
        self._line = None  # (goal, its straight-line table) while the truth navigates by straight lines
        return self._observe(crater_hit=False, target=None)

    def _set_map(self, hazards: np.ndarray) -> None:
        self.hazards = hazards
        self.tables = MapTables.build(self.grid, hazards, self.spec.truth_vehicle.fov_radius)

    @property
    def xy(self) -> tuple[int, int]:
        x, y = self.grid.xy(self.cell)
        return int(x), int(y)

    @property
    def done(self) -> bool:
        return self.broken or self.reached

    def continue_after_reach(self) -> None:
        """A mission goes on past a reached waypoint: clear the flag so stepping may continue."""
        self.reached = False

    def respec(self, spec: MissionSpec) -> None:
        """Step on with changed parameters (the SITL's PARAM_SET); the FOV tables follow the FOV radius."""
        fov_changed = spec.truth_vehicle.fov_radius != self.spec.truth_vehicle.fov_radius
        self.spec = spec
        if fov_changed:
            self._set_map(self.hazards)

    def apply_events(self, step: int) -> list:
        """Apply the events scheduled for `step`; hazards covering the vehicle's cell are not placed."""
        fired = []
        if step not in self._event_steps:
            return fired
        for ev, drawn in self.event_maps:
            if ev.step != step:
                continue
            x, y = self.xy
            if ev.action != "remove" and len(drawn):
                d = np.hypot(drawn[:, 0] - x, drawn[:, 1] - y)
                drawn = drawn[d >= drawn[:, 2]]
            self._set_map(apply_event(self.hazards, ev.action, drawn, ev.kinds))
            fired.append(ev)
        new = self.spawned.get(step)
        if new is not None:
            x, y = self.xy
            new = new[np.hypot(new[:, 0] - x, new[:, 1] - y) >= new[:, 2]]  # never onto the rover's cell
            if len(new):  # only the new hazards are tabulated: a spawn costs cells x new, not a rebuild
                t, add = self.tables, MapTables.build(self.grid, new, self.spec.vehicle.fov_radius)
                self.hazards = np.vstack([self.hazards, new])
                self.tables = MapTables(self.hazards, t.in_crater | add.in_crater, t.in_dust | add.in_dust,
                                        t.craters_fov + add.craters_fov, t.dust_fov + add.dust_fov)
        return fired

    def _draw_spawns(self, rng: np.random.Generator) -> dict[int, np.ndarray]:
        """Poisson(rate) hazards per step of each [[spawns]] entry, on uniformly drawn cells."""
        out: dict[int, list] = {}
        w = self.spec.world
        for sp in self.spec.spawns:
            steps = np.arange(sp.first_step, min(sp.last_step, self.spec.episode.steps) + 1)
            counts = rng.poisson(sp.rate, len(steps))
            total = int(counts.sum())
            xs, ys = rng.integers(0, w.width, total), rng.integers(0, w.height, total)
            rows = np.column_stack([xs, ys, np.full(total, sp.radius), np.full(total, KIND_CODE[sp.kind])]).astype(float)
            for step, chunk in zip(np.repeat(steps, counts), rows):
                out.setdefault(int(step), []).append(chunk)
        return {k: np.array(v) for k, v in out.items()}

    def commanded_action(self, target) -> int | None:
        if not isinstance(target, (int, np.integer)):
            self._line = None  # held or sent elsewhere: driving to a goal again starts a new leg
        if target is None:
            return None
        x, y = self.xy
        if isinstance(target, (int, np.integer)):
            g = int(target)
            if self.spec.truth_vehicle.navigation == "straight":
                if self._line is None or self._line[0] != g:  # a goal given anew: its leg starts here
                    goal = self.spec.goals[g]
                    self._line = (g, line_policy(self.grid, (goal.x, goal.y), self.xy))
                return int(self._line[1][self.cell])
            return int(self.policies[g, self.cell])
        return greedy_action_towards(x, y, int(target[0]), int(target[1]))

    def step(self, target) -> Observation:
        """Advance one grid step: events for the new step, then the move, then the sensors."""
        if self.done:
            raise RuntimeError("episode is over; call reset()")
        self.t += 1
        self.fired = self.apply_events(self.t)  # the events of this step, for whoever reports them
        a = self.commanded_action(target)
        u = self.motion_rng.random(2)  # drawn every step, held or not, so the clock alone fixes the stream
        crater_hit = False
        v = self.spec.truth_vehicle
        if a is not None:
            u_act, u_dust = u.tolist()
            self.cell = transition_one(self.cell, a, u_act, u_dust, self.tables.in_dust, self.next_cell,
                                       v.action_noise, v.dust_slip)
            crater_hit = bool(self.tables.in_crater[self.cell])
            self.hits += int(crater_hit)
        self.broken = self.hits >= v.breaking_hits
        return self._observe(crater_hit, target)

    def within_reach(self, target, x: int, y: int) -> bool:
        """The reach rule for a target: a goal index or an (x, y) cell."""
        if isinstance(target, (int, np.integer)):
            return self.spec.goal_table.within_reach(int(target), x, y)
        return bool(in_reach(float(np.hypot(x - target[0], y - target[1])), self.spec.world.reach_radius))

    def _observe(self, crater_hit: bool, target) -> Observation:
        x, y = self.xy
        reached = False
        if target is not None and not self.broken:
            reached = self.within_reach(target, x, y)
        self.reached = reached
        v = self.spec.truth_vehicle
        in_dust = bool(self.tables.in_dust[self.cell])
        craters, dust = int(self.tables.craters_fov[self.cell]), int(self.tables.dust_fov[self.cell])
        if self._reported[0] is not self.hazards:  # every change of the map replaces the array
            self._reported = (self.hazards, [None] * len(self.hazards))
        seen = detections(self.hazards, x, y, v.fov_radius, self._reported[1])
        # Dust degrades the sensors (the paper's dust zones): the position fix scatters and hazards in
        # view may go unreported. Both draw from the sensor stream, position first, and only when
        # the truth says so, so a spec without sensor noise keeps every stream as it was.
        self.measured = self._measure_position(x, y, in_dust, v.dust_position_noise_m / self.spec.world.cell_size_m)
        if in_dust and v.dust_miss > 0 and seen:
            kept = self.sensor_rng.random(len(seen)) >= v.dust_miss
            seen = tuple(h for h, k in zip(seen, kept) if k)
            craters = sum(h.kind == "crater" for h in seen)
            dust = len(seen) - craters
        return Observation(
            step=self.t, x=x, y=y, craters=craters, dust=dust,
            hits=self.hits, in_dust=in_dust, crater_hit=crater_hit,
            detections=seen, reached=reached, broken=self.broken,
        )

    def _measure_position(self, x: int, y: int, in_dust: bool, sigma_cells: float) -> tuple[float, float]:
        """What the position sensor reports, in cells: the true cell, plus N(0, sigma) per axis inside
        dust. Single precision, as the vehicle's sensor frame carries it, so every transport sees the
        same numbers."""
        if in_dust and sigma_cells > 0:
            nx, ny = self.sensor_rng.normal(0.0, sigma_cells, 2)
            return float(np.float32(x + nx)), float(np.float32(y + ny))
        return float(x), float(y)
