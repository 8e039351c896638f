"""The reported delivery probability's recalibration: a monotone map per cell of what the agent has seen.

    q = sigmoid(shift_c + slope_c * logit(clip(p, eps, 1 - eps)))       slope_c > 0

p the raw probability (the rollouts' fraction that deliver), c the cell of the agent's own information at the
assessment: whether it has seen an a-priori hazard refuted, a hazard no map had, dust, and the step bucket
(`step_edges`). Nothing of the truth enters a cell. A prior file's `[prior.recalibration]` holds the maps
(mission_specs/priors.py reads it, `etgoa prior recalibrate` fits it, etgoa/experiments/recalibration_fit.py);
without one, or in a cell it has no map for, or with a belief that keeps no account of refutations and
sightings, the raw p is reported unchanged, to the bit.

The same cell maps every goal of one assessment and each map is strictly increasing, so the order of the
goals' probabilities is kept; the goal choice reads the mapped GOA confidence, not this probability, and the
core's own comparisons read the raw one (companion/core.py), so no decision depends on the map.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Seen:
    """What the agent has seen by now: the cell's flags (None: its belief keeps no such account)."""

    refuted: bool | None
    unmapped_seen: bool | None
    dust_seen: bool
    step: int


@dataclass(frozen=True)
class CellMap:
    refuted: bool
    unmapped_seen: bool
    dust_seen: bool
    step_from: int  # the bucket's first step: 0 or one of step_edges
    shift: float
    slope: float  # > 0: the map is strictly increasing
    n: int = 0  # training records it was fitted on (descriptive)


@dataclass(frozen=True)
class Recalibration:
    eps: float  # raw p is clipped to [eps, 1 - eps] before the logit (rollout fractions reach 0 and 1)
    step_edges: tuple[int, ...]  # bucket starts after 0, increasing
    cells: tuple[CellMap, ...]
    provenance: tuple = ()  # (key, value) pairs, as the file says

    def bucket(self, step: int) -> int:
        """The first step of the bucket `step` falls in."""
        i = bisect.bisect_right(self.step_edges, int(step))
        return 0 if i == 0 else self.step_edges[i - 1]

    def cell(self, seen: Seen) -> CellMap | None:
        if seen.refuted is None or seen.unmapped_seen is None:
            return None
        key = (bool(seen.refuted), bool(seen.unmapped_seen), bool(seen.dust_seen), self.bucket(seen.step))
        return self._index().get(key)

    def _index(self) -> dict:
        idx = self.__dict__.get("_idx")
        if idx is None:  # frozen: a cache set once, outside the compared and hashed fields
            idx = {(c.refuted, c.unmapped_seen, c.dust_seen, c.step_from): c for c in self.cells}
            object.__setattr__(self, "_idx", idx)
        return idx


def logit(p: float, eps: float) -> float:
    p = min(max(float(p), eps), 1.0 - eps)
    return math.log(p / (1.0 - p))


def sigmoid(x: float) -> float:
    if x >= 0:
        return 1.0 / (1.0 + math.exp(-x))
    e = math.exp(x)
    return e / (1.0 + e)


def apply_map(c: CellMap, p: float, eps: float) -> float:
    return sigmoid(c.shift + c.slope * logit(p, eps))


def reported_probability(recal: Recalibration | None, p: float, seen: Seen) -> float:
    """The probability of delivery to report for raw `p`: the live companion and every experiment call this."""
    if recal is None:
        return p
    c = recal.cell(seen)
    return p if c is None else apply_map(c, p, recal.eps)
