"""Q-learning goal policies: they reach the goal from every cell, are cached on disk, and are seeded."""
from __future__ import annotations

import numpy as np
import pytest

from mission_specs.model import policies as P
from mission_specs.model.kernel import Grid
from mission_specs import Policy, load_spec
from tests.support import STATIC
from tests.support.specs import small_spec


def unreached(grid: Grid, actions: np.ndarray, goal, reach_radius: float) -> int:
    """Cells from which following the greedy actions without noise never reaches the goal."""
    nxt = grid.next_cell_table()
    xy = grid.cell_xy()
    reach = np.hypot(xy[:, 0] - goal[0], xy[:, 1] - goal[1]) <= reach_radius
    cells = np.arange(grid.n_cells)
    for _ in range(grid.width + grid.height):
        cells = np.where(reach[cells], cells, nxt[cells, actions[cells]])
    return int((~reach[cells]).sum())


@pytest.mark.parametrize("size,goal", [((10, 10), (7, 3)), ((12, 9), (2, 7)), ((15, 15), (14, 14))])
def test_greedy_policy_reaches_the_goal_from_every_cell(size, goal, isolated_cache):
    grid = Grid(*size)
    actions = P.goal_policy(grid, goal, 1.0, Policy(episodes=3000))
    assert actions.shape == (grid.n_cells,)
    assert unreached(grid, actions, goal, 1.0) == 0


def test_the_papers_policies_reach_their_goals_from_every_cell(isolated_cache):
    spec = load_spec(STATIC)
    grid = Grid(spec.world.width, spec.world.height)
    for g in spec.goals:  # alpha .1, gamma .6, eps .5, 10 000 episodes on the empty 50 x 50 map
        q = P.train_q(grid, (g.x, g.y), spec.world.reach_radius, spec.policy)
        assert unreached(grid, np.argmax(q, axis=1), (g.x, g.y), spec.world.reach_radius) == 0


def test_training_is_deterministic_for_a_seed():
    grid = Grid(9, 9)
    a = P.train_q(grid, (6, 6), 1.0, Policy(episodes=500, seed=1))
    b = P.train_q(grid, (6, 6), 1.0, Policy(episodes=500, seed=1))
    c = P.train_q(grid, (6, 6), 1.0, Policy(episodes=500, seed=2))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_the_cache_returns_the_same_table_without_retraining(isolated_cache, monkeypatch):
    grid = Grid(9, 9)
    p = Policy(episodes=800)
    first = P.goal_policy(grid, (6, 2), 1.0, p)
    files = list(isolated_cache.glob("policies/q-*.npy"))
    assert len(files) == 1

    def no_training(*a, **k):
        raise AssertionError("retrained although the policy was cached")

    with monkeypatch.context() as m:
        m.setattr(P, "train_q", no_training)
        again = P.goal_policy(grid, (6, 2), 1.0, p)
    assert np.array_equal(first, again)
    # a different key (goal, reach, grid or any training parameter) is a different file
    P.goal_policy(grid, (6, 2), 1.0, Policy(episodes=801))
    P.goal_policy(grid, (6, 3), 1.0, p)
    assert len(list(isolated_cache.glob("policies/q-*.npy"))) == 3
    assert P.cache_dir() == isolated_cache / "policies"


def test_spec_policies_one_row_per_goal(isolated_cache):
    spec = small_spec(size=(8, 8), start=(1, 1), goals=(("A", 6, 6), ("B", 6, 1)))
    pol = P.spec_policies(spec)
    assert pol.shape == (2, 64)
    for j, g in enumerate(spec.goals):
        assert unreached(Grid(8, 8), pol[j], (g.x, g.y), spec.world.reach_radius) == 0
