"""companion.belief_kernel: the tables it makes are the FFT build's of the samples it drew (group and
hazard change units, fresh and out-of-date beliefs), and its sparse draw of unmapped hazards has the
numpy path's Gamma-Poisson distribution per cell and in total."""
from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

pytest.importorskip("numba")

from companion import belief_kernel, map_kernel  # noqa: E402
from companion.map_belief import MapBelief, MapPrior  # noqa: E402
from companion.map_samples import MapSamples  # noqa: E402
from companion.sampled_tables import SampledTables  # noqa: E402
from mission_specs import load_spec  # noqa: E402
from mission_specs.model.agent_view import AgentView  # noqa: E402
from mission_specs.model.chart import a_priori_map  # noqa: E402
from mission_specs.model.kernel import Grid  # noqa: E402
from tests.support import ROOT  # noqa: E402

Z = 5.0  # per cell or class; ~250 comparisons on fixed seeds: a false alarm below 1e-4


def _belief(change_unit: str, stale: bool, **belief) -> MapBelief:
    spec = load_spec(ROOT / "mission_specs" / "experiment1_dynamic.toml")
    view = AgentView.of(spec)
    prior = MapPrior.of(dataclasses.replace(view.belief, change_unit=change_unit, **belief))
    b = MapBelief(a_priori_map(spec, 3), view.vehicle.fov_radius, (view.world.width, view.world.height), prior,
                  view.goal_table.xy)
    b.update(5.0, 5.0, np.array([[6.0, 5.0, 2.0, 0.0]]) if stale else [])
    if stale:
        b.update(*b.prior_hazards[0, :2], [])
    assert b.out_of_date == stale
    return b


@pytest.mark.parametrize("change_unit", ["group", "hazard"])
@pytest.mark.parametrize("stale", [False, True])
def test_the_tables_are_the_fft_builds_of_the_samples_drawn(change_unit, stale):
    b = _belief(change_unit, stale)
    rng = np.random.default_rng(4)
    for _ in range(3):
        prior_in = b._draw_prior_in(25, rng)
        moved = belief_kernel.NO_RELOCATION
        if stale:
            moved = map_kernel.relocated(*b._relocation_masks(prior_in, b._relocation_inputs()), rng)
            assert len(moved[0])
        got, rec = belief_kernel.sampled_tables(b._table_plan(), prior_in, moved, rng, record=True)
        assert rec.sum() > 0
        s = MapSamples(25, b.seen.copy(), b.prior_hazards.copy(), prior_in, {0: rec[:, 0], 1: rec[:, 1]}, b.typical_r)
        ref = SampledTables.build(Grid(*b.size), s, b.fov_radius)
        for f in ("in_crater", "in_dust", "craters_fov", "dust_fov"):
            assert np.array_equal(getattr(ref, f), getattr(got, f)), f


def _draws(shape, rate, M, seed, compiled):
    """(M, U) unmapped crater counts per sample and cell on a 10 x 10 grid whose first 20 cells were seen."""
    U = len(shape)
    rng = np.random.default_rng(seed)
    if not compiled:
        return rng.poisson(rng.gamma(shape, 1.0 / rate, (M, U)))
    p = belief_kernel.plan(np.zeros((0, 4)), np.zeros((0, 4)), np.zeros(0, bool), (10, 10), 2.0, 3.0,
                           [(shape, rate), (shape, rate)], np.arange(20, 20 + U))
    _, rec = belief_kernel.sampled_tables(p, np.zeros((M, 0), bool), belief_kernel.NO_RELOCATION, rng, record=True)
    return rec[:, 0].reshape(M, -1)[:, 20:20 + U]


def _compare(shape, rate, seed=1):
    M = 40_000
    a, b = _draws(shape, rate, M, seed, False), _draws(shape, rate, M, seed + 1, True)
    z = []
    for f in (lambda x: x, lambda x: (x == 0).astype(float)):  # per cell: mean count, P(none)
        fa, fb = f(a), f(b)
        se = np.sqrt(fa.var(0) / M + fb.var(0) / M)
        z.append(np.where(se > 0, (fa.mean(0) - fb.mean(0)) / np.where(se > 0, se, 1), 0))
    ta, tb = a.sum(1), b.sum(1)
    for k in range(4):  # the total per sample
        p1, p2 = (ta == k).mean(), (tb == k).mean()
        pm = (p1 + p2) / 2
        z.append(np.array([(p1 - p2) / max(np.sqrt(pm * (1 - pm) * 2 / M), 1e-12)]))
    return np.abs(np.concatenate(z)).max()


def _cells():
    rng = np.random.default_rng(0)
    U = 80  # rates from near zero to a few hazards a cell, as after sightings nearby
    return rng.uniform(0.01, 3.0, U), np.exp(rng.uniform(np.log(0.3), np.log(300.0), U))


def test_sparse_unmapped_draws_are_gamma_poisson_per_cell_and_in_total():
    shape, rate = _cells()
    assert _compare(shape, rate) < Z


def test_the_comparison_sees_a_flattened_hazard(monkeypatch):
    """Every cell given the mean cumulative hazard (the right total, the wrong cells): the comparison above must
    see it. (A count not conditioned on >= 1, and a hazard 10 % too high per cell, were also tried by editing
    the kernel: both fail the test above.)"""
    shape, rate = _cells()
    real = belief_kernel.plan

    def restart(*a, **k):
        p = real(*a, **k)
        p.cum_h[:] = np.cumsum(np.full_like(p.cum_h, p.cum_h[:, -1:] / p.cum_h.shape[1]), axis=1)  # flattened
        return p
    monkeypatch.setattr(belief_kernel, "plan", restart)
    assert _compare(shape, rate) > Z


@pytest.mark.parametrize("change_unit", ["group", "hazard"])
@pytest.mark.parametrize("stale", [False, True])
@pytest.mark.parametrize("spread", [False, True])
def test_tables_changed_in_place_are_the_tables_made_afresh(change_unit, stale, spread):
    """The buffers a belief keeps between draws, changed where the next draw differs, hold what a draw made from
    nothing holds: over draws of one belief version, of versions that only viewed new cells, and past a view that
    changed the hazards themselves (a new plan's base); also with the samples spread over the threads."""
    b = _belief(change_unit, stale)
    buffers = belief_kernel.TableBuffers()
    rng = np.random.default_rng(11)
    steps = [(0, 0), (0, 0), (1, 0), (1, 1), (0, 0), "sighting", (2, 1), (0, 0)]
    changed_in_place = 0
    for step in steps:
        if step == "sighting":  # hazards the map did not have: the hazard part of the plan is made again
            b.update(20.0, 20.0, np.array([[21.0, 20.0, 2.0, 1.0]]))
        elif step != (0, 0):
            b.update(5.0 + step[0], 5.0 + step[1], [])
        p = b._table_plan()
        prior_in = b._draw_prior_in(25, rng)
        moved = belief_kernel.NO_RELOCATION
        if b.out_of_date and b._relocation_inputs() is not None:
            moved = map_kernel.relocated(*b._relocation_masks(prior_in, b._relocation_inputs()), rng)
        seed_rng = np.random.default_rng(int(rng.integers(2 ** 32)))
        changed_in_place += buffers.holds(p, 25)
        got = belief_kernel.sampled_tables(p, prior_in, moved, copy.deepcopy(seed_rng), buffers=buffers, spread=spread)
        ref = belief_kernel.sampled_tables(p, prior_in, moved, seed_rng, spread=False)
        for f in ("in_crater", "in_dust", "craters_fov", "dust_fov"):
            assert np.array_equal(getattr(ref, f), getattr(got, f)), (step, f)
    assert changed_in_place >= 5


@pytest.mark.parametrize("explained", [0, 1])
def test_the_plans_rates_are_the_beliefs_rates_to_the_bit(explained):
    """The compiled plan works the Gamma rates out at the unseen cells itself (`rate_tables`): the same doubles
    as `MapBelief.rate` there, and its -log P(none) and running sum the numpy ones, over views with and without
    sightings no map had; with `unmapped_explained` too (here the refuted chart's groups explain every sighting:
    tests/companion/test_map_belief_explained.py compares the two at a share strictly between 0 and 1)."""
    b = _belief("group", True, unmapped_explained=explained)
    views = [(5.0, 5.0, []), (9.0, 6.0, []), (20.0, 20.0, [[21.0, 20.0, 2.0, 1.0], [18.0, 22.0, 2.0, 0.0]]),
             (21.0, 22.0, []), (30.0, 8.0, [[31.0, 9.0, 2.0, 0.0]])]
    for x, y, seen in views:
        b.update(x, y, np.array(seen).reshape(-1, 4))
        p = b._table_plan()
        cells = np.flatnonzero(~b.viewed.reshape(-1))
        assert np.array_equal(p.unseen, cells)
        for k in (0, 1):
            shape, rate = (a.reshape(-1)[cells] for a in b.rate(k))
            assert np.array_equal(p.shape[k], shape) and np.array_equal(p.rate[k], rate), k
            h = shape * np.log1p(1.0 / rate)
            assert np.array_equal(p.h[k], h) and np.array_equal(p.cum_h[k], np.cumsum(h)), k
    assert b.unmapped_seen[0].any() and b.unmapped_seen[1].any()
    assert b._unexplained() == (0.0 if explained else 1.0)


def test_with_the_charts_two_states_a_map_not_yet_out_of_date_moves_its_dropped_groups_on_both_paths():
    """Past the change step with nothing seen, the maps whose chart changed drop its groups and move them
    (`MapBelief._relocating`): the compiled tables are still the FFT build of what was drawn."""
    spec = load_spec(ROOT / "mission_specs" / "experiment1_dynamic.toml")
    view = AgentView.of(spec)
    prior = MapPrior.of(dataclasses.replace(view.belief, change_rate=0.5, change_step_lo=1, change_step_hi=1,
                                            changed_trust=0.05, changed_trust_strength=1.0))
    b = MapBelief(a_priori_map(spec, 3), view.vehicle.fov_radius, (view.world.width, view.world.height), prior,
                  view.goal_table.xy)
    b.update(0.0, 0.0, [], step=5)
    assert not b.out_of_date and b._relocating
    rng = np.random.default_rng(6)
    prior_in = b._draw_prior_in(25, rng)
    assert (~prior_in).any() and prior_in.all(axis=1).any()  # some maps changed, some not
    moved = map_kernel.relocated(*b._relocation_masks(prior_in, b._relocation_inputs()), rng)
    assert len(moved[0])
    got, rec = belief_kernel.sampled_tables(b._table_plan(), prior_in, moved, rng, record=True)
    s = MapSamples(25, b.seen.copy(), b.prior_hazards.copy(), prior_in, {0: rec[:, 0], 1: rec[:, 1]}, b.typical_r)
    ref = SampledTables.build(Grid(*b.size), s, b.fov_radius)
    for f in ("in_crater", "in_dust", "craters_fov", "dust_fov"):
        assert np.array_equal(getattr(ref, f), getattr(got, f)), f
