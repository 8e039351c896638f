"""A Gymnasium-style conformance check of the truth world, run over every shipped mission spec.

Like gymnasium's `utils/env_checker.py`: reset(seed) is deterministic (same maps, same
observation sequence for a fixed target sequence), every observation lies inside its space
and agrees with a brute-force reading of the world's current hazards, and events fire at
their steps (and nowhere else). New specs in mission_specs/ are covered automatically.
"""
from __future__ import annotations

import numpy as np
import pytest

from mission_specs.model.hazards import CRATER, DUST, KIND_CODE, materialise
from mission_specs.model.kernel import Grid, greedy_action_towards
from mission_specs.model.seeds import truth_streams
from mission_specs import load_spec
from sitl_sim.world import DeliveryWorld
from tests.support import ROOT

SPECS = sorted((ROOT / "mission_specs").glob("*.toml"))
SEEDS = (0, 1, 17)


def straight_line_policies(spec) -> np.ndarray:
    """(G, C) actions stepping straight at each goal: the checker needs no trained policy."""
    grid = Grid(spec.world.width, spec.world.height)
    xy = grid.cell_xy().astype(int)
    return np.array([[greedy_action_towards(x, y, g.x, g.y) for x, y in xy] for g in spec.goals], np.int8)


def targets(spec, t: int):
    """A fixed target sequence mixing goal indices, a plain cell and holds."""
    if t % 11 == 5:
        return None
    if t % 13 == 7:
        return (spec.world.width - 1, 0)
    return (t // 9) % len(spec.goals)


def run(world: DeliveryWorld, seed: int, hold: bool = False):
    """(observations, hazard map after each step) for the fixed target sequence (or holding still)."""
    obs = [world.reset(seed)]
    maps = [world.hazards.copy()]
    for t in range(world.spec.episode.steps):
        if world.done:
            break
        obs.append(world.step(None if hold else targets(world.spec, t)))
        maps.append(world.hazards.copy())
    return obs, maps


@pytest.fixture(scope="module", params=SPECS, ids=[p.stem for p in SPECS])
def spec(request):
    return load_spec(request.param)


@pytest.fixture(scope="module")
def policies(spec):
    return straight_line_policies(spec)


def test_reset_is_deterministic_for_a_seed(spec, policies):
    for seed in SEEDS:
        w1, w2 = DeliveryWorld(spec, policies), DeliveryWorld(spec, policies)
        o1, m1 = run(w1, seed)
        first_draws = [(e, d.copy()) for e, d in w1.event_maps]
        again, m_again = run(w1, seed)  # the same instance, reset a second time
        o2, m2 = run(w2, seed)
        assert o1 == again == o2
        assert len(m1) == len(m2) == len(m_again)
        for a, b, c in zip(m1, m2, m_again):
            np.testing.assert_array_equal(a, b)
            np.testing.assert_array_equal(a, c)
        np.testing.assert_array_equal(w1.initial_hazards, w2.initial_hazards)
        # The events' draws of this seed: one per event, in step order, each what an independent
        # draw from the episode's map stream gives, and the same after a second reset.
        reference = reference_event_draws(spec, seed)
        assert [e for e, _ in first_draws] == list(spec.events) == [e for e, _ in w2.event_maps]
        assert len(first_draws) == len(reference)
        for (_, d1), (_, d2), want in zip(first_draws, w2.event_maps, reference):
            np.testing.assert_array_equal(d1, want)
            np.testing.assert_array_equal(d2, want)


def reference_event_draws(spec, seed: int) -> list[np.ndarray]:
    """The events' hazards drawn as docs/spec-format.md says: after the initial map, from the map stream."""
    map_rng = truth_streams(spec.seed, seed)[0]
    materialise(spec.hazards, spec.world, spec.goals, map_rng)
    return [materialise(e.hazards, spec.world, spec.goals, map_rng) for e in spec.events]


def test_generated_maps_depend_on_the_seed(spec, policies):
    if not spec.hazards.generators:
        pytest.skip("no generated hazards at reset")
    maps = []
    for seed in SEEDS:
        w = DeliveryWorld(spec, policies)
        w.reset(seed)
        maps.append(w.initial_hazards)
    assert any(not np.array_equal(maps[0], m) for m in maps[1:])


def brute(hazards: np.ndarray, x: int, y: int, fov: float):
    d = np.hypot(hazards[:, 0] - x, hazards[:, 1] - y)
    kind = hazards[:, 3]
    view = d <= hazards[:, 2] + fov
    inside = d < hazards[:, 2]
    return (int((view & (kind == CRATER)).sum()), int((view & (kind == DUST)).sum()),
            bool((inside & (kind == DUST)).any()), bool((inside & (kind == CRATER)).any()), hazards[view])


@pytest.mark.parametrize("hold", [False, True], ids=["moving", "holding"])
def test_observations_lie_in_their_space_and_match_the_world(spec, policies, hold):
    W, H = spec.world.width, spec.world.height
    fov = spec.vehicle.fov_radius
    for seed in SEEDS:
        world = DeliveryWorld(spec, policies)
        obs, maps = run(world, seed, hold)
        assert (obs[0].x, obs[0].y) == spec.world.start and obs[0].step == 0 and obs[0].hits == 0
        for k, (o, hz) in enumerate(zip(obs, maps)):
            assert o.step == k
            assert 0 <= o.x < W and 0 <= o.y < H
            assert o.craters >= 0 and o.dust >= 0
            craters, dust, in_dust, in_crater, seen = brute(hz, o.x, o.y, fov)
            assert (o.craters, o.dust, o.in_dust) == (craters, dust, in_dust)
            assert o.crater_hit == (k > 0 and in_crater and not (hold or targets(spec, k - 1) is None))
            got = sorted((KIND_CODE[h.kind], h.x, h.y, h.r) for h in o.detections)
            assert got == sorted((int(h[3]), h[0], h[1], h[2]) for h in seen)
            assert 0 <= o.hits <= spec.vehicle.breaking_hits
            assert o.broken == (o.hits >= spec.vehicle.breaking_hits)
            if k:
                prev = obs[k - 1]
                assert o.hits - prev.hits == int(o.crater_hit)  # at most one hit per step
                assert abs(o.x - prev.x) + abs(o.y - prev.y) <= 1  # one 4-connected move (or none)
                if hold or targets(spec, k - 1) is None:
                    assert (o.x, o.y) == (prev.x, prev.y)


def test_events_fire_at_their_steps(spec, policies):
    steps_with_events = {e.step for e in spec.events}
    for seed in SEEDS:
        world = DeliveryWorld(spec, policies)
        obs, maps = run(world, seed, hold=True)  # holding still, the episode runs to its last step
        assert len(obs) == spec.episode.steps + 1
        x, y = spec.world.start
        for k in range(1, len(maps)):
            before, after = maps[k - 1], maps[k]
            spawned = world.spawned.get(k)
            if spawned is not None:  # random appearances are added after the step's events, off the rover's cell
                spawned = spawned[np.hypot(spawned[:, 0] - x, spawned[:, 1] - y) >= spawned[:, 2]]
                np.testing.assert_array_equal(after[len(after) - len(spawned):], spawned)
                after = after[:len(after) - len(spawned)]
            if k not in steps_with_events:
                np.testing.assert_array_equal(before, after)
                continue
            current = before
            for ev, drawn in world.event_maps:
                if ev.step != k:
                    continue
                if ev.action != "remove":
                    # hazards that would cover the vehicle's cell are not placed
                    drawn = drawn[np.hypot(drawn[:, 0] - x, drawn[:, 1] - y) >= drawn[:, 2]]
                if ev.action == "replace":
                    current = drawn
                elif ev.action == "add":
                    current = np.vstack([current, drawn])
                elif len(drawn):
                    current = np.array([h for h in current if not any(np.allclose(h, d) for d in drawn)]
                                       ).reshape(-1, 4)
                else:
                    current = current[~np.isin(current[:, 3], [KIND_CODE[kk] for kk in ev.kinds])]
            np.testing.assert_array_equal(after, current)
            placed_now = [h for h in after if not any(np.array_equal(h, b) for b in before)]
            assert not any(np.hypot(h[0] - x, h[1] - y) < h[2] for h in placed_now)


def test_event_draws_do_not_depend_on_the_path(spec, policies):
    """Hazards for events are drawn at reset from the map stream, so the path cannot change them."""
    for seed in SEEDS:
        moving, holding = DeliveryWorld(spec, policies), DeliveryWorld(spec, policies)
        run(moving, seed)
        run(holding, seed, hold=True)
        for (_, a), (_, b) in zip(moving.event_maps, holding.event_maps):
            np.testing.assert_array_equal(a, b)
