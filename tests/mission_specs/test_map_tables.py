"""MapTables.build gives, cell for cell, what measuring every cell against every hazard gives."""
import numpy as np
import pytest

from mission_specs.model import kernel
from mission_specs.model.hazards import CRATER, DUST
from mission_specs.model.kernel import Grid, MapTables


def whole_grid(grid: Grid, hazards: np.ndarray, fov_radius: float):
    """The reference: every cell against every hazard, d = sqrt(dx^2 + dy^2) in the same floats."""
    W, H = grid.width, grid.height
    xs, ys = np.arange(W, dtype=float)[:, None], np.arange(H, dtype=float)[:, None]
    out = []
    for kind in (CRATER, DUST):
        h = hazards[hazards[:, 3].astype(int) == kind]
        dx2, dy2 = (xs - h[None, :, 0]) ** 2, (ys - h[None, :, 1]) ** 2
        d = np.sqrt(dx2[:, None, :] + dy2[None, :, :]).reshape(W * H, len(h))
        out += [(d < h[:, 2]).any(axis=1), np.count_nonzero(d <= h[:, 2] + fov_radius, axis=1)]
    in_crater, cfov, in_dust, dfov = out
    return in_crater, in_dust, cfov, dfov


def _maps(rng, n):
    for i in range(n):
        W, H = int(rng.integers(1, 40)), int(rng.integers(1, 40))
        K = int(rng.integers(0, 60))
        style = i % 4
        if style == 0:  # continuous centres and radii, some off the grid
            xy = rng.uniform(-8, [W + 8, H + 8], (K, 2))
            r = rng.uniform(0, 6, K)
        elif style == 1:  # centres on cells and whole radii: rows exactly at the reach
            xy = rng.integers(-3, [W + 3, H + 3], (K, 2)).astype(float)
            r = rng.integers(0, 6, K).astype(float)
        elif style == 2:  # half cells, and reaches whose square is a sum of two squares (3-4-5, 5-12-13)
            xy = rng.integers(-3, [W + 3, H + 3], (K, 2)) + rng.choice([0.0, 0.5], (K, 2))
            r = rng.choice([0.0, 0.5, 1.0, 2.5, 3.0, 5.0], K)
        else:  # radii a hair either side of whole numbers
            xy = rng.integers(0, [W, H], (K, 2)).astype(float)
            r = rng.integers(1, 6, K) + rng.choice([-1e-12, 0.0, 1e-12], K)
        kinds = rng.choice([CRATER, DUST], K)
        yield Grid(W, H), np.column_stack([xy, r, kinds]).astype(float), float(rng.choice([0.0, 1.0, 2.5, 4.0, 10.0]))


def test_build_equals_the_whole_grid_measure_on_many_maps():
    rng = np.random.default_rng(7)
    for grid, hz, fov in _maps(rng, 400):
        got = MapTables._build(grid, hz, fov)
        want = whole_grid(grid, hz, fov)
        for name, g, w in zip(("in_crater", "in_dust", "craters_fov", "dust_fov"), got, want):
            assert g.dtype.kind == w.dtype.kind and np.array_equal(g, w), (name, grid, fov, hz.tolist())


def test_a_block_of_hazards_at_a_time_gives_the_same_tables(monkeypatch):
    rng = np.random.default_rng(8)
    grid, hz, fov = Grid(30, 20), np.column_stack([rng.uniform(0, 30, 50), rng.uniform(0, 20, 50),
                                                   rng.uniform(0.5, 4, 50), rng.choice([CRATER, DUST], 50)]), 3.0
    whole = MapTables._build(grid, hz, fov)
    monkeypatch.setattr(MapTables, "CHUNK_ELEMENTS", 30 * 7)  # 7 hazards a block
    for a, b in zip(whole, MapTables._build(grid, hz, fov)):
        assert np.array_equal(a, b)


def test_the_reference_is_not_blind_to_an_off_by_one():
    # the check above must be able to fail: a reach one ulp short changes cells on the 3-4-5 circle
    hz = np.array([[10.0, 10.0, 5.0, CRATER]])
    want = whole_grid(Grid(21, 21), hz, 0.0)
    short = hz.copy()
    short[0, 2] = np.nextafter(5.0, 0.0)
    got = MapTables._build(Grid(21, 21), short, 0.0)
    assert not np.array_equal(got[2], want[2])
