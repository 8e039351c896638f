"""Generalized Outcome Assessment (FaMSeC family) over Monte Carlo rollouts of the world model.

Per outcome, rollout results are binned into ordered classes (higher = better), z* is the
lowest acceptable class, and with order-1 partial moments over class ranks

    LPM = sum_{i < z*} (z* - i) p_i          UPM = sum_{i >= z*} (i - z* + 1) p_i

the margin of confidence is mapped into [0, 1]. Mappings:

    margin  ((UPM - LPM) / (UPM + LPM) + 1) / 2   Israelsen's margin, rescaled (default)
    expit   expit(UPM / LPM - 1)                   the HRI 2023 code (1 if LPM = 0, 0 if UPM = 0)
    tanh    tanh(0.15 UPM / LPM)                   the authors' later code (1 if LPM = 0)

The default is `margin` because for a binary outcome it equals the success probability,
so the confidence reported to operators is calibrated whenever the model is, and it is
continuous (expit jumps from 0.27 to 0 as p -> 0, and saturates near 1 for p > 0.9).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mission_specs.model.kernel import Grid, MapTables, noise_offsets, step_cells
from mission_specs import Outcome

from companion.map_samples import MapSamples
from companion.sampled_tables import SampledTables

LABELS = ((0.9, "highly likely"), (0.6, "likely"), (0.4, "about even"), (0.1, "unlikely"), (0.0, "highly unlikely"))


def label(confidence: float) -> str:
    """The authors' semantic labels: [0,.1) highly unlikely ... >= .9 highly likely."""
    for lo, name in LABELS:
        if confidence >= lo:
            return name
    return LABELS[-1][1]


def partial_moments(pmf, z_star: int) -> tuple[float, float]:
    """(UPM, LPM) of order 1 over class ranks 0..K-1 with lowest acceptable class z*."""
    p = np.asarray(pmf, float)
    i = np.arange(len(p))
    lpm = float(((z_star - i) * p)[i < z_star].sum())
    upm = float(((i - z_star + 1) * p)[i >= z_star].sum())
    return upm, lpm


def map_confidence(upm: float, lpm: float, mapping: str = "margin") -> float:
    if mapping == "margin":
        s = upm + lpm
        return 0.5 if s == 0 else 0.5 * ((upm - lpm) / s + 1.0)
    if lpm == 0.0:
        return 1.0
    if mapping == "expit":
        if upm == 0.0:
            return 0.0
        return 1.0 / (1.0 + math.exp(-(upm / lpm - 1.0)))
    if mapping == "tanh":
        return math.tanh(0.15 * upm / lpm)
    raise ValueError(f"unknown GOA mapping {mapping!r}")


@dataclass(frozen=True)
class OutcomeAssessment:
    name: str
    confidence: float  # mapped GOA in [0, 1]
    label: str
    pmf: tuple[float, ...]  # over ordered classes, worst first
    z_star: int
    upm: float
    lpm: float

    def as_dict(self) -> dict:
        return {"confidence": self.confidence, "label": self.label, "pmf": list(self.pmf), "z_star": self.z_star,
                "upm": self.upm, "lpm": self.lpm}


@dataclass(frozen=True)
class GoalAssessment:
    goal: int
    name: str
    success_probability: float  # P(delivered), reported beside the mapped confidence
    outcomes: tuple[OutcomeAssessment, ...]

    @property
    def confidence(self) -> float:
        return self.outcomes[0].confidence  # the delivery outcome drives goal choice

    @property
    def label(self) -> str:
        return self.outcomes[0].label

    def as_dict(self) -> dict:
        return {"name": self.name, "confidence": self.confidence, "label": self.label,
                "success_probability": self.success_probability,
                "outcomes": {o.name: o.as_dict() for o in self.outcomes}}


def outcome_classes(outcome: Outcome, delivered, final_hits, reach_step, breaking_hits: int):
    """Rank each rollout into ordered classes (0 = worst); returns (ranks, n_classes, z*)."""
    if outcome.name == "delivered":
        return delivered.astype(np.int64), 2, 1
    if outcome.name == "crater_hits":  # fewer is better: rank = B - hits
        B = breaking_hits
        ranks = B - np.minimum(final_hits, B)
        return ranks.astype(np.int64), B + 1, int(B - min(outcome.threshold, B))
    # time: reached within edge 0 is best; later, undelivered or past the last edge is worst
    edges = np.asarray(outcome.bins or (outcome.threshold,), float)
    E = len(edges)
    ranks = np.where(delivered, E - np.searchsorted(edges, reach_step, side="left"), 0)
    z = int(E - np.searchsorted(edges, outcome.threshold, side="left"))
    return np.clip(ranks, 0, E).astype(np.int64), E + 1, max(z, 1)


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

    def set_samples(self, samples: MapSamples, action_noise: np.ndarray, dust_slip: np.ndarray) -> None:
        """Drive the next rollouts through sampled maps, each with its own (p_a, p_d)."""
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


def assess_goals(ro: Rollouts, names, outcomes, mapping: str, breaking_hits: int) -> list[GoalAssessment]:
    out = []
    for j, g in enumerate(ro.goals):
        cols = ro.columns(j)
        d, h, r = ro.delivered[cols], ro.final_hits[cols], ro.reach_step[cols]
        results = []
        for oc in outcomes:
            ranks, K, z = outcome_classes(oc, d, h, r, breaking_hits)
            pmf = np.bincount(ranks, minlength=K)[:K] / max(len(ranks), 1)
            upm, lpm = partial_moments(pmf, z)
            conf = map_confidence(upm, lpm, mapping)
            results.append(OutcomeAssessment(oc.name, conf, label(conf), tuple(float(p) for p in pmf), z, upm, lpm))
        out.append(GoalAssessment(int(g), names[int(g)], float(d.mean()) if len(d) else 0.0, tuple(results)))
    return out


def choose_goal(assessments: list[GoalAssessment], goal_xy: np.ndarray, x: float, y: float) -> int:
    """argmax of delivery confidence; ties go to the closest goal, then the lowest index."""
    best = max(a.confidence for a in assessments)
    tied = [a.goal for a in assessments if a.confidence >= best - 1e-12]
    return min(tied, key=lambda g: (math.hypot(goal_xy[g, 0] - x, goal_xy[g, 1] - y), g))