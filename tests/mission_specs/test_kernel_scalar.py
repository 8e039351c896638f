"""The truth's one-vehicle step and the per-process tables: the same numbers as the batch kernel and a fresh build."""
from __future__ import annotations

import numpy as np

from mission_specs.model.kernel import Grid, MapTables, noise_offset_one, noise_offsets, transition, transition_one


def test_one_vehicle_step_equals_the_batch_kernel_on_every_draw():
    """transition_one (what the truth world steps) against transition with N = 1, over cells in and out of dust,
    every action, slip rates from none to certain (and one too rare to draw) and uniforms at the thresholds."""
    rng = np.random.default_rng(5)
    grid = Grid(9, 7)
    nxt = grid.next_cell_table()
    in_dust = rng.random(grid.n_cells) < 0.5
    rates = [0.0, 1e-301, 0.05, 0.2, 0.5, 0.97, 1.0]
    n = 0
    for p_a in rates:
        for p_d in rates:
            for _ in range(300):
                cell, a = int(rng.integers(grid.n_cells)), int(rng.integers(4))
                u = rng.random(2)
                if rng.random() < 0.2:  # on a threshold: u == p, or just below it
                    u[0] = p_a if rng.random() < 0.5 else np.nextafter(p_a, 0.0)
                    u[1] = p_d if rng.random() < 0.5 else np.nextafter(p_d, 0.0)
                want = int(transition(np.array([cell]), np.array([a]), u[:1], u[1:], in_dust, nxt, p_a, p_d)[0])
                assert transition_one(cell, a, float(u[0]), float(u[1]), in_dust, nxt, p_a, p_d) == want, \
                    (cell, a, u, p_a, p_d)
                n += 1
    assert n == 7 * 7 * 300


def test_one_offset_equals_the_array_rule():
    rng = np.random.default_rng(8)
    for p in (0.0, 1e-301, 1e-6, 0.1, 1 / 3, 0.75, 1.0):
        u = np.concatenate([rng.random(2000), [p, np.nextafter(p, 0.0), 0.0]])
        assert [noise_offset_one(float(x), p) for x in u] == noise_offsets(u, p).tolist(), p


def test_map_tables_kept_per_map_equal_a_fresh_build_and_are_each_callers_own():
    rng = np.random.default_rng(2)
    grid = Grid(30, 20)
    for _ in range(20):
        k = int(rng.integers(0, 40))
        h = np.column_stack([rng.integers(0, 30, k), rng.integers(0, 20, k), rng.choice([1.0, 2.0, 2.5], k),
                             rng.integers(0, 2, k)]).astype(float)
        fov = float(rng.choice([3.0, 10.0]))
        fresh = MapTables._build(grid, h, fov)
        for _ in range(2):  # the first builds and keeps, the second is served from what was kept
            t = MapTables.build(grid, h.copy(), fov)
            for got, want in zip((t.in_crater, t.in_dust, t.craters_fov, t.dust_fov), fresh):
                assert got.dtype == want.dtype and np.array_equal(got, want)
            t.in_crater[:] = True  # a caller writing into its tables changes nobody else's
            t.craters_fov += 7
    assert not MapTables.build(grid, np.zeros((0, 4)), 10.0).in_crater.any()


def test_next_cell_tables_are_each_callers_own():
    grid = Grid(6, 4)
    a = grid.next_cell_table()
    want = a.copy()
    a[:] = 0
    assert np.array_equal(grid.next_cell_table(), want) and want[grid.cell(5, 0), 0] == grid.cell(5, 0)
