"""`assess_goals` scores every goal at once; it must give exactly the numbers of scoring goal by goal with the
per-goal functions (`outcome_classes`, `partial_moments`, `rollout_forecast`), which the loop below does."""
import numpy as np
import pytest

from companion import goa
from companion.rollouts import Rollouts
from mission_specs.schema import Outcome

T = 250


def _goal_by_goal(ro, names, outcomes, mapping, B):
    out = []
    for j, g in enumerate(ro.goals):
        cols = ro.columns(j)
        d, h, r = ro.delivered[cols], ro.final_hits[cols], ro.reach_step[cols]
        results = []
        for oc in outcomes:
            ranks, K, z = goa.outcome_classes(oc, d, h, r, B)
            pmf = np.bincount(ranks, minlength=K)[:K] / max(len(ranks), 1)
            upm, lpm = goa.partial_moments(pmf, z)
            conf = goa.map_confidence(upm, lpm, mapping)
            results.append(goa.OutcomeAssessment(oc.name, conf, goa.label(conf), tuple(float(p) for p in pmf), z,
                                                 upm, lpm))
        out.append(goa.GoalAssessment(int(g), names[int(g)], float(d.mean()), tuple(results),
                                      goa.rollout_forecast(d, h, r)))
    return out


def _cases(seed: int, count: int):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        G, n, B = int(rng.integers(1, 5)), int(rng.choice([1, 2, 3, 7, 10, 25, 30, 1000])), int(rng.integers(1, 12))
        d = rng.random(G * n) < rng.random()
        h = rng.integers(0, B + 1, G * n)
        # some undelivered rollouts reached all the same (past the budget): their steps are no arrival
        r = np.where(d | (rng.random(G * n) < 0.3), rng.integers(1, T + 1, G * n), T + 1)
        edges = tuple(sorted(rng.choice(np.arange(10, T), int(rng.integers(1, 9)), replace=False).astype(float)))
        outcomes = [Outcome("delivered"), Outcome("crater_hits", float(rng.integers(1, B + 1))),
                    Outcome("time", float(rng.choice(edges)), edges)]
        yield Rollouts(np.arange(G), n, None, d, h, r, r), [f"goal {i}" for i in range(G)], outcomes, B


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("mapping", ["margin", "expit", "tanh"])
def test_all_goals_at_once_equal_goal_by_goal(mapping, compiled):
    """Both paths: numpy's reductions over (G, n) arrays and the compiled loop (`companion.goa_kernel`)."""
    if compiled:
        pytest.importorskip("numba")
    for ro, names, outcomes, B in _cases(1, 600):
        got = goa.assess_goals(ro, names, outcomes, mapping, B, compiled)
        assert got == _goal_by_goal(ro, names, outcomes, mapping, B)
        # the same Python types as well as values (the forecasts go out as JSON)
        assert all(type(v) is int for a in got for k in ("hits", "steps_to_goal") for v in a.forecast[k] or [])


@pytest.mark.parametrize("spread", [3, 100])  # the compiled loop counts short ranges and sorts long ones
@pytest.mark.parametrize("compiled", [False, True])
def test_forecast_quantiles_are_numpy_inverted_cdf_on_distinct_values(compiled, spread):
    """Arrival steps all different, so a quantile one position off shows (the cases above have many ties)."""
    if compiled:
        pytest.importorskip("numba")
    rng = np.random.default_rng(3)
    for n in (7, 10, 25, 30, 60, 70, 1000):
        r = rng.permutation(np.arange(1, n + 1)) * spread
        ro = Rollouts(np.arange(1), n, None, np.ones(n, bool), np.zeros(n, np.int64), r, r)
        got = goa.assess_goals(ro, ["g"], [Outcome("delivered")], "margin", 5, compiled)[0].forecast
        want = np.quantile(r, goa.FORECAST_QUANTILES, method="inverted_cdf").astype(int).tolist()
        assert got["steps_to_goal"] == want, n
