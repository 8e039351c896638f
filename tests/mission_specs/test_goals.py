"""The one reach rule and goal resolution, which the world, the SITL, the rollouts and the companion share."""
import numpy as np

from mission_specs.model.goals import GoalTable, delivered, in_reach
from mission_specs.model.kernel import Grid
from mission_specs import Goal


def table(reach=2.0):
    # two goals one cell apart: both reach each other's cell, the case that once diverged
    return GoalTable.of([Goal("A", 20, 20), Goal("B", 21, 20)], reach)


def test_reach_is_inclusive_of_the_radius():
    assert in_reach(2.0, 2.0) and not in_reach(2.0000001, 2.0)
    assert list(in_reach(np.array([1.0, 2.0, 3.0]), 2.0)) == [True, True, False]


def test_resolve_takes_the_nearest_goal_within_reach_not_the_first():
    t = table()
    assert t.resolve(21, 20) == 1  # B's own cell: B, although A is within reach too
    assert t.resolve(20, 20) == 0
    assert t.resolve(22, 20) == 1
    assert t.resolve(30, 30) is None


def test_resolve_breaks_ties_by_the_lower_index():
    t = GoalTable.of([Goal("A", 10, 10), Goal("B", 12, 10)], 2.0)
    assert t.resolve(11, 10) == 0


def test_reach_table_agrees_with_within_reach_everywhere():
    t = table(reach=2.5)
    grid = Grid(30, 30)
    reach = t.reach_table(grid.cell_xy())
    for c in range(grid.n_cells):
        x, y = map(int, grid.xy(c))
        assert [reach[g, c] for g in range(len(t))] == [t.within_reach(g, x, y) for g in range(len(t))]


def test_delivery_needs_the_goal_reached_unbroken_within_the_budget():
    assert delivered(True, False, 50, 60)
    assert delivered(True, False, 60, 60)
    assert not delivered(True, False, 61, 60)  # reached after the budget: late is not delivered
    assert not delivered(True, True, 50, 60)
    assert not delivered(False, False, 50, 60)
