"""Whole assessments agree between the numpy and the compiled rollout paths, from the same agent
states: belief samples, rollouts and GOA scoring end to end, also after the map was contradicted.

Each question is asked with the same generator seed on both paths, so both draw the same sampled
maps (the belief draws first) and differ only in the rollouts' own draws: the comparison is paired,
and a change to either path's transition rule moves a goal's mean far beyond the margin."""
from __future__ import annotations

import numpy as np
import pytest

import mission_specs
from companion.rollout_kernel import AVAILABLE, rollouts_for
from companion.core import new_core
from etgoa.experiments.inprocess_episode import SensedWorld
from etgoa.experiments.inprocess_transport import policies_for
from mission_specs import load_spec
from mission_specs.model.agent_view import AgentView
from mission_specs.model.chart import a_priori_map
from sitl_sim.world import DeliveryWorld

pytestmark = pytest.mark.skipif(not AVAILABLE, reason="the compiled path needs numba (the test extra has it)")

ASKS = 30
Z = 4.5  # per goal, on 2 x 3 goals: a false alarm at this margin is below 1e-4 per run


def _agent_at(spec, seed: int, step: int):
    policies, view = policies_for(spec), AgentView.of(spec)
    world = SensedWorld(DeliveryWorld(spec, policies), view)
    obs = world.reset(seed)
    core = new_core(view, policies, "etgoa", seed)
    dec = core.reset(obs, a_priori_map(spec, seed))
    while obs.step < step:
        obs = world.step(dec.goal)
        assert not (obs.reached or obs.broken)
        dec = core.update(obs)
    return core, obs


def _success(core, obs, compiled: bool) -> np.ndarray:
    core.model.compiled, core.simulate = compiled, rollouts_for(compiled)
    out = []
    for i in range(ASKS):
        core.rng = np.random.default_rng(20_000 + i)
        rec = core.ask(obs)
        out.append([g.success_probability for g in sorted(rec.goals, key=lambda g: g.goal)])
    return np.array(out)


@pytest.mark.parametrize("seed, step", [(5000, 25), (5002, 30)])  # both after the map was contradicted
def test_both_paths_give_the_same_success_probabilities_in_distribution(seed, step):
    core, obs = _agent_at(load_spec(mission_specs.resolve("experiment1_dynamic")), seed, step)
    assert core.map_contradicted
    a, b = _success(core, obs, False), _success(core, obs, True)
    d = a - b  # paired by the question's seed
    z = d.mean(0) / np.sqrt(d.var(0, ddof=1) / ASKS + 1e-12)
    assert np.all(np.abs(z) < Z), (a.mean(0), b.mean(0), z)
