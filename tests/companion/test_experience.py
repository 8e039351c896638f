"""The experience buffer's predicted counts and alive masks: the compiled gather gives the numpy path's
arrays exactly, on sampled maps and on one certain map, for every goal's columns, and so does the lookup of
the counts in view at the cells few rollouts visit (tables drawn from the belief, fresh and out of date,
groups or hazards as the unit of change)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("numba")

from companion import belief_kernel, experience  # noqa: E402
from companion.map_belief import MapBelief, MapPrior  # noqa: E402
from companion.core import EtGoaCore  # noqa: E402
from companion.rollout_kernel import simulate_compiled  # noqa: E402
from mission_specs import Episode, load_spec  # noqa: E402
from mission_specs.model.agent_view import AgentView  # noqa: E402
from mission_specs.model.chart import a_priori_map  # noqa: E402
from mission_specs.model.policies import spec_policies  # noqa: E402
from mission_specs.model.seeds import agent_rng  # noqa: E402
from tests.support import DYNAMIC, STATIC  # noqa: E402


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


@pytest.mark.parametrize("change_unit", ["group", "hazard"])
@pytest.mark.parametrize("stale", [False, True])
def test_counts_in_view_looked_up_along_the_rollouts_are_the_tables(change_unit, stale):
    spec = dataclasses.replace(load_spec(DYNAMIC), episode=Episode(steps=250, delivery_budget=250))
    view = AgentView.of(spec)
    core = EtGoaCore(view, spec_policies(spec), agent_rng(0), "etgoa")
    prior = MapPrior.of(dataclasses.replace(view.belief, change_unit=change_unit))
    b = MapBelief(a_priori_map(spec, 3), view.vehicle.fov_radius, (view.world.width, view.world.height), prior,
                  view.goal_table.xy)
    x, y = view.world.start
    b.update(x, y, np.array([[x + 2.0, y, 2.0, 0.0], [x, y + 3.0, 2.0, 1.0]]) if stale else [])
    assert b.out_of_date == stale
    core.belief = core.new_belief(a_priori_map(spec, 3))
    core.belief.map_belief = b
    rng = np.random.default_rng(2)
    looked_up = 0
    for _ in range(4):  # draws changed in place, each read in its own turn
        core.belief.load(core.model, rng)
        tables = core.model.sampled
        assert isinstance(tables, belief_kernel.DrawnTables)
        ro = simulate_compiled(core.model, core.model.grid.cell(x, y), 0, np.arange(core.model.policies.shape[0]),
                               25, 250, 250, rng)
        for j in range(len(ro.goals)):
            got, alive = experience.samples(ro, j, tables, 250, core.model.breaking_hits, True)
            looked_up += tables._views is None
            ref, ref_alive = experience.samples(ro, j, tables, 250, core.model.breaking_hits, False)
            assert np.array_equal(alive, ref_alive)
            for m in ("craters", "dust"):
                assert np.array_equal(got[m], ref[m]), m
            assert got["craters"].any() and got["dust"].any()
    assert looked_up == 4  # the first goal of each draw, before the numpy read made the tables whole


@pytest.mark.parametrize("n", [25, 400])  # counts looked up along the rollouts; read off tables made whole
@pytest.mark.parametrize("stale", [False, True])
def test_rows_made_as_the_watch_reads_them_are_the_whole_buffer_after_the_next_draw_too(n, stale):
    """The compiled predictive's rows (`experience.rows_for`) come a chunk at a time, possibly after the belief
    drew again into the buffers they were made from (an ask does): every row, read in order and out of it,
    is the numpy path's."""
    spec = dataclasses.replace(load_spec(DYNAMIC), episode=Episode(steps=250, delivery_budget=250))
    view = AgentView.of(spec)
    core = EtGoaCore(view, spec_policies(spec), agent_rng(0), "etgoa")
    core.belief = core.new_belief(a_priori_map(spec, 3))
    x, y = view.world.start
    if stale:
        core.belief.map_belief.update(x, y, np.array([[x + 2.0, y, 2.0, 0.0], [x, y + 3.0, 2.0, 1.0]]))
    rng = np.random.default_rng(4)
    core.belief.load(core.model, rng)
    tables = core.model.sampled
    ro = simulate_compiled(core.model, core.model.grid.cell(x, y), 0, np.arange(core.model.policies.shape[0]), n,
                           250, 250, rng)
    j = len(ro.goals) - 1
    rows = experience.rows_for(ro, j, tables, 250, core.model.breaking_hits, True)
    assert isinstance(rows, experience.ExperienceRows)
    ref, ref_alive = experience.samples(ro, j, tables, 250, core.model.breaking_hits, False)
    for _ in range(2):  # the next draws, into the same buffers, their counts in view made whole
        core.belief.load(core.model, rng)
        core.model.sampled.craters_fov
    order = list(range(1, 251)) + list(np.random.default_rng(0).permutation(np.arange(1, 251)))
    for k in order:
        assert np.array_equal(rows.alive(k), ref_alive[k - 1]), k
        for m in ("craters", "dust"):
            assert np.array_equal(rows.values(m, k), ref[m][k - 1]), (m, k)
    assert ref_alive[0].all() and not ref_alive[-1].all() and ref["craters"].any()
