"""Goal policies: tabular Q-learning per goal on an empty map, as in the paper, cached on disk.

Reward (the paper leaves it out; documented in docs/architecture.md): progress toward the
goal, d(s) - d(s'), plus 10 on reaching it. Progress is a potential-based shaping, so it
does not change which policy is optimal, and with the authors' short discount (gamma 0.6)
it is what lets 10 000 episodes learn a sound greedy action in every cell. Episodes start in
a uniformly drawn cell (exploring starts) so that cells off the straight path, where dust and
actuation noise push the vehicle, are trained too.
"""
from __future__ import annotations

import hashlib
import json
import os
import random
import tempfile
from pathlib import Path

import numpy as np

from mission_specs.model.goals import in_reach
from mission_specs.model.kernel import ACTIONS, Grid
from mission_specs import MissionSpec, Policy

ALGORITHM_VERSION = 1


def cache_dir() -> Path:
    return Path(os.environ.get("ETGOA_CACHE", Path.home() / ".cache" / "etgoa")) / "policies"


def train_q(grid: Grid, goal: tuple[int, int], reach_radius: float, p: Policy) -> np.ndarray:
    """Q-learning on the empty grid; returns Q of shape (C, 4). Deterministic for p.seed."""
    W, H = grid.width, grid.height
    gx, gy = goal
    rng = random.Random(p.seed * 1_000_003 + gx * 1009 + gy)
    Q = [[0.0] * 4 for _ in range(W * H)]
    dist = [[((x - gx) ** 2 + (y - gy) ** 2) ** 0.5 for y in range(H)] for x in range(W)]
    moves = [tuple(int(v) for v in a) for a in ACTIONS]
    alpha, gamma, eps = p.alpha, p.gamma, p.epsilon
    for _ in range(p.episodes):
        x, y = rng.randrange(W), rng.randrange(H)
        if in_reach(dist[x][y], reach_radius):
            continue
        for _ in range(p.max_steps):
            s = x * H + y
            q = Q[s]
            if rng.random() < eps:
                a = rng.randrange(4)
            else:
                m = max(q)
                a = q.index(m)
            dx, dy = moves[a]
            nx = min(max(x + dx, 0), W - 1)
            ny = min(max(y + dy, 0), H - 1)
            d1 = dist[nx][ny]
            done = in_reach(d1, reach_radius)
            r = dist[x][y] - d1 + (10.0 if done else 0.0)
            target = r if done else r + gamma * max(Q[nx * H + ny])
            q[a] += alpha * (target - q[a])  # Q(s,a) += alpha (r + gamma max Q(s',.) - Q(s,a))
            x, y = nx, ny
            if done:
                break
    return np.array(Q)


def _key(grid: Grid, goal: tuple[int, int], reach_radius: float, p: Policy) -> str:
    blob = json.dumps({"v": ALGORITHM_VERSION, "grid": [grid.width, grid.height], "goal": list(goal),
                       "reach": reach_radius, "policy": [p.episodes, p.alpha, p.gamma, p.epsilon, p.max_steps,
                                                         p.seed]}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def goal_policy(grid: Grid, goal: tuple[int, int], reach_radius: float, p: Policy) -> np.ndarray:
    """Greedy action per cell for one goal, (C,) int8, from the cache or freshly trained."""
    path = cache_dir() / f"q-{_key(grid, goal, reach_radius, p)}.npy"
    try:
        q = np.load(path)
        if q.shape == (grid.n_cells, 4):
            return np.argmax(q, axis=1).astype(np.int8)
    except (OSError, ValueError):
        pass
    q = train_q(grid, goal, reach_radius, p)
    path.parent.mkdir(parents=True, exist_ok=True)
    # atomic: parallel experiment workers may train the same policy at once
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npy")
    with os.fdopen(fd, "wb") as f:
        np.save(f, q)
    os.replace(tmp, path)
    return np.argmax(q, axis=1).astype(np.int8)


def spec_policies(spec: MissionSpec) -> np.ndarray:
    """(G, C) greedy actions for every goal of a spec."""
    grid = Grid(spec.world.width, spec.world.height)
    return np.stack([goal_policy(grid, (g.x, g.y), spec.world.reach_radius, spec.policy) for g in spec.goals])
