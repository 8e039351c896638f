"""The triggers: the SI read as evidence, how it accumulates, and how often each fires on nothing."""
from __future__ import annotations

import numpy as np
import pytest

from companion.triggers import EvidenceTrigger, ThresholdTrigger, e_value


def test_the_calibrator_is_an_e_value_and_an_unpredicted_count_is_infinite_evidence():
    from scipy.integrate import quad
    assert quad(e_value, 0, 1)[0] == pytest.approx(1.0, abs=1e-6)  # mean 1 under a uniform SI
    assert e_value(0.0) == float("inf") and e_value(1.0) == pytest.approx(0.5)


def test_the_evidence_trigger_accumulates_and_restarts():
    t = EvidenceTrigger({"craters": 0.05, "dust": 0.05})  # fires at 1 / 0.05 = 20
    assert t.fires({"craters": 0.0, "dust": 1.0})  # a count no rollout predicted: at once
    t.reset()
    assert not t.fires({"craters": 0.01, "dust": 1.0})  # e = 5: one unlucky step is not enough
    assert t.fires({"craters": 0.01, "dust": 1.0})  # 25: two in a row are
    t.reset()
    fired = [t.fires({"craters": 1.0, "dust": 0.1}) for _ in range(7)]  # e = 1.58 per step
    assert fired == [False] * 6 + [True]  # a sustained mild departure the per-step rule never sees
    t.reset()
    for _ in range(50):  # a long quiet run does not bank credit against a later departure
        assert not t.fires({"craters": 1.0, "dust": 1.0})
    assert t.levels()["craters"] == pytest.approx(0.5)
    assert not t.fires({"craters": 0.01, "dust": 1.0}) and t.fires({"craters": 0.01, "dust": 1.0})


def test_under_a_right_model_the_evidence_trigger_false_alarms_far_less_often():
    rng = np.random.default_rng(0)

    def run_length(trigger) -> int:
        for k in range(1, 5000):
            if trigger.fires({"c": rng.random()}):  # SI uniform: the model is right
                return k
        return 5000
    threshold = np.mean([run_length(ThresholdTrigger({"c": 0.05})) for _ in range(2000)])
    evidence = np.mean([run_length(EvidenceTrigger({"c": 0.05})) for _ in range(2000)])
    assert 18 < threshold < 23  # 1 / delta steps; the mean of 2000 has an sd of about 0.45
    assert evidence > 150  # measured 238 (sd of the mean about 5)
