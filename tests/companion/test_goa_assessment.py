"""GOA: partial moments, the three mappings' published values, labels, outcome classes, goal choice."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import expit

from companion.goa import (
    GoalAssessment,
    OutcomeAssessment,
    assess_goals,
    choose_goal,
    label,
    map_confidence,
    outcome_classes,
    partial_moments,
)
from companion.rollouts import Rollouts
from mission_specs import Outcome

# -------------------------------------------------------------------- partial moments

@pytest.mark.parametrize("pmf,z,upm,lpm", [
    # LPM = sum_{i<z} (z - i) p_i ; UPM = sum_{i>=z} (i - z + 1) p_i
    ([0.2, 0.3, 0.5], 1, 0.3 * 1 + 0.5 * 2, 0.2 * 1),
    ([0.2, 0.3, 0.5], 2, 0.5 * 1, 0.2 * 2 + 0.3 * 1),
    ([0.2, 0.3, 0.5], 0, 0.2 * 1 + 0.3 * 2 + 0.5 * 3, 0.0),  # every class acceptable
    ([0.2, 0.3, 0.5], 3, 0.0, 0.2 * 3 + 0.3 * 2 + 0.5 * 1),  # no class acceptable
    ([0.25, 0.75], 1, 0.75, 0.25),  # binary: UPM = p, LPM = 1 - p
    ([0.0, 1.0], 1, 1.0, 0.0),
    ([1.0, 0.0], 1, 0.0, 1.0),
    ([0.1, 0.0, 0.0, 0.4, 0.5], 2, 0.4 * 2 + 0.5 * 3, 0.1 * 2),
])
def test_partial_moments_hand_computed(pmf, z, upm, lpm):
    got_upm, got_lpm = partial_moments(pmf, z)
    assert got_upm == pytest.approx(upm, abs=1e-12)
    assert got_lpm == pytest.approx(lpm, abs=1e-12)


# -------------------------------------------------------------------- mappings

@pytest.mark.parametrize("upm,lpm", [(0.5, 0.5), (1.3, 0.2), (0.5, 0.7), (0.9, 0.1), (0.1, 0.9), (2.3, 0.4)])
def test_expit_mapping_published_form(upm, lpm):
    assert map_confidence(upm, lpm, "expit") == pytest.approx(expit(upm / lpm - 1.0), rel=1e-12)


def test_expit_mapping_values_and_edge_cases():
    assert map_confidence(0.5, 0.5, "expit") == pytest.approx(0.5)  # UPM = LPM: about even
    assert map_confidence(0.9, 0.1, "expit") == pytest.approx(1 / (1 + math.exp(-8.0)))  # p = .9 -> 0.99966
    assert map_confidence(1e-9, 1.0, "expit") == pytest.approx(expit(-1.0))  # -> 0.269 as p -> 0 ...
    assert map_confidence(0.0, 1.0, "expit") == 0.0  # ... and jumps to 0 at UPM = 0
    assert map_confidence(1.0, 0.0, "expit") == 1.0  # LPM = 0: GOA = 1
    assert map_confidence(0.0, 0.0, "expit") == 1.0  # nothing below the threshold


@pytest.mark.parametrize("upm,lpm", [(0.5, 0.5), (1.3, 0.2), (0.5, 0.7), (0.9, 0.1), (0.1, 0.9)])
def test_tanh_mapping_published_form(upm, lpm):
    assert map_confidence(upm, lpm, "tanh") == pytest.approx(math.tanh(0.15 * upm / lpm), rel=1e-12)


def test_tanh_mapping_values_and_edge_cases():
    assert map_confidence(0.5, 0.5, "tanh") == pytest.approx(0.148885, abs=1e-6)  # tanh(0.15)
    assert map_confidence(0.9, 0.1, "tanh") == pytest.approx(math.tanh(1.35))  # 0.874
    assert map_confidence(1.0, 0.0, "tanh") == 1.0
    assert map_confidence(0.0, 1.0, "tanh") == 0.0


@pytest.mark.parametrize("upm,lpm,want", [(0.5, 0.5, 0.5), (1.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.3, 0.2, 1.3 / 1.5),
                                          (0.0, 0.0, 0.5)])
def test_margin_mapping_is_israelsen_rescaled(upm, lpm, want):
    # ((UPM - LPM) / (UPM + LPM) + 1) / 2 = UPM / (UPM + LPM)
    assert map_confidence(upm, lpm, "margin") == pytest.approx(want)
    if upm + lpm:
        assert map_confidence(upm, lpm, "margin") == pytest.approx(((upm - lpm) / (upm + lpm) + 1) / 2)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.floats(0.0, 1.0))
def test_margin_equals_success_probability_for_the_binary_outcome(p):
    upm, lpm = partial_moments([1.0 - p, p], 1)
    assert map_confidence(upm, lpm, "margin") == pytest.approx(p, abs=1e-12)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.floats(0.0, 1.0), min_size=2, max_size=8).filter(lambda w: sum(w) > 1e-6), st.data())
def test_every_mapping_lies_in_the_unit_interval(weights, data):
    pmf = np.array(weights) / sum(weights)
    z = data.draw(st.integers(0, len(pmf) - 1))
    upm, lpm = partial_moments(pmf, z)
    for mapping in ("margin", "expit", "tanh"):
        assert 0.0 <= map_confidence(upm, lpm, mapping) <= 1.0


def test_unknown_mapping_is_an_error():
    with pytest.raises(ValueError):
        map_confidence(0.5, 0.5, "sigmoid")


# -------------------------------------------------------------------- labels

@pytest.mark.parametrize("conf,name", [
    (0.0, "highly unlikely"), (0.0999, "highly unlikely"),
    (0.1, "unlikely"), (0.3999, "unlikely"),
    (0.4, "about even"), (0.5999, "about even"),
    (0.6, "likely"), (0.8999, "likely"),
    (0.9, "highly likely"), (1.0, "highly likely"),
])
def test_labels_at_their_boundaries(conf, name):
    assert label(conf) == name


# -------------------------------------------------------------------- outcome classes

def test_outcome_classes_delivered_is_binary():
    ranks, K, z = outcome_classes(Outcome("delivered"), np.array([True, False, True]), np.zeros(3), np.zeros(3), 5)
    assert list(ranks) == [1, 0, 1] and K == 2 and z == 1


def test_outcome_classes_crater_hits_fewer_is_better():
    hits = np.array([0, 1, 2, 3, 5, 7])
    ranks, K, z = outcome_classes(Outcome("crater_hits", threshold=2), np.ones(6, bool), hits, np.zeros(6), 5)
    assert K == 6  # 0..5 hits
    assert list(ranks) == [5, 4, 3, 2, 0, 0]  # rank = B - min(hits, B)
    assert z == 3  # at most 2 hits acceptable <=> rank >= 3
    assert [r >= z for r in ranks] == [h <= 2 for h in hits]


def test_outcome_classes_time_less_is_better():
    delivered = np.array([True, True, True, True, False])
    reach = np.array([10, 20, 25, 90, 10])
    ranks, K, z = outcome_classes(Outcome("time", threshold=20, bins=(20, 40)), delivered, np.zeros(5), reach, 5)
    assert K == 3
    assert list(ranks) == [2, 2, 1, 0, 0]  # <= 20 best, <= 40, later or undelivered worst
    assert z == 2  # within 20 steps acceptable


def test_assess_goals_reports_success_probability_and_pmfs():
    n = 4
    ro = Rollouts(goals=np.array([0, 1]), n=n, path=np.zeros((3, 2 * n), np.int32),
                  delivered=np.array([1, 1, 1, 0, 0, 0, 1, 0], bool),
                  final_hits=np.array([0, 1, 2, 5, 5, 0, 0, 3]),
                  reach_step=np.array([2, 3, 3, 4, 4, 4, 1, 4]), done_step=np.array([2, 3, 3, 3, 3, 3, 1, 3]))
    res = assess_goals(ro, ["A", "B"], (Outcome("delivered"), Outcome("crater_hits", threshold=1)), "margin", 5)
    a, b = res
    assert (a.name, b.name) == ("A", "B")
    assert a.success_probability == pytest.approx(0.75) and b.success_probability == pytest.approx(0.25)
    assert a.confidence == pytest.approx(0.75)  # margin = P(delivered)
    assert a.outcomes[0].pmf == (0.25, 0.75)
    hits = a.outcomes[1]
    assert hits.pmf == pytest.approx((0.25, 0, 0, 0.25, 0.25, 0.25))  # ranks 5 - hits: 5, 4, 3, 0
    assert hits.z_star == 4
    assert a.label == "likely" and b.label == "unlikely"
    d = a.as_dict()
    assert d["success_probability"] == a.success_probability and set(d["outcomes"]) == {"delivered", "crater_hits"}


# -------------------------------------------------------------------- goal choice

def fake(goal: int, conf: float) -> GoalAssessment:
    oa = OutcomeAssessment("delivered", conf, label(conf), (1 - conf, conf), 1, conf, 1 - conf)
    return GoalAssessment(goal, f"G{goal}", conf, (oa,))


GOALS = np.array([[10.0, 0.0], [0.0, 3.0], [0.0, -3.0], [4.0, 0.0]])


def test_choose_goal_is_argmax():
    assert choose_goal([fake(0, 0.9), fake(1, 0.4), fake(2, 0.1), fake(3, 0.6)], GOALS, 0, 0) == 0


def test_choose_goal_ties_go_to_the_closest_goal():
    assert choose_goal([fake(0, 0.8), fake(1, 0.5), fake(2, 0.5), fake(3, 0.8)], GOALS, 0, 0) == 3
    assert choose_goal([fake(0, 0.8), fake(1, 0.5), fake(2, 0.5), fake(3, 0.8)], GOALS, 9, 0) == 0


def test_choose_goal_equal_distance_ties_go_to_the_lowest_index():
    assert choose_goal([fake(0, 0.2), fake(1, 0.7), fake(2, 0.7), fake(3, 0.2)], GOALS, 0, 0) == 1


def test_forecast_quantiles_are_numpys_inverted_cdf():
    from companion.goa import FORECAST_QUANTILES, _quantiles

    rng = np.random.default_rng(3)
    for _ in range(3000):
        a = rng.integers(0, 300, int(rng.integers(1, 1200)))
        assert _quantiles(a, FORECAST_QUANTILES) == np.quantile(a, FORECAST_QUANTILES, method="inverted_cdf").tolist()
    for n in (10, 20, 30, 100, 1000):  # q n exactly an integer, where rounding would tip it
        a = np.arange(n)
        assert _quantiles(a, FORECAST_QUANTILES) == np.quantile(a, FORECAST_QUANTILES, method="inverted_cdf").tolist()
