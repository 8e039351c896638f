"""Small worlds for unit tests: a spec built from TOML text, and policies that need no training."""
from __future__ import annotations

import numpy as np
import pytest

from mission_specs.model.kernel import Grid, greedy_action_towards
from mission_specs import parse_spec


def small_spec(extra: str = "", *, size=(15, 15), start=(2, 2), goals=(("A", 12, 2), ("B", 2, 12)),
               action_noise=0.0, dust_slip=0.5, rollouts=50, horizon=40, steps=40, strategy="etgoa",
               period=5, hazards: str = "", breaking_hits=5, belief="certain",
               predictive="marginal", trigger="si"):
    goal_text = "".join(f'[[goals]]\nname = "{n}"\ncell = [{x}, {y}]\n\n' for n, x, y in goals)
    text = f"""
[mission]
name = "unit"
seed = 3

[world]
size = [{size[0]}, {size[1]}]
start = [{start[0]}, {start[1]}]
reach_radius = 1.0

{goal_text}
[vehicle]
breaking_hits = {breaking_hits}
dust_slip = {dust_slip}
action_noise = {action_noise}
fov_radius = 3.0

[hazards]
{hazards}

[episode]
steps = {steps}
delivery_budget = {steps}

[assessment]
strategy = "{strategy}"
rollouts = {rollouts}
horizon = {horizon}
period = {period}
predictive = "{predictive}"
trigger = "{trigger}"

[[assessment.outcomes]]
name = "delivered"

[[assessment.outcomes]]
name = "crater_hits"
threshold = 1

[belief]
kind = "{belief}"

[policy]
episodes = 300
{extra}
"""
    return parse_spec(text, "unit.toml")


def straight_policies(spec) -> np.ndarray:
    """(G, C) greedy actions along the larger gap: a perfect policy on an empty, noiseless grid."""
    grid = Grid(spec.world.width, spec.world.height)
    xy = grid.cell_xy().astype(int)
    return np.array([[greedy_action_towards(x, y, g.x, g.y) for x, y in xy] for g in spec.goals], np.int8)


@pytest.fixture
def spec_factory():
    return small_spec


@pytest.fixture
def isolated_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ETGOA_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"
