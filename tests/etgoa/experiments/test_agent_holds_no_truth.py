"""The agent holds nothing of the truth: no truth seed, no condition name, no truth stream.

Its view has no field for the seeds that key the truth's draws nor for the spec's name; its
generator is in a domain of its own; and, with the observations held equal, its decisions do not
move when only the truth's noise seed does.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from etgoa.experiments.inprocess_episode import agent_for, run_episode
from mission_specs import load_spec
from mission_specs.model.agent_view import AgentView
from mission_specs.model.policies import spec_policies
from mission_specs.model.seeds import agent_rng, truth_streams
from tests.support import ROOT

DYNAMIC = ROOT / "mission_specs" / "experiment1_dynamic.toml"
SEED = 3


@pytest.fixture(scope="module")
def spec():
    return load_spec(DYNAMIC)


def test_the_view_has_no_seed_and_no_condition_name(spec):
    view = AgentView.of(spec)
    names = {f.name for f in dataclasses.fields(view)}
    assert not names & {"seed", "name", "events", "spawns", "truth", "truth_vehicle", "description"}
    assert not hasattr(view, "known_map")  # the chart is handed over as an array, never drawn from seeds
    # nor the seed or the name tucked away inside a field
    flat = repr(dataclasses.astuple(view))
    assert spec.name not in flat


def test_the_agents_generator_is_none_of_the_truths_streams():
    # for any seeds, the agent's first draws are none of the truth's (a shared stream would repeat them)
    for s in range(20):
        mine = agent_rng(s).integers(0, 2 ** 62, 4)
        for spec_seed in (0, s, 42):
            for rng in truth_streams(spec_seed, s):
                assert not np.array_equal(mine, rng.integers(0, 2 ** 62, 4))
    # and it is its own seed's alone
    assert np.array_equal(agent_rng(5).integers(0, 2 ** 62, 4), agent_rng(5).integers(0, 2 ** 62, 4))


class _Recorder:
    def __init__(self):
        self.obs, self.goals, self.assessed = [], [], []

    def __call__(self, obs, dec):
        if dec is None:
            return
        self.obs.append(obs)
        self.goals.append(dec.goal)
        self.assessed.append(None if dec.assessment is None else
                             [g.success_probability for g in dec.assessment.goals])


def test_decisions_follow_the_observations_not_the_truths_noise(spec):
    policies = spec_policies(spec)
    runs = {}
    for noise in (SEED, 1001):
        rec = _Recorder()
        run_episode(spec, policies, "etgoa", SEED, rec, noise_seed=noise)
        runs[noise] = rec
    # the noise seed does change the truth: the two episodes saw different things
    a, b = runs[SEED], runs[1001]
    assert [(o.x, o.y, o.craters, o.dust) for o in a.obs] != [(o.x, o.y, o.craters, o.dust) for o in b.obs]
    # the same observations, given to the agent built for the episode whatever its noise, give the
    # same decisions, draws included: the agent is a function of what it received
    for held in (a, b):
        core, chart = agent_for(spec, policies, "etgoa", SEED)
        goals = [core.reset(held.obs[0], chart)]
        for obs in held.obs[1:]:
            goals.append(core.update(obs))
        assert [d.goal for d in goals] == held.goals
        assert [None if d.assessment is None else [g.success_probability for g in d.assessment.goals]
                for d in goals] == held.assessed
