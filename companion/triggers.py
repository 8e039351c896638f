"""The trigger: when does what the vehicle reports say the last assessment no longer holds?

Both read the SIs of each step's observation (`companion.surprise`) against the predictive
(`companion.predictives`): `ThresholdTrigger` the paper's per-step threshold, `EvidenceTrigger`
the evidence accumulated since the last assessment. `trigger_for` is the one place that reads
which the spec names ([assessment] trigger).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol


class Trigger(Protocol):
    """When to re-assess, from each step's SIs since the last assessment."""

    def reset(self) -> None:
        """A new assessment: start over."""

    def fires(self, si: dict[str, float]) -> bool:
        """Take one step's SIs (marginal -> SI) in; True: re-assess now."""

    def levels(self) -> dict[str, float]:
        """The evidence per marginal, for the record of an assessment it fired ({} if it keeps none)."""


def e_value(si: float, kappa: float = 0.5) -> float:
    """An SI read as a p-value (under the predictive, P(SI <= s) <= s), turned into an e-value by the
    calibrator e = kappa p^(kappa - 1): its mean over a p uniform on [0, 1] is 1, so under the model
    the e-value's expectation is at most 1. An SI of 0 (a count no rollout predicted) is infinite."""
    return math.inf if si <= 0.0 else kappa * si ** (kappa - 1.0)


@dataclass
class ThresholdTrigger:
    """The paper's trigger: re-assess at the first step whose SI is at most delta in some marginal.

    Under a model that is right, a predictive with spread still gives SI <= delta on about a delta
    share of steps, so over a long interval it fires at about that rate per marginal on nothing."""

    delta: dict[str, float]

    def reset(self) -> None:
        """A new assessment: nothing carries over."""

    def fires(self, si: dict[str, float]) -> bool:
        return any(si[m] <= d for m, d in self.delta.items())

    def levels(self) -> dict[str, float]:
        return {}


@dataclass
class EvidenceTrigger:
    """Re-assess when the evidence against the assessment's predictive has accumulated (an e-CUSUM).

    Per marginal m, since the last assessment,

        L_m(k) = max(1, L_m(k - 1)) * e(SI_m(k)),   L_m(0) = 1,    fire when L_m(k) >= 1 / delta_m

    with e() the calibrator of `e_value`. The product of e-values is a test martingale while the
    model holds, and the max(1, .) restarts it after a run of unsurprising steps, so a departure
    late in the interval is caught as fast as an early one; the mean number of steps to a false
    alarm is then at least 1 / delta (Shin, Ramdas & Rinaldo, e-detectors), as for the per-step
    threshold under a continuous predictive, but without its false alarm on every isolated
    unlucky step. The SI is read as the Monte Carlo p-value it is: N rollouts cannot resolve
    probabilities below 1 / (N + 1), so a count no rollout predicted counts as that, not as 0
    (at 1000 rollouts e = 15.8: two such steps in a row fire, one does not). A run of moderately
    surprising steps (SI 0.1 each: e = 1.58) fires within seven steps, which the per-step
    threshold never does.
    """

    delta: dict[str, float]
    kappa: float = 0.5
    floor: float = 0.0  # the smallest SI the predictive can resolve (1 / (rollouts + 1))
    level: dict[str, float] = field(init=False)

    def __post_init__(self):
        self.reset()

    def reset(self) -> None:
        self.level = {m: 1.0 for m in self.delta}

    def fires(self, si: dict[str, float]) -> bool:
        fire = False
        for m, d in self.delta.items():
            self.level[m] = max(self.level[m], 1.0) * e_value(max(si[m], self.floor), self.kappa)
            fire |= self.level[m] >= 1.0 / d
        return fire

    def levels(self) -> dict[str, float]:
        return dict(self.level)


def trigger_for(assessment) -> Trigger:
    """The trigger the spec's [assessment] names (trigger, delta; rollouts bound what an SI resolves)."""
    if assessment.trigger == "evidence":
        return EvidenceTrigger(dict(assessment.delta), floor=1.0 / (assessment.rollouts + 1))
    if assessment.trigger == "si":
        return ThresholdTrigger(dict(assessment.delta))
    raise ValueError(f"unknown trigger {assessment.trigger!r}")
