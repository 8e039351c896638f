"""The probabilistic map belief: its conjugate updates, its samples, and the sampled tables the rollouts read."""
import numpy as np
import pytest

from mission_specs.model.hazards import CRATER, DUST
from mission_specs.model.kernel import Grid, MapTables

from companion.map_belief import MapBelief, MapPrior
from companion.sampled_tables import SampledTables

FOV = 3.0


def hz(x, y, kind=CRATER, r=2.0):
    return [x, y, r, kind]


def belief(hazards, size=(30, 30), **prior):
    return MapBelief(np.array(hazards, float).reshape(-1, 4), FOV, size, MapPrior(**prior))


def test_the_prior_is_the_spec_belief_section_by_name():
    """MapPrior's fields carry the [belief] names and defaults, so a spec value reaches the field of its name."""
    from dataclasses import fields, replace

    from mission_specs import Belief
    section = {f.name: f.default for f in fields(Belief)}
    assert {f.name: f.default for f in fields(MapPrior)}.items() <= section.items()
    custom = replace(Belief(), prior_trust=0.6, unmapped_radius=3.0, unmapped_global_weight=5.0, change_unit="hazard")
    prior = MapPrior.of(custom)
    assert (prior.prior_trust, prior.unmapped_radius, prior.unmapped_global_weight, prior.change_unit) == \
        (0.6, 3.0, 5.0, "hazard")


def test_a_prior_hazard_in_view_is_confirmed_or_refuted_and_moves_the_trust():
    b = belief([hz(5, 5), hz(6, 5), hz(25, 25)], prior_trust=0.5, prior_trust_strength=2)
    assert b.trust(CRATER) == pytest.approx(0.5)
    b.update(5, 7, [_h(5, 5)])  # (5,5) reported, (6,5) in view but not reported
    assert b.a[CRATER] == pytest.approx(2.0) and b.b[CRATER] == pytest.approx(2.0)
    assert len(b.prior_hazards) == 1 and len(b.seen) == 1  # the far one stays a prior hazard
    b.update(5, 7, [_h(5, 5)])  # the same view again: nothing new is learnt
    assert b.a[CRATER] == pytest.approx(2.0) and b.b[CRATER] == pytest.approx(2.0)


def test_equal_hazards_on_one_cell_are_matched_one_to_one():
    """Rounded generated centres put identical hazards on a cell; none may count as new twice."""
    b = belief([hz(5, 5), hz(5, 5)])
    b.update(5, 6, [_h(5, 5), _h(5, 5)])
    assert len(b.seen) == 2 and not b.unmapped_seen[CRATER].any()
    for _ in range(3):
        b.update(5, 6, [_h(5, 5), _h(5, 5)])
    assert len(b.seen) == 2 and not b.unmapped_seen[CRATER].any()


def test_new_hazards_raise_the_rate_near_them_not_far_away():
    b = belief([], unmapped_radius=5.0, unmapped_global_weight=0.0)
    before_near, before_far = (b.rate(DUST)[0] / b.rate(DUST)[1])[10, 14], (b.rate(DUST)[0] / b.rate(DUST)[1])[28, 28]
    b.update(10, 10, [_h(10, 12, DUST), _h(11, 12, DUST)])
    shape, rate = b.rate(DUST)
    lam = shape / rate
    assert lam[10, 14] > 10 * before_near  # just past the view, next to the sightings
    assert lam[28, 28] < 2 * before_far  # far away: the prior rate, only the kinds' shares moved
    assert b.expected_unmapped(CRATER) < b.expected_unmapped(DUST)


def test_many_sightings_raise_the_rate_everywhere_through_the_global_pull():
    far = []
    for weight in (0.0, 20.0):
        b = belief([], unmapped_radius=5.0, unmapped_global_weight=weight)
        b.update(10, 10, [_h(9 + i % 3, 9 + i // 3, DUST) for i in range(9)])
        shape, rate = b.rate(DUST)
        far.append((shape / rate)[28, 28])
    assert far[1] > 10 * far[0]


def test_a_reported_hazard_that_is_gone_on_a_later_view_is_dropped():
    b = belief([])
    b.update(10, 10, [_h(10, 11)])
    assert len(b.seen) == 1
    b.update(10, 10, [])
    assert len(b.seen) == 0 and b.b[CRATER] > MapPrior().prior_trust_strength * (1 - MapPrior().prior_trust)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sampled_tables_equal_each_sample_tabulated_alone(seed):
    rng = np.random.default_rng(seed)
    grid = Grid(20, 16)
    prior = [hz(int(x), int(y), k) for x, y, k in zip(rng.integers(0, 20, 12), rng.integers(0, 16, 12),
                                                      rng.integers(0, 2, 12))]
    prior += [hz(7.5, 3.25, CRATER, 1.5), hz(3, 3, DUST, 3.0)]  # off-cell and odd radius: the direct path
    b = MapBelief(np.array(prior, float), FOV, (20, 16), MapPrior(prior_trust=0.6, unmapped_per_map=30.0))
    b.update(4, 4, [_h(4, 5), _h(3, 3, DUST, 3.0)])
    samples = b.sample(6, rng)
    assert any(c.any() for c in samples.unmapped.values())  # the test covers drawn hazards too
    t = SampledTables.build(grid, samples, FOV)
    C = grid.n_cells
    for m in range(6):
        ref = MapTables.build(grid, samples.hazards(m), FOV)
        sl = slice(m * C, (m + 1) * C)
        assert np.array_equal(t.in_crater[sl], ref.in_crater)
        assert np.array_equal(t.in_dust[sl], ref.in_dust)
        assert np.array_equal(t.craters_fov[sl], ref.craters_fov)
        assert np.array_equal(t.dust_fov[sl], ref.dust_fov)


def test_samples_keep_prior_hazards_at_the_trusted_rate():
    b = belief([hz(x, 20) for x in range(0, 30, 2)], prior_trust=0.7, prior_trust_strength=1e6)
    s = b.sample(4000, np.random.default_rng(5))
    assert s.prior_in.mean() == pytest.approx(0.7, abs=0.01)


def _h(x, y, kind=CRATER, r=2.0):
    return np.array([[x, y, r, kind]], float)[0]


def test_a_blind_view_confirms_but_never_refutes_nor_counts_cells_as_empty():
    b = belief([hz(5, 5), hz(6, 5), hz(25, 25)], prior_trust=0.5, prior_trust_strength=2)
    b.update(5, 7, [_h(5, 5)], blind=True)  # (6,5) in view, not reported: perhaps missed in dust
    assert b.a[CRATER] == pytest.approx(2.0) and b.b[CRATER] == pytest.approx(1.0)
    assert len(b.seen) == 1 and len(b.prior_hazards) == 2 and not b.viewed.any()
    b.update(5, 7, [], blind=True)  # the seen one unreported: kept, trust unchanged
    assert len(b.seen) == 1 and b.b[CRATER] == pytest.approx(1.0)
    b.update(5, 7, [_h(5, 5)])  # a clear view: (6,5) is refuted now, and the cells around count as seen
    assert b.b[CRATER] == pytest.approx(2.0) and len(b.prior_hazards) == 1 and b.viewed.any()


# -- an out-of-date map: missing hazards lie elsewhere, a group at a time

CLUSTER = [hz(x, y) for x in (4, 6, 8) for y in (4, 6)]  # one group of six, 2 cells apart


def test_a_priori_hazards_close_together_form_one_group():
    from companion.map_samples import hazard_groups
    g = hazard_groups(np.array(CLUSTER + [hz(25, 25), hz(27, 25)], float), 4.0)
    assert len(set(g[:6])) == 1 and g[6] == g[7] and g[6] != g[0]


def test_a_map_not_shown_wrong_moves_nothing_and_draws_nothing_more():
    b, twin = belief(CLUSTER, relocate=1.0), belief(CLUSTER, relocate=0.0)
    for x in (b, twin):
        x.update(6, 5, [_h(*h[:2]) for h in CLUSTER])  # all confirmed
    assert not b.out_of_date
    s, t = b.sample(20, np.random.default_rng(1)), twin.sample(20, np.random.default_rng(1))
    assert all(np.array_equal(s.unmapped[k], t.unmapped[k]) for k in s.unmapped)


def relocated(b: MapBelief, n_maps: int, seed: int) -> np.ndarray:
    """(M, W, H) craters the relocation alone puts in each of n_maps samples (no Poisson draws)."""
    unmapped = {k: np.zeros((n_maps, *b.size), np.int32) for k in (CRATER, DUST)}
    b._relocate(np.ones((n_maps, len(b.prior_hazards)), bool), unmapped, np.random.default_rng(seed))
    return unmapped[CRATER]


def test_refuted_hazards_reappear_as_their_group_on_unseen_cells():
    b = belief(CLUSTER, relocate=1.0)
    b.update(6, 5, [])  # the whole cluster is gone from its place
    b.update(25, 25, [_h(25, 27, DUST)] * 2)  # and far away two dust zones no map had: this world moves hazards
    assert b.out_of_date and len(b.refuted_ids) == 6 and not len(b.prior_hazards)
    moved = relocated(b, 400, 2)
    assert not moved[:, b.viewed].any()  # never where the sensor has looked
    per_map = moved.sum(axis=(1, 2))
    # r = (2 + 2) / (2 + 2 + 6) = 0.4, U = 0.82, P(moved) = 0.35, x (1 - 2/6): about 0.24 of the maps
    assert per_map.max() <= 6 and 0.16 < (per_map > 0).mean() < 0.32
    m = int(np.argmax(per_map == 6))  # a map where the group landed whole keeps its shape
    xs, ys = np.nonzero(moved[m])
    assert per_map[m] == 6 and sorted(np.ptp(v) for v in (xs, ys)) == [2, 4]


def test_refutations_with_nothing_found_say_the_hazards_are_gone():
    share = []
    for found in (0, 2):
        b = belief(CLUSTER, relocate=0.5)
        b.update(6, 5, [])
        b.update(25, 25, [_h(25, 27, DUST)] * found)
        share.append((relocated(b, 2000, 4).sum(axis=(1, 2)) > 0).mean())
    # none found: r = 1/8, P(moved) = 0.11; two found: r = 3/10, P(moved) = 0.26, times 1 - 2/6 for the
    # two that may be moved ones already: 0.17 (2000 maps: sd of each share below 0.01)
    assert share[0] < 0.14 and share[1] > share[0] + 0.03


def test_a_moved_group_lands_near_hazards_no_map_had():
    b = belief(CLUSTER, relocate=1.0, unmapped_radius=5.0, unmapped_global_weight=0.0, place_near_sightings=1.0,
               place_uniform=0.0)
    b.update(6, 5, [])  # refuted in place
    b.update(22, 22, [_h(22, 25, DUST)])  # one unmapped dust zone seen far away
    s = b.sample(2000, np.random.default_rng(3))
    xs, ys = np.nonzero(s.unmapped[CRATER].sum(axis=0))
    w = s.unmapped[CRATER].sum(axis=0)[xs, ys]
    near = np.hypot(xs - 22, ys - 25) <= 9
    # about half (0.47..0.55 over seeds 3..8 of 400 maps; 0.5 was a seed's luck): uniform over unseen
    # cells would put about a quarter there
    assert (w * near).sum() / w.sum() > 0.4


# -- a map-changing event moves or removes clusters, not single hazards

FAR = [hz(x, y) for x in (22, 24, 26) for y in (22, 24)]  # a second group, far from CLUSTER


def _group_rows(b: MapBelief, hazards) -> np.ndarray:
    keys = {tuple(h[:2]) for h in hazards}
    return np.array([tuple(r[:2]) in keys for r in b.prior_hazards])


def test_a_group_is_kept_or_lost_whole_and_at_the_trusted_rate():
    b = belief(CLUSTER + FAR, prior_trust=0.7, prior_trust_strength=1e6)
    s = b.sample(4000, np.random.default_rng(8))
    for rows in (_group_rows(b, CLUSTER), _group_rows(b, FAR)):
        kept = s.prior_in[:, rows]
        assert (kept.all(axis=1) | ~kept.any(axis=1)).all()  # all or nothing, in every map
        assert kept[:, 0].mean() == pytest.approx(0.7, abs=0.025)
    one_by_one = belief(CLUSTER + FAR, prior_trust=0.7, prior_trust_strength=1e6, change_unit="hazard").sample(400, np.random.default_rng(8))
    assert not (one_by_one.prior_in.all(axis=1) | ~one_by_one.prior_in.any(axis=1)).all()


def test_a_group_shown_changed_is_lost_in_every_map_unless_part_of_it_was_confirmed():
    b = belief(CLUSTER + FAR, prior_trust=0.9, prior_trust_strength=1e6)
    b.update(1, 4, [])  # three of CLUSTER's six in view and not there
    assert len(b.refuted_ids) == 3
    s = b.sample(200, np.random.default_rng(9))
    assert not s.prior_in[:, _group_rows(b, CLUSTER)].any()  # the rest of the changed group went with it
    assert s.prior_in[:, _group_rows(b, FAR)].any()
    mixed = belief(CLUSTER + FAR, prior_trust=0.9, prior_trust_strength=1e6)
    mixed.update(1, 4, [_h(4, 4)])  # one of the three confirmed: the group is partly where the map says
    assert mixed.sample(200, np.random.default_rng(9)).prior_in[:, _group_rows(mixed, CLUSTER)].any()


GOALS = np.array([[5.0, 5.0], [24.0, 23.0], [5.0, 25.0]])  # CLUSTER and FAR each hold a goal, the third is free


def test_a_moved_cluster_lands_by_a_goal_no_other_cluster_holds():
    b = MapBelief(np.array(CLUSTER + FAR, float), FOV, (30, 30), MapPrior(relocate=1.0, place_near_goals=1.0, place_uniform=0.0),
                  GOALS)
    b.update(6, 5, [])  # CLUSTER is gone from its place
    b.update(15, 15, [_h(15, 17, DUST)] * 2)  # and hazards no map had are found: this world moves them
    moved = relocated(b, 400, 6)  # FAR is kept in every map here
    landed = np.flatnonzero(moved.sum(axis=(1, 2)) > 0)
    assert len(landed) > 40
    for m in landed:
        xs, ys = np.nonzero(moved[m])
        centre = np.array([np.average(xs, weights=moved[m][xs, ys]), np.average(ys, weights=moved[m][xs, ys])])
        d = np.hypot(*(GOALS - centre).T)
        assert d.argmin() != 1  # never by the goal FAR holds
    share_free = np.mean([np.hypot(*(np.argwhere(moved[m]).mean(axis=0) - GOALS[2])) < 8 for m in landed])
    assert share_free > 0.8  # by the free goal (its own goal's cells have been seen)


def test_a_sensor_reporting_hazards_that_are_not_there_cannot_grow_the_belief_without_bound():
    """256 fresh detections a step (the most a frame may carry) from a forger: the sightings kept stay
    within the belief's bound, the oldest forgotten and counted; each counts once against the map."""
    b = belief([hz(5, 5)], size=(20, 20))
    rng = np.random.default_rng(0)
    steps, n = 30, 256
    for step in range(steps):
        x, y = 10 + step % 3, 10  # anywhere on the grid: those out of view are never refuted
        dets = np.column_stack([rng.uniform(0, 19, n), rng.uniform(0, 19, n), np.ones(n), rng.integers(0, 2, n)])
        b.update(x, y, dets)
        assert len(b.seen) <= b.max_seen == 2 * 20 * 20
    assert b.forgotten > 0 and len(b.seen) == b.max_seen
    # every sighting no map had counted in its cell, by kind, however many were forgotten since
    assert sum(b.unmapped_seen[k].sum() for k in (CRATER, DUST)) >= steps * n - len(b.seen)


def test_cells_in_view_measured_in_a_box_equal_every_cell_measured():
    """update() measures only the box around the rover; off the grid, on cell centres, between them
    and at a reach of whole cells it must find exactly the cells measuring all of them finds."""
    rng = np.random.default_rng(3)
    for W, H in [(50, 50), (7, 31), (1, 1)]:
        b = MapBelief(np.zeros((0, 4)), 10.0, (W, H))
        for _ in range(400):
            x = rng.choice([rng.uniform(-30, W + 30), float(rng.integers(-3, W + 3))])
            y = rng.choice([rng.uniform(-30, H + 30), float(rng.integers(-3, H + 3))])
            reach = float(rng.choice([rng.uniform(0, 20), 12.0, 0.0, float(rng.integers(0, 15))]))
            every = np.hypot(b.cell_xy[:, 0] - x, b.cell_xy[:, 1] - y).reshape(W, H) <= reach
            assert np.array_equal(b._in_view(x, y, reach), every), (W, H, x, y, reach)


def test_with_nothing_seen_each_kind_holds_the_fitted_prior_gamma_exactly():
    """`etgoa prior fit` fits Gamma(alpha0, beta0) per cell and kind; the belief must start from exactly that
    (the pull toward the rate seen over the view, `unmapped_global_weight`, adds nothing before a cell is seen)."""
    b = belief([], unmapped_per_map=4.0, unmapped_strength=8.0, unmapped_global_weight=20.0)
    alpha0 = 4.0 / 900 * 8.0
    for k in (CRATER, DUST):
        shape, rate = b.rate(k)
        assert np.allclose(shape, alpha0) and np.allclose(rate, 8.0)
        assert b.expected_unmapped(k) == pytest.approx(4.0)  # unmapped_per_map: per kind over the grid


def test_many_sightings_of_both_kinds_give_each_kind_near_its_own_seen_rate():
    """60 craters and 20 dust zones no map had, on 2,500 cells all seen: each kind's mean rate per cell is near
    its own 0.024 / 0.008, not the pooled 0.032 split twice over (0.048 / 0.016 before the fix)."""
    rng = np.random.default_rng(3)
    cells = rng.choice(2500, 80, replace=False)
    det = [_h(c // 50, c % 50, CRATER if i < 60 else DUST, 0.5) for i, c in enumerate(cells)]
    b = MapBelief(np.zeros((0, 4)), 100.0, (50, 50), MapPrior(unmapped_strength=1.0))
    b.update(25, 25, det)
    assert b.viewed.all()
    for k, seen in ((CRATER, 60 / 2500), (DUST, 20 / 2500)):
        shape, rate = b.rate(k)
        assert (shape / rate).mean() == pytest.approx(seen, rel=0.15)
