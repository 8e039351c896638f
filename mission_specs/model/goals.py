"""Goals: their names and cells, and the one rule for "the vehicle is at a goal".

Every part that asks whether a cell reaches a goal (the truth world, the SITL's navigator,
the rollouts, the companion reading a mission back, the Q-learning, the spec checker)
asks `in_reach`, and every part that turns a cell into a goal asks `GoalTable.resolve`,
so a vehicle and its companion can never disagree about which goal a mission drives to.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


def in_reach(distance, reach_radius: float):
    """The reach rule: at the goal when the distance to its cell is at most reach_radius.

    Works on floats and on arrays alike (the Q-learning loop, the rollouts' reach table).
    """
    return distance <= reach_radius


@dataclass(frozen=True)
class GoalTable:
    """The mission's goals in spec order; index g is the goal's number everywhere."""

    names: tuple[str, ...]
    xy: np.ndarray  # (G, 2) goal cells, float
    reach_radius: float

    @classmethod
    def of(cls, goals: Sequence, reach_radius: float) -> "GoalTable":
        """From spec goals (anything with .name, .x, .y)."""
        xy = np.array([(g.x, g.y) for g in goals], float).reshape(-1, 2)
        return cls(tuple(g.name for g in goals), xy, float(reach_radius))

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def cell(self, g: int) -> tuple[int, int]:
        return int(self.xy[g, 0]), int(self.xy[g, 1])

    def distances(self, x: float, y: float) -> np.ndarray:
        return np.hypot(self.xy[:, 0] - x, self.xy[:, 1] - y)

    def within_reach(self, g: int, x: float, y: float) -> bool:
        return bool(in_reach(float(np.hypot(self.xy[g, 0] - x, self.xy[g, 1] - y)), self.reach_radius))

    def resolve(self, x: float, y: float) -> int | None:
        """The goal a cell stands for: the nearest goal within reach (lowest index on a tie), else None."""
        d = self.distances(x, y)
        near = np.flatnonzero(in_reach(d, self.reach_radius))
        if not len(near):
            return None
        return int(near[np.argmin(d[near])])

    def reach_table(self, cell_xy: np.ndarray) -> np.ndarray:
        """(G, C) bool: cell c reaches goal g (cell_xy is the grid's (C, 2) coordinates)."""
        d = np.hypot(cell_xy[None, :, 0] - self.xy[:, None, 0], cell_xy[None, :, 1] - self.xy[:, None, 1])
        return in_reach(d, self.reach_radius)


def delivered(reached: bool, broken: bool, step: int, delivery_budget: int) -> bool:
    """The delivery outcome: the goal reached, not broken, within the delivery budget."""
    return bool(reached and not broken and step <= delivery_budget)
