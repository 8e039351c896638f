"""Hazard maps: materialise a spec's explicit hazards and seeded generators into arrays.

A hazard map is a float array of shape (K, 4): columns x, y, r, kind (0 crater, 1 dust).
Generated centres are rounded to whole cells, so a crater of radius 2 covers the same 9
cells wherever it lies and the map prints the way it is stored.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from mission_specs import Generator, Goal, Hazard, HazardSet, World

CRATER, DUST = 0, 1
KIND_CODE = {"crater": CRATER, "dust": DUST}
KIND_NAME = {CRATER: "crater", DUST: "dust"}

EMPTY = np.zeros((0, 4))


def as_array(hazards) -> np.ndarray:
    """Hazard objects -> (K, 4) array."""
    rows = [(h.x, h.y, h.r, KIND_CODE[h.kind]) for h in hazards]
    return np.array(rows, dtype=float).reshape(-1, 4)


def hazard_keys(rows) -> list[tuple]:
    """Each (x, y, r, kind) row as an exact key on a 1/1000 grid: the precision MAVLink and the truth
    share, so a reported hazard equals a believed one by lookup, not by a scan per row."""
    return [tuple(r) for r in np.round(np.asarray(rows, float).reshape(-1, 4) * 1000.0).astype(np.int64).tolist()]


def as_hazards(arr: np.ndarray) -> tuple[Hazard, ...]:
    # tolist(): Python floats of the same values, without a numpy scalar per field
    return tuple(Hazard(KIND_NAME[int(k)], x, y, r) for x, y, r, k in np.asarray(arr, float).tolist())


def _clip_round(xy: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    xy = np.rint(xy)
    xy[:, 0] = np.clip(xy[:, 0], 0, size[0] - 1)
    xy[:, 1] = np.clip(xy[:, 1], 0, size[1] - 1)
    return xy


def _generate(gen: Generator, world: World, goals: Sequence[Goal], rng: np.random.Generator) -> np.ndarray:
    size = (world.width, world.height)
    goal_xy = {g.name: (g.x, g.y) for g in goals}
    parts = []
    if gen.kind == "clusters":
        if gen.around:
            anchors = [np.array(c, float) for c in gen.around]
        else:
            anchors = [np.array(goal_xy[n], float) for n in (gen.goals or goal_xy)]
        chosen = rng.choice(len(anchors), size=gen.clusters, replace=False)
        for i in chosen:
            centre = anchors[int(i)] + rng.uniform(-gen.centre_jitter, gen.centre_jitter, 2)
            sigma = rng.uniform(*gen.spread)
            for count, sig, code in ((gen.craters, sigma, CRATER), (gen.dust, sigma + gen.dust_extra_spread, DUST)):
                xy = _clip_round(centre + rng.normal(0.0, sig, (count, 2)), size)
                parts.append(np.column_stack([xy, np.full(count, gen.radius), np.full(count, code)]))
    else:  # uniform
        keep = [world.start, *goal_xy.values()]
        keep_xy = np.array(keep, float)
        for count, code in ((gen.craters, CRATER), (gen.dust, DUST)):
            out = np.zeros((0, 2))
            while len(out) < count:  # rejection sampling away from start and goals
                xy = rng.integers(0, [size[0], size[1]], size=(max(count, 8), 2)).astype(float)
                if gen.keep_clear > 0:
                    d = np.linalg.norm(xy[:, None, :] - keep_xy[None], axis=2).min(axis=1)
                    xy = xy[d >= gen.keep_clear]
                out = np.vstack([out, xy])
            out = out[:count]
            parts.append(np.column_stack([out, np.full(count, gen.radius), np.full(count, code)]))
    return np.vstack(parts) if parts else EMPTY.copy()


def materialise(hset: HazardSet, world: World, goals: Sequence[Goal], rng: np.random.Generator) -> np.ndarray:
    """Explicit hazards followed by each generator's draw, in spec order."""
    parts = [as_array(hset.explicit)] + [_generate(g, world, goals, rng) for g in hset.generators]
    return np.vstack(parts) if parts else EMPTY.copy()


def apply_event(current: np.ndarray, action: str, hazards: np.ndarray, kinds=("crater", "dust")) -> np.ndarray:
    """The map after one event: replace it, add to it, or remove from it."""
    if action == "replace":
        return hazards.copy()
    if action == "add":
        return np.vstack([current, hazards])
    # remove: the listed hazards if any were given, else every hazard of the given kinds
    if len(hazards):
        keep = np.ones(len(current), bool)
        for h in hazards:
            keep &= ~np.all(np.isclose(current[:, :4], h[:4]), axis=1)
        return current[keep]
    codes = [KIND_CODE[k] for k in kinds]
    return current[~np.isin(current[:, 3], codes)]
