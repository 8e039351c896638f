"""The chart's two states (companion.chart_state) as MapBelief reads them: P(changed by now) rises with
the step before any evidence, falls when the chart is seen again after the change could have come (and
not when it was seen only before), rises on a refutation; the sampled maps keep the chart whole when it
is unchanged; a prior without the change fields is today's time-invariant belief."""
from __future__ import annotations

import dataclasses

import numpy as np

from companion.map_belief import MapBelief, MapPrior
from mission_specs import load_spec
from mission_specs.model.agent_view import AgentView
from mission_specs.model.chart import a_priori_map
from mission_specs.priors import apply_prior, read_prior
from mission_specs.schema import Belief
from tests.support import ROOT

TWO_STATES = dict(change_rate=0.2, change_step_lo=8, change_step_hi=12, changed_trust=0.05,
                  changed_trust_strength=1.0)
FAR = (0.0, 0.0)  # a corner of experiment1_dynamic's grid no a-priori hazard is near


def _belief(**prior) -> MapBelief:
    spec = load_spec(ROOT / "mission_specs" / "experiment1_dynamic.toml")
    view = AgentView.of(spec)
    b = MapBelief(a_priori_map(spec, 3), view.vehicle.fov_radius, (view.world.width, view.world.height),
                  MapPrior.of(dataclasses.replace(view.belief, **prior)), view.goal_table.xy)
    return b


def _cluster(b: MapBelief):
    """(where to stand to see the first a-priori hazard, what the sensor reports there if the chart holds)."""
    x, y = b.prior_hazards[0, :2]
    fov = b.fov_radius
    o = b.origin
    near = np.hypot(o[:, 0] - x, o[:, 1] - y) <= o[:, 2] + fov
    return (x, y), o[near]


def test_p_changed_rises_with_the_step_before_any_evidence():
    b = _belief(**TWO_STATES)
    p = []
    for t in range(16):
        b.update(*FAR, [], step=t)
        p.append(b.chart_state.p_changed())
    assert p[:8] == [0.0] * 8  # before the support: no change can have come
    assert all(p2 > p1 for p1, p2 in zip(p[7:12], p[8:13]))
    assert abs(p[12] - 0.2) < 1e-9 and abs(p[15] - 0.2) < 1e-9  # past it: the rate


def test_seeing_the_chart_again_after_the_change_step_lowers_p_changed_and_before_it_does_not():
    before, after, none = _belief(**TWO_STATES), _belief(**TWO_STATES), _belief(**TWO_STATES)
    at, rows = _cluster(before)
    for t in range(16):
        before.update(*(at if t == 3 else FAR), rows if t == 3 else [], step=t)
        after.update(*(at if t in (3, 14) else FAR), rows if t in (3, 14) else [], step=t)
        none.update(*FAR, [], step=t)
    assert before.chart_state.p_changed() == none.chart_state.p_changed()
    assert after.chart_state.p_changed() < 0.02 < 0.2 - 1e-9 < none.chart_state.p_changed() + 1e-9
    # the maps drawn keep the unseen chart in nearly every sample once it was seen holding
    rng = np.random.default_rng(3)
    assert after._draw_prior_in(400, rng).all(axis=1).mean() > 0.95
    assert none._draw_prior_in(400, rng).all(axis=1).mean() < 0.9


def test_a_refutation_after_the_change_step_makes_the_change_near_certain():
    b = _belief(**TWO_STATES)
    at, _ = _cluster(b)
    for t in range(12):
        b.update(*FAR, [], step=t)
    b.update(*at, [], step=12)
    assert b.refuted_ids and b.chart_state.p_changed() > 0.95
    # changed: a chart group survives with the changed state's trust, not the time-invariant one
    assert b._draw_prior_in(400, np.random.default_rng(5)).mean() < 0.3


def test_at_step_zero_every_sampled_map_keeps_the_whole_chart():
    b = _belief(**TWO_STATES)
    b.update(*FAR, [], step=0)
    assert b._draw_prior_in(200, np.random.default_rng(1)).all()
    old = _belief()  # time-invariant: some maps drop a group already
    old.update(*FAR, [], step=0)
    assert old.chart_state is None


def test_a_prior_file_without_the_change_fields_loads_as_today(tmp_path):
    f = tmp_path / "old.toml"
    f.write_text('[prior]\nprior_trust = 0.86\nprior_trust_strength = 0.5\n\n[provenance]\nmethod = "hand-set"\n')
    prior = read_prior(f)
    assert not any(k.startswith("change") for k in prior.values)
    belief = apply_prior(Belief(), prior)
    assert belief.change_rate == 0.0
    b = _belief(**prior.values)
    assert b.chart_state is None
    # the time-invariant draws: Beta(0.43, 0.07) per sample, so some samples drop groups at step 0 already
    b.update(*FAR, [], step=0)
    assert not b._draw_prior_in(200, np.random.default_rng(1)).all()


def test_a_fitted_prior_file_with_the_change_fields_round_trips(tmp_path):
    f = tmp_path / "new.toml"
    f.write_text('[prior]\nchange_rate = 0.16\nchange_step_lo = 10\nchange_step_hi = 10\nchanged_trust = 0.01\n'
                 'changed_trust_strength = 0.5\n\n[provenance]\nmethod = "hand-set"\n')
    b = _belief(**read_prior(f).values)
    assert b.chart_state is not None and list(b.chart_state.taus) == [10]


def _far_cluster(n: int) -> np.ndarray:
    """n craters no map had, a cell apart, in the grid's far corner."""
    return np.array([[45.0 - i, 45.0, 1.0, 0.0] for i in range(n)])


def test_hazards_no_map_had_found_after_the_change_step_raise_p_changed_and_before_it_do_not():
    finds = dict(TWO_STATES, changed_new_per_cell=0.04, unchanged_new_per_cell=0.005)
    found, none = _belief(**finds), _belief(**finds)
    for t in range(14):
        none.update(*FAR, [], step=t)
        found.update(*FAR, [], step=t)
    c = _far_cluster(6)
    found.update(42.0, 45.0, c, step=14)
    none.update(*FAR, [], step=14)
    assert found.chart_state.p_changed() > 0.9 and abs(none.chart_state.p_changed() - 0.2) < 1e-9
    # the same finds before the change step say nothing of it
    early = _belief(**finds)
    early.update(*FAR, [], step=0)
    early.update(42.0, 45.0, c, step=2)
    later = _belief(**finds)
    later.update(*FAR, [], step=0)
    later.update(42.0, 45.0, [], step=2)
    for t in range(3, 15):
        early.update(*FAR, [], step=t)
        later.update(*FAR, [], step=t)
    assert abs(early.chart_state.p_changed() - later.chart_state.p_changed()) < 1e-12
