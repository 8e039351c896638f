"""`navigation = "straight"`: the ArduPilot-style line on the grid, in the spec, the truth world and the core."""
from __future__ import annotations

import numpy as np
import pytest

from companion.core import new_core
from etgoa.experiments.inprocess_episode import TIMING_KEYS, run_episode
from mission_specs import SpecError, load_spec, parse_spec
from mission_specs.model.agent_view import AgentView
from mission_specs.model.kernel import Grid
from mission_specs.model.navigation import line_policy
from mission_specs.model.policies import spec_policies
from sitl_sim.world import DeliveryWorld
from tests.support import ROOT
from mission_specs.model.chart import a_priori_map

STATIC = ROOT / "mission_specs" / "experiment1_static.toml"
TRUTH_STRAIGHT = ROOT / "mission_specs" / "mismatch_truth_straight.toml"
BOTH_STRAIGHT = ROOT / "mission_specs" / "navigation_straight.toml"


def drive(grid, table, start, goal, reach=2.0, steps=200):
    nxt = grid.next_cell_table()
    c, path = grid.cell(*start), []
    for _ in range(steps):
        x, y = (int(v) for v in grid.xy(c))
        path.append((x, y))
        if np.hypot(x - goal[0], y - goal[1]) <= reach:
            break
        c = int(nxt[c, table[c]])
    return path


def off_line(path, origin, goal) -> float:
    o, g = np.array(origin, float), np.array(goal, float)
    u = (g - o) / np.linalg.norm(g - o)
    p = np.array(path, float) - o
    return float(np.abs(p[:, 0] * u[1] - p[:, 1] * u[0]).max())


def test_the_line_reaches_every_goal_in_manhattan_steps_hugging_the_line_the_grid_policy_does_not():
    spec = load_spec(STATIC)
    grid = Grid(spec.world.width, spec.world.height)
    policies = spec_policies(spec)
    start = spec.world.start
    for i, g in enumerate(spec.goals):
        line = drive(grid, line_policy(grid, (g.x, g.y), start), start, (g.x, g.y))
        grid_path = drive(grid, policies[i], start, (g.x, g.y))
        assert np.hypot(line[-1][0] - g.x, line[-1][1] - g.y) <= spec.world.reach_radius
        assert len(line) == len(grid_path)  # both shortest on the grid
        assert off_line(line, start, (g.x, g.y)) < 1.0
        assert off_line(grid_path, start, (g.x, g.y)) > 3.0  # the Q policy runs the long axis first


def test_pushed_off_the_line_it_steers_back_to_it():
    grid = Grid(50, 50)
    origin, goal = (10, 10), (45, 20)
    table = line_policy(grid, goal, origin)
    path = drive(grid, table, (20, 17), goal)  # 4 cells above the line
    assert off_line(path, origin, goal) > 3.0
    assert off_line(path[6:], origin, goal) < 1.0  # back on the line within a few steps
    assert all(b[0] >= a[0] for a, b in zip(path, path[1:]))  # and never back toward the origin


def test_navigation_is_read_from_vehicle_and_truth_and_checked():
    spec = load_spec(TRUTH_STRAIGHT)
    assert (spec.vehicle.navigation, spec.truth_vehicle.navigation) == ("policy", "straight")
    assert load_spec(BOTH_STRAIGHT).vehicle.navigation == "straight"
    text = STATIC.read_text().replace("fov_radius = 10.0", 'fov_radius = 10.0\nnavigation = "zigzag"')
    with pytest.raises(SpecError) as e:
        parse_spec(text, "bad.toml")
    assert any("navigation" in p for p in e.value.problems)


def test_the_truth_world_drives_the_line_from_where_each_goal_was_given():
    spec = load_spec(TRUTH_STRAIGHT)
    world = DeliveryWorld(spec, spec_policies(spec))
    world.reset(0)
    grid = world.grid
    g0 = spec.goals[0]
    table = line_policy(grid, (g0.x, g0.y), spec.world.start)
    for _ in range(5):
        assert world.commanded_action(0) == table[world.cell]
        world.step(0)
    here = world.xy
    g1 = spec.goals[1]
    assert world.commanded_action(1) == line_policy(grid, (g1.x, g1.y), here)[world.cell]  # a new leg from here


def test_the_core_rolls_out_the_line_its_vehicle_declares():
    spec = load_spec(BOTH_STRAIGHT)
    policies = spec_policies(spec)
    view = AgentView.of(spec)
    world = DeliveryWorld(spec, policies)
    obs = world.reset(0)
    core = new_core(view, policies, "goa", 0)
    dec = core.reset(obs, a_priori_map(spec, 0))
    g = spec.goals[dec.goal]
    assert np.array_equal(core.model.policies[dec.goal], line_policy(core.model.grid, (g.x, g.y), spec.world.start))
    assert core.origin == spec.world.start
    grid_core = new_core(AgentView.of(load_spec(STATIC)), policies, "goa", 0)
    grid_core.reset(obs, a_priori_map(spec, 0))
    assert np.array_equal(grid_core.model.policies, policies)  # the default keeps the grid policy


def test_default_navigation_episodes_are_unchanged_by_the_field():
    """The same world with navigation = "policy" written out decides as the spec without it."""
    spec = load_spec(STATIC)
    text = STATIC.read_text().replace("fov_radius = 10.0", 'fov_radius = 10.0\nnavigation = "policy"')
    written = parse_spec(text, str(STATIC))
    policies = spec_policies(spec)
    def decided(sp, seed):
        return {k: v for k, v in run_episode(sp, policies, "etgoa", seed).summary().items() if k not in TIMING_KEYS}

    for seed in (0, 1):
        assert decided(spec, seed) == decided(written, seed)
