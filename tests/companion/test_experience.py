"""The experience buffer's predicted counts and alive masks: the compiled gather gives the numpy path's
arrays exactly, on sampled maps and on one certain map, for every goal's columns."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("numba")

from companion import experience  # noqa: E402
from companion.core import EtGoaCore  # noqa: E402
from companion.rollout_kernel import simulate_compiled  # noqa: E402
from mission_specs import Episode, load_spec  # noqa: E402
from mission_specs.model.agent_view import AgentView  # noqa: E402
from mission_specs.model.chart import a_priori_map  # noqa: E402
from mission_specs.model.policies import spec_policies  # noqa: E402
from mission_specs.model.seeds import agent_rng  # noqa: E402
from tests.support import STATIC  # noqa: E402


@pytest.fixture(scope="module")
def model_and_start():
    spec = dataclasses.replace(load_spec(STATIC), episode=Episode(steps=250, delivery_budget=250))
    view = AgentView.of(spec)
    core = EtGoaCore(view, spec_policies(spec), agent_rng(0), "etgoa")
    core.belief = core.new_belief(a_priori_map(spec, 0))
    core.belief.load(core.model, np.random.default_rng(1))
    return core.model, core.model.grid.cell(*view.world.start), core.belief.hazards


@pytest.mark.parametrize("certain", [False, True])
@pytest.mark.parametrize("steps, budget, hits", [(250, 250, 0), (60, 40, 3), (1, 1, 0)])
def test_the_compiled_gather_is_the_numpy_one(model_and_start, certain, steps, budget, hits):
    model, start, hazards = model_and_start
    if certain:
        model = dataclasses.replace(model)
        model.set_map(hazards)
    tables = model.tables if model.sampled is None else model.sampled
    ro = simulate_compiled(model, start, hits, np.arange(model.policies.shape[0]), 200, steps, budget,
                           np.random.default_rng(5))
    for j in range(len(ro.goals)):
        (a, alive_a), (b, alive_b) = (experience.samples(ro, j, tables, steps, model.breaking_hits, compiled)
                                      for compiled in (False, True))
        assert np.array_equal(alive_a, alive_b)
        if steps == 250:  # both ends of the mask occur
            assert alive_a[0].all() and not alive_a[-1].all()
        for m in ("craters", "dust"):
            assert np.array_equal(a[m], b[m]), m
