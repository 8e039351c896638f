"""The shared transition function: slip and noise rates, crater hits, FOV tables, batch == scalar, rollouts."""
from __future__ import annotations

import numpy as np
import pytest

from companion.rollouts import Model, simulate
from mission_specs.model.hazards import CRATER, DUST, as_array
from mission_specs.model.kernel import ACTIONS, Grid, MapTables, transition
from mission_specs import Hazard
from sitl_sim.world import DeliveryWorld
from tests.support.specs import small_spec, straight_policies

N = 200_000  # samples for the rate tests: binomial sd at p = .5 is 0.0011


def rate_margin(p: float, n: int = N) -> float:
    return 6.0 * np.sqrt(p * (1.0 - p) / n)  # six sigma: with fixed seeds these cannot flake


def dust_world(size=21, dust_at=(10, 10), r=3.0):
    grid = Grid(size, size)
    tables = MapTables.build(grid, as_array([Hazard("dust", *dust_at, r)]), fov_radius=5.0)
    return grid, grid.next_cell_table(), tables


def moves(grid, nxt, cell, action_noise, dust_slip, seed, in_dust):
    rng = np.random.default_rng(seed)
    cells = np.full(N, cell)
    actions = rng.integers(0, 4, N)
    new = transition(cells, actions, rng.random(N), rng.random(N), in_dust, nxt, action_noise, dust_slip)
    return actions, new, nxt[cells, actions]


def test_dust_slip_rate_is_half_without_actuation_noise():
    grid, nxt, t = dust_world()
    c = grid.cell(10, 10)
    assert t.in_dust[c]
    actions, new, commanded = moves(grid, nxt, c, 0.0, 0.5, seed=11, in_dust=t.in_dust)
    deviate = new != commanded
    assert abs(deviate.mean() - 0.5) < rate_margin(0.5)
    # the replacement is one of the other three actions, uniformly: 1/6 each
    for off in (1, 2, 3):
        alt = nxt[np.full(N, c), (actions + off) % 4]
        assert abs((new == alt).mean() - 1 / 6) < rate_margin(1 / 6)


def test_no_slip_outside_dust_without_noise():
    grid, nxt, t = dust_world()
    c = grid.cell(1, 18)
    assert not t.in_dust[c]
    _, new, commanded = moves(grid, nxt, c, 0.0, 0.5, seed=12, in_dust=t.in_dust)
    assert np.array_equal(new, commanded)


def test_actuation_noise_rate_outside_dust():
    grid, nxt, t = dust_world()
    c = grid.cell(3, 17)
    _, new, commanded = moves(grid, nxt, c, 0.1, 0.5, seed=13, in_dust=t.in_dust)
    assert abs((new != commanded).mean() - 0.1) < rate_margin(0.1)


def test_noise_and_slip_compose_inside_dust():
    # the action survives if neither fires (.9 * .5) or the slip undoes the noise (.1 * .5 * 1/3)
    grid, nxt, t = dust_world()
    c = grid.cell(10, 10)
    _, new, commanded = moves(grid, nxt, c, 0.1, 0.5, seed=14, in_dust=t.in_dust)
    keep = 0.9 * 0.5 + 0.1 * 0.5 / 3
    assert abs((new == commanded).mean() - keep) < rate_margin(keep)


def test_moves_off_the_grid_stay_put():
    grid = Grid(5, 4)
    nxt = grid.next_cell_table()
    assert nxt[grid.cell(0, 0), 1] == grid.cell(0, 0)  # -x at the left edge
    assert nxt[grid.cell(0, 0), 3] == grid.cell(0, 0)  # -y at the bottom
    assert nxt[grid.cell(4, 3), 0] == grid.cell(4, 3)
    assert nxt[grid.cell(4, 3), 2] == grid.cell(4, 3)
    assert nxt[grid.cell(2, 2), 0] == grid.cell(3, 2) and nxt[grid.cell(2, 2), 2] == grid.cell(2, 3)


def test_batch_equals_scalar():
    rng = np.random.default_rng(5)
    grid = Grid(17, 13)
    hz = np.column_stack([rng.uniform(0, 17, 12), rng.uniform(0, 13, 12), rng.uniform(1, 3, 12),
                          rng.integers(0, 2, 12)])
    t = MapTables.build(grid, hz, 4.0)
    nxt = grid.next_cell_table()
    n = 500
    cells = rng.integers(0, grid.n_cells, n)
    actions = rng.integers(0, 4, n)
    u1, u2 = rng.random(n), rng.random(n)
    batch = transition(cells, actions, u1, u2, t.in_dust, nxt, 0.2, 0.5)
    for i in range(n):
        one = transition(cells[i:i + 1], actions[i:i + 1], u1[i:i + 1], u2[i:i + 1], t.in_dust, nxt, 0.2, 0.5)
        assert one.shape == (1,) and one[0] == batch[i]
    assert t.in_dust[cells].any() and (~t.in_dust[cells]).any()


# -------------------------------------------------------------------- map tables

@pytest.mark.parametrize("seed", [0, 1, 2])
def test_map_tables_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    W, H, K, fov = 23, 19, 30, 4.5
    hz = np.column_stack([rng.uniform(-2, W + 2, K), rng.uniform(-2, H + 2, K), rng.uniform(0.5, 3.0, K),
                          rng.integers(0, 2, K)])
    hz[:5, :2] = np.rint(hz[:5, :2])  # some on whole cells, where distances are exact
    grid = Grid(W, H)
    t = MapTables.build(grid, hz, fov)
    for c in range(grid.n_cells):
        x, y = divmod(c, H)
        craters = dust = 0
        in_crater = in_dust = False
        for hx, hy, r, k in hz:
            d = ((x - hx) ** 2 + (y - hy) ** 2) ** 0.5
            if d <= r + fov:  # in view
                craters += k == CRATER
                dust += k == DUST
            if d < r:  # inside
                in_crater |= k == CRATER
                in_dust |= k == DUST
        assert (t.craters_fov[c], t.dust_fov[c], t.in_crater[c], t.in_dust[c]) == (craters, dust, in_crater,
                                                                                    in_dust), (x, y)


@pytest.mark.parametrize("chunk", [1, 19 * 7, 19 * 30 * 3 + 5])
def test_map_tables_in_blocks_equal_one_block(chunk, monkeypatch):
    """Big maps are built a block of grid columns at a time; any block size gives the same tables."""
    rng = np.random.default_rng(11)
    W, H, K = 23, 19, 30
    hz = np.column_stack([rng.uniform(0, W, K), rng.uniform(0, H, K), rng.uniform(0.5, 3.0, K), rng.integers(0, 2, K)])
    whole = MapTables.build(Grid(W, H), hz, 4.0)
    monkeypatch.setattr(MapTables, "CHUNK_ELEMENTS", chunk)
    blocks = MapTables.build(Grid(W, H), hz, 4.0)
    for name in ("in_crater", "in_dust", "craters_fov", "dust_fov"):
        assert np.array_equal(getattr(whole, name), getattr(blocks, name)), name


def test_map_tables_of_an_empty_map():
    t = MapTables.build(Grid(6, 6), np.zeros((0, 4)), 3.0)
    assert not t.in_crater.any() and not t.in_dust.any()
    assert t.craters_fov.sum() == 0 and t.dust_fov.sum() == 0


# -------------------------------------------------------------------- crater hits along a scripted path

CRATERS = 'craters = [[6, 2, 1.5], [6, 2, 1.0], [10, 2, 1.0]]'  # the first two overlap at (6, 2)


def scripted_spec():
    return small_spec(goals=(("A", 2, 12), ("B", 12, 12)), hazards=CRATERS, breaking_hits=10, action_noise=0.0)


def test_crater_hits_along_a_scripted_path():
    spec = scripted_spec()
    world = DeliveryWorld(spec, straight_policies(spec))
    obs = world.reset(0)
    xs, hits_per_step = [], []
    for _ in range(12):  # straight +x along y = 2 towards (20, 2), off the grid: then against the wall
        obs = world.step((20, 2))
        xs.append(obs.x)
        hits_per_step.append(obs.crater_hit)
    assert xs == [3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]
    # inside a crater at x = 5, 6, 7 (radius 1.5 around 6) and 10; the overlap at 6 is still one hit
    assert [x for x, h in zip(xs, hits_per_step) if h] == [5, 6, 7, 10]
    assert obs.hits == 4 and not obs.broken


def test_holding_inside_a_crater_counts_no_hit():
    spec = scripted_spec()
    world = DeliveryWorld(spec, straight_policies(spec))
    world.reset(0)
    for _ in range(3):
        world.step((20, 2))  # now at (5, 2), inside
    before = world.hits
    obs = world.step(None)
    assert (obs.x, obs.y) == (5, 2) and obs.hits == before and not obs.crater_hit


def test_breaking_after_breaking_hits():
    spec = small_spec(goals=(("A", 2, 12), ("B", 12, 12)), hazards=CRATERS, breaking_hits=3, action_noise=0.0)
    world = DeliveryWorld(spec, straight_policies(spec))
    world.reset(0)
    while not world.done:
        obs = world.step((20, 2))
    assert obs.broken and obs.hits == 3 and obs.x == 7 and not obs.reached
    with pytest.raises(RuntimeError):
        world.step((20, 2))


def test_simulate_counts_hits_like_the_truth():
    spec = scripted_spec()
    model = Model.for_spec(spec, np.zeros((2, 15 * 15), np.int8))  # every cell: +x
    model.set_map(as_array(spec.hazards.explicit))
    ro = simulate(model, model.grid.cell(2, 2), 0, [0], n=4, steps=12, budget=40, rng=np.random.default_rng(0))
    assert ro.path.shape == (12, 4)
    assert np.all(ro.path[:, 0] == ro.path[:, 3])  # no noise: every rollout the same
    assert list(ro.path[:, 0] // 15) == [3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]
    assert list(ro.final_hits) == [4] * 4
    assert not ro.delivered.any() and list(ro.done_step) == [12] * 4


# -------------------------------------------------------------------- rollouts

def test_simulate_is_consistent_with_its_paths():
    spec = small_spec(hazards="""
[[hazards.generate]]
kind = "uniform"
craters = 12
dust = 12
radius = 1.5
""", action_noise=0.1, breaking_hits=3)
    model = Model.for_spec(spec, straight_policies(spec))
    world = DeliveryWorld(spec, model.policies)
    world.reset(4)
    model.set_map(world.hazards)
    start = model.grid.cell(*spec.world.start)
    steps, budget, n = 30, 25, 300
    ro = simulate(model, start, 1, [0, 1], n=n, steps=steps, budget=budget, rng=np.random.default_rng(9))
    assert ro.path.shape == (steps, 2 * n)
    full = np.vstack([np.full(2 * n, start), ro.path])
    legal = model.next_cell[full[:-1]]  # (T, N, 4) successors of each cell
    assert np.all((legal == full[1:, :, None]).any(axis=2)), "a rollout made a move no action makes"
    reach = model.reach
    for j in range(2 * n):
        g = ro.goals[j // n]
        hits, reach_step, break_step = 1, steps + 1, steps + 1
        for k in range(steps):
            c = ro.path[k, j]
            hits += model.tables.in_crater[c]
            if hits >= model.breaking_hits and break_step > steps:
                break_step = k + 1
            if reach[g, c] and reach_step > steps:
                reach_step = k + 1
        delivered = reach_step < break_step and reach_step <= budget
        assert ro.delivered[j] == delivered
        assert ro.reach_step[j] == reach_step
        assert ro.done_step[j] == min(reach_step, break_step, steps)
        if delivered:
            assert ro.reach_step[j] <= budget and ro.final_hits[j] < model.breaking_hits
    assert ro.delivered.any() and not ro.delivered.all()  # the case is not trivial
    assert (ro.final_hits >= model.breaking_hits).any()


def test_simulate_is_deterministic_for_a_seed():
    spec = small_spec(action_noise=0.1)
    model = Model.for_spec(spec, straight_policies(spec))
    model.set_map(np.zeros((0, 4)))
    a = simulate(model, 32, 0, [0, 1], 50, 20, 20, np.random.default_rng(3))
    b = simulate(model, 32, 0, [0, 1], 50, 20, 20, np.random.default_rng(3))
    assert np.array_equal(a.path, b.path) and np.array_equal(a.delivered, b.delivered)


def test_actions_are_the_four_unit_moves():
    assert sorted(map(tuple, ACTIONS.tolist())) == [(-1, 0), (0, -1), (0, 1), (1, 0)]
