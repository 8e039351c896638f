"""The compiled path's watching (companion/watch_kernel.py) against the numpy predictive: the same floats.

Each step a core asks the conditioned predictive whether it covers the step, the SI of each monitored count,
then absorbs the step and asks about the next one. On the compiled path those are compiled loops; they must
give what `ConditionedPredictions` gives, bit for bit, or a trigger could fire on one path and not the other.
"""
from __future__ import annotations

import numpy as np
import pytest

from companion.experience import ArrayRows
from companion.predictives import CompiledConditionedPredictions, ConditionedPredictions, predictive_for
from companion.rollout_kernel import AVAILABLE
from companion.surprise import ExactSI, GaussianSI

pytestmark = pytest.mark.skipif(not AVAILABLE, reason="numba not installed: the compiled path is not there")


def flows(seed: int):
    """Predicted counts and alive masks as assessments leave them: most rollouts running early, fewer later,
    counts of a few hazards in view (and now and then many), observations mostly among the predicted values."""
    rng = np.random.default_rng(seed)
    T, N = int(rng.integers(1, 60)), int(rng.choice([1, 7, 25, 200, 1000]))
    top = int(rng.choice([2, 5, 40]))
    values = {"craters": rng.integers(0, top, (T, N)), "dust": rng.integers(0, max(2, top // 2), (T, N))}
    alive = np.cumsum(rng.random((T, N)) < rng.choice([0.01, 0.1]), axis=0) == 0
    if rng.random() < 0.2:
        alive[T // 2:] = False  # every rollout ended: covers() says no
    obs = [{"craters": int(rng.integers(0, top + 3)), "dust": int(rng.integers(0, top))} for _ in range(T + 1)]
    if rng.random() < 0.5:
        obs = [{"dust": o["dust"], "craters": o["craters"]} for o in obs]  # the other order of multiplying
    return values, alive, obs, float(rng.choice([1.0, 0.5, 2.5]))


@pytest.mark.parametrize("seed", range(40))
def test_a_watched_interval_is_the_same_floats_on_both_paths(seed):
    values, alive, obs, bandwidth = flows(seed)
    ref = ConditionedPredictions.from_samples(values, alive, ExactSI(), bandwidth)
    fast = CompiledConditionedPredictions.from_samples(values, alive, ExactSI(), bandwidth)
    for k in range(0, ref.horizon + 2):
        assert fast.covers(k) == ref.covers(k)
        if not ref.covers(k):
            continue
        for m, e in obs[k - 1].items():
            got, want = fast.surprise(k, m, e), ref.surprise(k, m, e)
            assert got == want and type(got) is float or got == want, (k, m, e, got, want)
        fast.absorb(k, obs[k - 1])
        ref.absorb(k, obs[k - 1])
        assert fast.weights.dtype == ref.weights.dtype and np.array_equal(fast.weights, ref.weights), k


def test_no_particle_explains_it_keeps_the_survivors_on_both_paths():
    values = {"craters": np.zeros((3, 50), np.int64), "dust": np.zeros((3, 50), np.int64)}
    alive = np.ones((3, 50), bool)
    ref, fast = (kind.from_samples(values, alive, ExactSI(), 0.001)
                 for kind in (ConditionedPredictions, CompiledConditionedPredictions))
    for p in (ref, fast):
        p.absorb(1, {"craters": 900, "dust": 900})  # exp(-900 / 0.001) is 0 for every particle
    assert np.array_equal(ref.weights, fast.weights) and ref.weights.sum() == pytest.approx(1.0)


def test_the_compiled_watch_is_chosen_only_where_it_is_the_same():
    class A:
        predictive, si_method, gaussian_sigma_floor, bandwidth = "conditioned", "exact", 1.0, 1.0
    rows = ArrayRows({"craters": np.zeros((2, 3), np.int64)}, np.ones((2, 3), bool))
    assert type(predictive_for(A, compiled=True)(rows)) is CompiledConditionedPredictions
    assert type(predictive_for(A)(rows)) is ConditionedPredictions
    A.si_method = "gaussian"
    p = predictive_for(A, compiled=True)(rows)
    assert type(p) is ConditionedPredictions and isinstance(p.si, GaussianSI)


@pytest.mark.parametrize("seed", range(20))
def test_the_outlooks_terms_are_numpys_floats(seed):
    """The outlook's weighted delivery rate and effective sample size (EtGoaCore._outlook_fell), one compiled
    pass against the numpy expressions it replaces on the compiled path."""
    values, alive, obs, bandwidth = flows(seed)
    fast = CompiledConditionedPredictions.from_samples(values, alive, ExactSI(), bandwidth)
    rng = np.random.default_rng(1000 + seed)
    delivered = (rng.random(alive.shape[1]) < rng.random()).astype(float)
    for k in range(1, fast.horizon + 1):
        if not fast.covers(k):
            continue
        fast.absorb(k, obs[k - 1])
        w = fast.weights
        total = float(w.sum())
        got = fast.outlook_terms(delivered)
        assert got[0] == total
        if total > 0.0:
            w = w / total
            assert got[1:] == (float((w * delivered).sum()), float((w * w).sum())), k

