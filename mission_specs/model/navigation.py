"""How the vehicle drives to a goal: the spec's `navigation` ([vehicle] for the model, [truth] for the truth).

- `policy`: the goal's Q-learnt greedy action per cell (mission_specs.model.policies), the paper's.
- `straight`: what ArduPilot and PX4 do with a waypoint in AUTO, on the grid: track the straight
  line from where the goal was given (the origin: the cell the vehicle was in when the goal became
  its target, as an autopilot takes its position as the leg's start when a mission restarts) to
  the goal. Per step: project the cell onto the line, aim LOOKAHEAD cells further along it (an
  L1-style carrot, never past the goal) and take the one of the four moves along the larger
  component of the way to that point (x on a tie, as `greedy_action_towards`). On the line this
  interleaves x and y moves as a DDA does; pushed off it by noise, the vehicle steers back to the
  line rather than heading straight for the goal from where it ended up.

Either way it is a table of one action per cell for a goal, so the one transition kernel (and the
rollouts' numpy and numba paths, which read a table) drive both; only the straight line's table
depends on the origin, so it is rebuilt when the goal is given anew. Motion noise, dust and
everything else are the kernel's, whatever drives.
"""
from __future__ import annotations

import numpy as np

from mission_specs.model.kernel import Grid

LOOKAHEAD = 1.0  # cells ahead of the projection the line is steered toward


def line_policy(grid: Grid, goal: tuple[int, int], origin: tuple[float, float]) -> np.ndarray:
    """(C,) int8: the straight-line action of every cell toward `goal` on the line from `origin`."""
    xy = grid.cell_xy().astype(float)  # (C, 2)
    g = np.array(goal, float)
    o = np.array(origin, float)
    length = float(np.hypot(*(g - o)))
    if length > 0:
        u = (g - o) / length
        s = np.clip((xy - o) @ u, 0.0, length)
        aim = o + np.minimum(s + LOOKAHEAD, length)[:, None] * u
    else:
        aim = np.broadcast_to(g, xy.shape)
    d = aim - xy
    at = np.hypot(d[:, 0], d[:, 1]) < 1e-9
    d[at] = g - xy[at]  # on the carrot itself: head for the goal
    along_x = np.abs(d[:, 0]) >= np.abs(d[:, 1])
    act = np.where(along_x, np.where(d[:, 0] > 0, 0, 1), np.where(d[:, 1] > 0, 2, 3))
    return act.astype(np.int8)


def navigation_policies(grid: Grid, goals_xy, origins, policies: np.ndarray, navigation: str) -> np.ndarray:
    """(G, C) actions for every goal: the grid policies as given, or each goal's straight line from its origin."""
    if navigation == "policy":
        return policies
    return np.stack([line_policy(grid, tuple(g), tuple(o)) for g, o in zip(goals_xy, origins)])
