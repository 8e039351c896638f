"""The compiled path's fold of a step's detections (`companion.sighting_kernel`) leaves the map belief exactly as
the Python path does, step by step: over walks through a world that differs from the map (a-priori hazards
gone, hazards no map had, equal hazards stacked on one cell), that changes under the rover (seen hazards gone),
with hazards exactly at the edge of the view (whole-number offsets such as (3, 4) from the rover), positions off
the cells' centres (a scattered fix in dust), blind steps and a jump; with and without the chart's two states."""
import numpy as np
import pytest

from companion.map_belief import MapBelief, MapPrior
from mission_specs.model.kernel import detections

pytest.importorskip("numba")

SIZE = (36, 28)
FOV = 3.0


def _state(b: MapBelief) -> tuple:
    return (b.seen.tobytes(), b.seen.shape, b.seen_origin.tolist(), b.prior_hazards.tobytes(), b.prior_ids.tolist(),
            b.viewed.tobytes(), dict(b.a), dict(b.b), {k: v.tobytes() for k, v in b.unmapped_seen.items()},
            b.version, list(b.confirmed_ids), list(b.refuted_ids), b.vanished, b.step)


def _worlds(rng):
    """(a-priori map, truth): the truth keeps most of the map, drops some, adds hazards, and stacks copies."""
    n = 40
    chart = np.column_stack([rng.integers(0, SIZE[0], n), rng.integers(0, SIZE[1], n),
                             rng.choice([1.0, 2.0], n), rng.integers(0, 2, n)]).astype(float)
    chart = np.vstack([chart, chart[:4]])  # equal hazards on one cell, in the map
    truth = chart[rng.random(len(chart)) < 0.75]
    extra = np.column_stack([rng.integers(0, SIZE[0], 12), rng.integers(0, SIZE[1], 12), np.full(12, 2.0),
                             rng.integers(0, 2, 12)]).astype(float)
    resized = chart[4:10] + [0.0, 0.0, 1.0, 0.0]  # on a chart hazard's cell, of its kind, another radius
    return chart, np.vstack([resized, truth, extra, extra[:3], truth[:3]])  # stacked, more than the map has


def _walk(seed: int, prior: MapPrior) -> int:
    rng = np.random.default_rng(seed)
    chart, truth = _worlds(rng)
    python, compiled = (MapBelief(chart, FOV, SIZE, prior, compiled=c) for c in (False, True))
    x, y = 5, 5
    dx, dy = 1, 1  # a heading, turned now and then: the walk crosses the grid
    in_view = 0
    for step in range(150):
        if step == 60:  # the world changes under the rover: seen hazards go
            truth = truth[rng.random(len(truth)) < 0.6]
        if step == 100:
            x, y = int(rng.integers(0, SIZE[0])), int(rng.integers(0, SIZE[1]))
        if rng.random() < 0.15 or not (0 <= x + dx < SIZE[0] and 0 <= y + dy < SIZE[1]):
            dx, dy = int(rng.integers(-1, 2)), int(rng.integers(-1, 2))
        x = int(np.clip(x + dx, 0, SIZE[0] - 1))
        y = int(np.clip(y + dy, 0, SIZE[1] - 1))
        fx, fy = (x + rng.normal(0, 0.4), y + rng.normal(0, 0.4)) if rng.random() < 0.2 else (float(x), float(y))
        seen = detections(truth, x, y, FOV)
        in_view += len(seen)
        if len(seen) and rng.random() < 0.15:  # the sensor drops one
            seen = seen[1:]
        blind = bool(rng.random() < 0.1)
        changed = [b.update(fx, fy, seen, blind, step) for b in (python, compiled)]
        assert changed[0] == changed[1], (seed, step)
        assert _state(python) == _state(compiled), (seed, step)
    assert python.refuted_ids and python.confirmed_ids and python.vanished and python.unmapped_seen[0].any()
    return in_view


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_fold_leaves_the_belief_as_the_python_one(seed):
    assert _walk(seed, MapPrior()) > 300


def test_the_same_with_the_charts_two_states():
    prior = MapPrior(change_rate=0.05, change_step_lo=0, change_step_hi=120)
    assert _walk(7, prior) > 300


def test_cells_at_the_view_edge_are_viewed_on_both_paths():
    """From off a cell's centre (the disk of whole-number offsets does not apply) and from one: a cell exactly
    typical_r + fov away is viewed (5.5 from (10.5, 10): cell (16, 10)), the next one is not."""
    chart = np.array([[30.0, 25.0, 2.5, 0.0]])
    for at, edge in (((10.5, 10.0), (16, 10)), ((10.0, 10.0), (15, 10))):
        views = []
        for c in (False, True):
            b = MapBelief(chart, FOV, SIZE, compiled=c)
            b.update(*at, np.zeros((0, 4)))
            views.append(b.viewed)
        assert np.array_equal(views[0], views[1]), at
        assert views[0][edge] and not views[0][edge[0] + 1, edge[1]], at


def test_the_view_edge_is_in_view_on_both_paths():
    """A hazard exactly r + fov from the rover is in view (hypot(3, 4) is 5.0 exactly), one a hair farther is not."""
    chart = np.array([[13.0, 14.0, 2.0, 0.0], [13.0, 14.000001, 2.0, 1.0]])
    for c in (False, True):
        b = MapBelief(chart, FOV, SIZE, compiled=c)
        b.update(10.0, 10.0, np.zeros((0, 4)))
        assert b.refuted_ids == [0] and b.prior_ids.tolist() == [1], c
