"""Surprise Index: the exact definition on hand-computed pmfs, its tables, the Gaussian variant."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import norm

from companion.predictives import PredictionTables
from companion.surprise import (
    si_exact,
    si_for,
    si_gaussian,
    si_table_from_counts,
)

# -------------------------------------------------------------------- hand-computed pmfs

@pytest.mark.parametrize("pmf,e,want", [
    ([0.1, 0.2, 0.3, 0.4], 0, 0.1),  # the least likely value: only its own mass
    ([0.1, 0.2, 0.3, 0.4], 1, 0.3),  # 0.1 + 0.2
    ([0.1, 0.2, 0.3, 0.4], 2, 0.6),
    ([0.1, 0.2, 0.3, 0.4], 3, 1.0),  # the mode
    ([0.5, 0.25, 0.25], 1, 0.5),  # ties count on both sides: 0.25 + 0.25
    ([0.5, 0.25, 0.25], 2, 0.5),
    ([0.5, 0.25, 0.25], 0, 1.0),
    ([0.25, 0.25, 0.25, 0.25], 2, 1.0),  # all tied: every value is unsurprising
    ([0.0, 0.0, 1.0], 2, 1.0),  # certain and right
    ([0.0, 0.0, 1.0], 0, 0.0),  # certain and wrong: zero probability
    ([0.5, 0.0, 0.5], 1, 0.0),  # a zero inside the support
    ([0.5, 0.0, 0.5], 7, 0.0),  # beyond the pmf
    ([0.5, 0.0, 0.5], -1, 0.0),  # negative counts cannot happen: zero
    ([0.4, 0.4, 0.2], 0, 1.0),  # two tied modes
])
def test_si_exact_hand_computed(pmf, e, want):
    assert si_exact(pmf, e) == pytest.approx(want, abs=1e-12)


def test_si_table_from_counts_hand_computed():
    counts = np.array([[1, 2, 3, 4],  # pmf 0.1 .. 0.4
                       [2, 1, 1, 0],  # ties at 1/4
                       [0, 0, 5, 0],  # certainty
                       [0, 0, 0, 0]])  # no rollout alive: nothing predicted
    want = np.array([[0.1, 0.3, 0.6, 1.0],
                     [1.0, 0.5, 0.5, 0.0],
                     [0.0, 0.0, 1.0, 0.0],
                     [0.0, 0.0, 0.0, 0.0]])
    np.testing.assert_allclose(si_table_from_counts(counts), want, atol=1e-12)


def test_si_table_equals_si_exact_row_by_row():
    rng = np.random.default_rng(7)
    counts = rng.integers(0, 6, size=(40, 9))
    counts[rng.random(counts.shape) < 0.3] = 0
    counts[5] = 0  # an empty row
    table = si_table_from_counts(counts)
    for t, row in enumerate(counts):
        n = row.sum()
        for e in range(row.size):
            want = si_exact(row / n, e) if n else 0.0
            assert table[t, e] == pytest.approx(want, abs=1e-12)


# -------------------------------------------------------------------- the experience buffer

def tables_from(samples_craters, alive, method="exact", floor=1.0):
    s = np.asarray(samples_craters)
    return PredictionTables.from_samples({"craters": s, "dust": np.zeros_like(s)}, np.asarray(alive, bool),
                                         si_for(method, floor))


def test_prediction_tables_lookup_matches_the_empirical_pmf():
    # 3 steps x 6 rollouts; the last two rollouts ended after step 1
    s = [[0, 0, 1, 1, 2, 3],
         [1, 1, 1, 2, 9, 9],
         [0, 2, 2, 2, 9, 9]]
    alive = [[1, 1, 1, 1, 1, 1],
             [1, 1, 1, 1, 0, 0],
             [1, 1, 1, 1, 0, 0]]
    p = tables_from(s, alive)
    assert p.horizon == 3
    assert list(p.alive) == [6, 4, 4]
    # step 1: pmf {0: 2/6, 1: 2/6, 2: 1/6, 3: 1/6}
    assert p.surprise(1, "craters", 0) == pytest.approx(1.0)
    assert p.surprise(1, "craters", 2) == pytest.approx(2 / 6)
    # step 2 counts only live rollouts: {1: 3/4, 2: 1/4}; the 9s of ended rollouts do not count
    assert p.surprise(2, "craters", 1) == pytest.approx(1.0)
    assert p.surprise(2, "craters", 2) == pytest.approx(0.25)
    assert p.surprise(2, "craters", 9) == 0.0
    assert p.surprise(3, "craters", 2) == pytest.approx(1.0)
    assert p.surprise(3, "craters", 0) == pytest.approx(0.25)
    # values beyond the table (more than any rollout saw) and negative values: zero probability
    assert p.surprise(1, "craters", 10) == 0.0
    assert p.surprise(1, "craters", 1000) == 0.0
    assert p.surprise(1, "craters", -1) == 0.0
    assert p.surprise(1, "dust", 0) == 1.0 and p.surprise(1, "dust", 1) == 0.0
    for k in (1, 2, 3):
        pmf = np.bincount(np.asarray(s)[k - 1][np.asarray(alive, bool)[k - 1]], minlength=11) / p.alive[k - 1]
        for v in range(11):
            assert p.surprise(k, "craters", v) == pytest.approx(si_exact(pmf, v), abs=1e-12)


def test_prediction_tables_cover_only_steps_with_live_rollouts():
    p = tables_from([[1, 1], [1, 1], [0, 0]], [[1, 1], [1, 0], [0, 0]])
    assert not p.covers(0)
    assert p.covers(1) and p.covers(2)
    assert not p.covers(3)  # every rollout had ended: the predictions ran out
    assert not p.covers(4)  # past the horizon


def test_prediction_tables_mean_and_std_are_of_live_rollouts():
    p = tables_from([[0, 2, 4, 100]], [[1, 1, 1, 0]])
    assert p.mean["craters"][0] == pytest.approx(2.0)
    assert p.std["craters"][0] == pytest.approx(np.std([0, 2, 4]))


# -------------------------------------------------------------------- Gaussian variant

@pytest.mark.parametrize("mu,sigma,x", [(3.0, 1.5, 3.0), (3.0, 1.5, 5.2), (3.0, 1.5, 0.1), (10.0, 4.0, 21.0),
                                        (0.4, 2.0, 0.0)])
def test_si_gaussian_is_the_two_sided_tail(mu, sigma, x):
    d = abs(x - mu)
    want = norm.cdf(mu - d, mu, sigma) + 1.0 - norm.cdf(mu + d, mu, sigma)  # F(mu - d) + 1 - F(mu + d)
    assert si_gaussian(mu, sigma, x, sigma_floor=1.0) == pytest.approx(want, rel=1e-9, abs=1e-15)
    assert si_gaussian(mu, sigma, x) == pytest.approx(2 * norm.sf(d / sigma), rel=1e-9, abs=1e-15)


def test_si_gaussian_floors_sigma():
    # a near-certain prediction (sigma 0.1) must not make a one-off count a 10-sigma surprise
    assert si_gaussian(2.0, 0.1, 3.0, sigma_floor=1.0) == pytest.approx(2 * norm.sf(1.0))
    assert si_gaussian(2.0, 0.0, 3.0, sigma_floor=2.0) == pytest.approx(2 * norm.sf(0.5))
    assert si_gaussian(2.0, 0.0, 2.0, sigma_floor=1.0) == 1.0


def test_prediction_tables_gaussian_method_uses_mean_and_std():
    s = [[0, 1, 2, 3, 4]]
    p = tables_from(s, np.ones((1, 5)), method="gaussian", floor=1.0)
    mu, sd = 2.0, float(np.std([0, 1, 2, 3, 4]))
    for v in (0, 2, 3, 7):
        assert p.surprise(1, "craters", v) == pytest.approx(2 * norm.sf(abs(v - mu) / max(sd, 1.0)))


# -------------------------------------------------------------------- properties

counts_rows = st.lists(st.integers(0, 12), min_size=1, max_size=12).filter(lambda r: sum(r) > 0)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(counts_rows)
def test_si_properties(row):
    counts = np.array(row)
    n = counts.sum()
    pmf = counts / n
    si = si_table_from_counts(counts[None, :])[0]
    exact = np.array([si_exact(pmf, e) for e in range(len(row))])
    np.testing.assert_allclose(si, exact, atol=1e-12)
    # bounds
    assert np.all((si >= 0) & (si <= 1 + 1e-12))
    # zero probability -> 0; positive probability -> at least its own mass
    assert np.all(si[counts == 0] == 0)
    assert np.all(si[counts > 0] >= pmf[counts > 0] - 1e-12)
    # SI of a mode is 1, unique or not
    assert np.allclose(si[counts == counts.max()], 1.0)
    # monotone in p(e): a more probable value is never more surprising; equal p, equal SI
    for a in range(len(row)):
        for b in range(len(row)):
            if counts[a] < counts[b]:
                assert si[a] <= si[b] + 1e-12
            elif counts[a] == counts[b]:
                assert si[a] == pytest.approx(si[b])
    # the p-value property: P(SI(E) <= alpha) <= alpha for every alpha, in exact integer arithmetic
    mass = np.round(si * n).astype(int)  # n * SI, an integer
    for alpha_n in range(n + 1):  # alpha = alpha_n / n; between these P(SI <= alpha) is constant
        assert counts[mass <= alpha_n].sum() <= alpha_n


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.lists(st.floats(0.0, 1.0, allow_nan=False), min_size=1, max_size=10).filter(lambda r: sum(r) > 1e-6),
       st.floats(0.0, 1.0))
def test_si_p_value_property_on_float_pmfs(weights, alpha):
    pmf = np.array(weights) / sum(weights)
    si = np.array([si_exact(pmf, e) for e in range(len(pmf))])
    assert np.all((si >= 0) & (si <= 1 + 1e-9))
    assert pmf[si <= alpha].sum() <= alpha + 1e-9


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.floats(-50, 50), st.floats(0, 20), st.floats(-100, 100), st.floats(0.5, 3))
def test_si_gaussian_in_unit_interval_and_decreasing_in_distance(mu, sigma, x, floor):
    a = si_gaussian(mu, sigma, x, floor)
    b = si_gaussian(mu, sigma, x + math.copysign(1.0, x - mu if x != mu else 1.0), floor)
    assert 0.0 <= a <= 1.0
    assert b <= a + 1e-15


# -- the conditioned predictive (weighted particles)

def test_weighted_si_equals_the_definition_on_equal_weights():
    from companion.surprise import si_weighted
    values = np.array([0, 0, 1, 1, 1, 2, 5])
    pmf = np.bincount(values) / len(values)
    for e in range(-1, 8):
        assert si_weighted(values, np.ones(len(values)), e) == pytest.approx(si_exact(pmf, e))


def test_the_conditioned_predictive_absorbs_a_mismatch_the_rollouts_explain():
    """Half the rollouts see 0 hazards throughout, half see 3; the vehicle sees 3.

    Against the per-step marginals 3 has SI 1 (a 50/50 tie) every step; what matters is that
    after absorbing it, the conditioned predictive expects 3 again and a return to 0 is the surprise.
    """
    from companion.predictives import ConditionedPredictions
    T, N = 5, 200
    v = np.zeros((T, N), int)
    v[:, N // 2:] = 3
    alive = np.ones((T, N), bool)
    cp = ConditionedPredictions.from_samples({"craters": v}, alive)
    assert cp.surprise(1, "craters", 3) == pytest.approx(1.0)
    cp.absorb(1, {"craters": 3})
    assert cp.surprise(2, "craters", 3) > 0.9
    assert cp.surprise(2, "craters", 0) < 0.05  # e^-3 of the mass: now surprising


def test_the_conditioned_predictive_only_counts_rollouts_still_running():
    from companion.predictives import ConditionedPredictions
    v = np.array([[1, 2], [1, 2]])
    alive = np.array([[True, True], [True, False]])
    cp = ConditionedPredictions.from_samples({"craters": v}, alive)
    cp.absorb(1, {"craters": 2})
    assert cp.covers(2)
    assert cp.surprise(2, "craters", 1) == pytest.approx(1.0)  # the one that still runs
    assert cp.surprise(2, "craters", 2) == 0.0
    assert not ConditionedPredictions.from_samples({"craters": v}, np.zeros((2, 2), bool)).covers(1)
