"""The delivery world: one batch-first transition function for the truth and the model.

Cells are flat indices c = x * height + y. For a hazard map, `MapTables` precomputes per
cell what a step needs (inside a crater, inside dust, hazards in view), so stepping N
rollouts is a handful of array lookups. The truth world (`DeliveryWorld`) is the case
N = 1 of the same kernel; the companion's model calls the kernel with its belief map.

Randomness is explicit: the kernel takes two uniforms per rollout and step, drawn by the
caller from its own seeded generator, which is what makes batch == scalar testable.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .hazards import CRATER, DUST, apply_event, as_hazards, materialise
from .spec import Hazard, MissionSpec

# Actions: 0 +x, 1 -x, 2 +y, 3 -y (the paper's 4-connected grid)
ACTIONS = np.array([[1, 0], [-1, 0], [0, 1], [0, -1]], dtype=np.int64)
N_ACTIONS = 4


@dataclass(frozen=True)
class Grid:
    width: int
    height: int

    @property
    def n_cells(self) -> int:
        return self.width * self.height

    def cell(self, x: int, y: int) -> int:
        return int(x) * self.height + int(y)

    def xy(self, c):
        return np.divmod(c, self.height)

    def cell_xy(self) -> np.ndarray:
        """(C, 2) coordinates of every cell."""
        xs, ys = np.divmod(np.arange(self.n_cells), self.height)
        return np.column_stack([xs, ys]).astype(float)

    def next_cell_table(self) -> np.ndarray:
        """(C, 4) successor of each cell under each action; moves off the grid stay put."""
        xy = self.cell_xy().astype(np.int64)
        nxt = xy[:, None, :] + ACTIONS[None, :, :]
        nxt[..., 0] = np.clip(nxt[..., 0], 0, self.width - 1)
        nxt[..., 1] = np.clip(nxt[..., 1], 0, self.height - 1)
        return (nxt[..., 0] * self.height + nxt[..., 1]).astype(np.int32)


@dataclass
class MapTables:
    """Per-cell lookups for one hazard map.

    in_crater[c]  any crater with |c - centre| < r           (a hit when entering c)
    in_dust[c]    any dust zone with |c - centre| < r        (actions may slip from c)
    fov_count[m][c]  hazards of kind m with |c - centre| <= r + fov   (the sensor's counts)
    """

    hazards: np.ndarray
    in_crater: np.ndarray
    in_dust: np.ndarray
    craters_fov: np.ndarray
    dust_fov: np.ndarray

    @classmethod
    def build(cls, grid: Grid, hazards: np.ndarray, fov_radius: float) -> "MapTables":
        xy = grid.cell_xy()
        C = grid.n_cells
        in_crater = np.zeros(C, bool)
        in_dust = np.zeros(C, bool)
        cfov = np.zeros(C, np.int32)
        dfov = np.zeros(C, np.int32)
        if len(hazards):
            d = np.sqrt(((xy[:, None, :] - hazards[None, :, :2]) ** 2).sum(axis=2))  # (C, K)
            r = hazards[:, 2]
            kind = hazards[:, 3].astype(int)
            inside = d < r
            view = d <= r + fov_radius
            in_crater = inside[:, kind == CRATER].any(axis=1)
            in_dust = inside[:, kind == DUST].any(axis=1)
            cfov = view[:, kind == CRATER].sum(axis=1).astype(np.int32)
            dfov = view[:, kind == DUST].sum(axis=1).astype(np.int32)
        return cls(hazards, in_crater, in_dust, cfov, dfov)


def noise_offsets(u, p):
    """Action offsets from uniforms: with probability p one of the other three actions.

    On the ring of 4 actions "one of the other three" is an offset 1, 2 or 3; one uniform
    serves both draws: u < p selects, and u / p (uniform on [0, 1) given the selection)
    picks the offset. Vectorized over any shape, so rollouts draw all steps at once.
    """
    u = np.asarray(u)
    if p <= 0.0:
        return np.zeros(u.shape, np.int32)
    off = np.minimum((u * (3.0 / p)).astype(np.int32), 2) + 1
    return np.where(u < p, off, 0).astype(np.int32)


def step_cells(cells, actions, act_offset, dust_offset, in_dust, next_cell):
    """The move: actuation noise everywhere, then inside dust a second slip of the result."""
    a = (actions + act_offset + np.take(in_dust, cells) * dust_offset) & (N_ACTIONS - 1)
    return np.take(next_cell.reshape(-1), cells * N_ACTIONS + a)


def transition(cells, actions, u_act, u_dust, in_dust, next_cell, action_noise, dust_slip):
    """One step of N vehicles: cells (N,), commanded actions (N,), two uniforms each -> new cells.

    Actuation noise (action_noise) applies everywhere; inside dust the (possibly already
    perturbed) action slips again with probability dust_slip. Hits, counts and reaching
    are read off the new cells by the caller from MapTables, so the kernel does only what
    must be sequential.
    """
    return step_cells(cells, actions, noise_offsets(u_act, action_noise), noise_offsets(u_dust, dust_slip),
                      in_dust, next_cell)


def greedy_action_towards(x: int, y: int, tx: int, ty: int) -> int:
    """The rule for a target that is no spec goal: step along the axis with the larger gap."""
    dx, dy = tx - x, ty - y
    if dx == 0 and dy == 0:
        return 0
    if abs(dx) >= abs(dy):
        return 0 if dx > 0 else 1
    return 2 if dy > 0 else 3


def detections(hazards: np.ndarray, x: float, y: float, fov_radius: float) -> tuple[Hazard, ...]:
    """Hazards the sensor reports from (x, y): every hazard with distance <= r + fov."""
    if not len(hazards):
        return ()
    d = np.hypot(hazards[:, 0] - x, hazards[:, 1] - y)
    return as_hazards(hazards[d <= hazards[:, 2] + fov_radius])


@dataclass(frozen=True)
class Observation:
    """What the vehicle's sensors report after a step (the paper's s = (x, y, s_c, s_z) + more)."""

    step: int
    x: int
    y: int
    craters: int  # craters in FOV
    dust: int  # dust zones in FOV
    hits: int  # crater hits so far
    in_dust: bool
    crater_hit: bool  # this step entered a crater
    detections: tuple[Hazard, ...] = ()
    reached: bool = False  # within reach of the current target goal
    broken: bool = False


def episode_streams(spec_seed: int, episode_seed: int):
    """Independent generators for one episode: (map, motion, model, sensor noise).

    The map stream depends only on the seeds, so every strategy meets the same world
    instance (the paired design); the model stream feeds the companion's rollouts.
    """
    ss = np.random.SeedSequence([int(spec_seed), int(episode_seed)])
    return [np.random.default_rng(s) for s in ss.spawn(4)]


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
        self.goal_xy = np.array([(g.x, g.y) for g in self.spec.goals], float)

    # -- episode
    def reset(self, seed: int = 0) -> Observation:
        self.seed = seed
        map_rng, self.motion_rng, _, self.sensor_rng = episode_streams(self.spec.seed, seed)
        self.initial_hazards = materialise(self.spec.hazards, self.spec, map_rng)
        # Events are drawn now, from the map stream, so they do not depend on the path taken.
        self.event_maps = [(e, materialise(e.hazards, self.spec, map_rng)) for e in self.spec.events]
        self._set_map(self.initial_hazards)
        sx, sy = self.spec.world.start
        self.t = 0
        self.fired: list = []
        self.cell = self.grid.cell(sx, sy)
        self.hits = 0
        self.broken = False
        self.reached = False
        return self._observe(crater_hit=False, target=None)

    def _set_map(self, hazards: np.ndarray) -> None:
        self.hazards = hazards
        self.tables = MapTables.build(self.grid, hazards, self.spec.vehicle.fov_radius)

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
        fov_changed = spec.vehicle.fov_radius != self.spec.vehicle.fov_radius
        self.spec = spec
        if fov_changed:
            self._set_map(self.hazards)

    def apply_events(self, step: int) -> list:
        """Apply the events scheduled for `step`; hazards covering the vehicle's cell are not placed."""
        fired = []
        for ev, drawn in self.event_maps:
            if ev.step != step:
                continue
            x, y = self.xy
            if ev.action != "remove" and len(drawn):
                d = np.hypot(drawn[:, 0] - x, drawn[:, 1] - y)
                drawn = drawn[d >= drawn[:, 2]]
            self._set_map(apply_event(self.hazards, ev.action, drawn, ev.kinds))
            fired.append(ev)
        return fired

    def commanded_action(self, target) -> int | None:
        if target is None:
            return None
        x, y = self.xy
        if isinstance(target, (int, np.integer)):
            return int(self.policies[int(target), self.cell])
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
        if a is not None:
            c = transition(np.array([self.cell]), np.array([a]), u[:1], u[1:], self.tables.in_dust,
                           self.next_cell, self.spec.vehicle.action_noise, self.spec.vehicle.dust_slip)
            self.cell = int(c[0])
            crater_hit = bool(self.tables.in_crater[self.cell])
            self.hits += int(crater_hit)
        self.broken = self.hits >= self.spec.vehicle.breaking_hits
        return self._observe(crater_hit, target)

    def _observe(self, crater_hit: bool, target) -> Observation:
        x, y = self.xy
        reached = False
        if target is not None and not self.broken:
            tx, ty = (self.goal_xy[int(target)] if isinstance(target, (int, np.integer)) else target)
            reached = bool(np.hypot(x - tx, y - ty) <= self.spec.world.reach_radius)
        self.reached = reached
        return Observation(
            step=self.t, x=x, y=y,
            craters=int(self.tables.craters_fov[self.cell]), dust=int(self.tables.dust_fov[self.cell]),
            hits=self.hits, in_dust=bool(self.tables.in_dust[self.cell]), crater_hit=crater_hit,
            detections=detections(self.hazards, x, y, self.spec.vehicle.fov_radius),
            reached=reached, broken=self.broken,
        )


def known_map(spec: MissionSpec, seed: int) -> np.ndarray:
    """The agent's a-priori map: the initial truth hazards (events are never known in advance)."""
    map_rng = episode_streams(spec.seed, seed)[0]
    return materialise(spec.hazards, spec, map_rng)
