"""Surprise Index (Zagorecki et al.), as ET-GOA uses it to decide when to re-assess.

Exact, for a discrete predicted pmf p and an observed value e (inclusive of ties):

    SI(e) = sum_{E : p(E) <= p(e)} p(E)

so a certain and correct prediction gives 1 and a value the model gave no mass gives 0.
Gaussian (the authors' code, which had only 25 rollouts): with d = |x - mu|,

    SI(x) = F(mu - d) + 1 - F(mu + d) = erfc(d / (sigma sqrt 2)),  sigma floored.

`PredictionTables` precomputes, when an assessment is made, SI for every step and every
possible count, so checking an observation is one lookup.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def si_exact(pmf, e: int) -> float:
    """Reference definition over an explicit pmf (index = value); values outside have p = 0."""
    p = np.asarray(pmf, float)
    if e < 0 or e >= len(p) or p[e] <= 0.0:
        return 0.0
    return float(p[p <= p[e]].sum())


def si_gaussian(mu: float, sigma: float, x: float, sigma_floor: float = 1.0) -> float:
    sigma = max(float(sigma), sigma_floor)
    d = abs(float(x) - float(mu))
    return math.erfc(d / (sigma * math.sqrt(2.0)))


def si_table_from_counts(counts: np.ndarray) -> np.ndarray:
    """counts (T, V) of rollouts per step and value -> SI (T, V) for every value.

    Works on integer counts, so ties are exact: SI[t, e] = sum_{E: n_E <= n_e} n_E / n_t.
    """
    counts = np.asarray(counts, np.int64)
    n = counts.sum(axis=1, keepdims=True)
    le = counts[:, None, :] <= counts[:, :, None]  # le[t, e, E] = n_E <= n_e
    mass = (le * counts[:, None, :]).sum(axis=2)
    si = np.where(n > 0, mass / np.maximum(n, 1), 0.0)
    return np.where(counts > 0, si, 0.0)


@dataclass
class PredictionTables:
    """The experience buffer: per-step predicted marginals of the chosen goal's rollouts.

    Row k - 1 holds the prediction for k steps after the assessment. Only rollouts still
    running at that step (not yet delivered or broken) contribute, since the vehicle is
    observed only while it runs.
    """

    marginals: tuple[str, ...]
    counts: dict[str, np.ndarray]  # marginal -> (T, V) rollout counts per value
    si: dict[str, np.ndarray]  # marginal -> (T, V) exact SI per value
    mean: dict[str, np.ndarray]  # marginal -> (T,)
    std: dict[str, np.ndarray]  # marginal -> (T,)
    alive: np.ndarray  # (T,) rollouts contributing at each step
    method: str = "exact"
    sigma_floor: float = 1.0

    @classmethod
    def from_samples(cls, samples: dict[str, np.ndarray], alive: np.ndarray, method="exact", sigma_floor=1.0):
        """samples: marginal -> (T, N) observed values per step and rollout; alive (T, N) bool."""
        counts, si, mean, std = {}, {}, {}, {}
        T = alive.shape[0]
        n_alive = alive.sum(axis=1)
        for m, s in samples.items():
            V = int(s.max()) + 1 if s.size else 1
            flat = (np.arange(T)[:, None] * V + s)[alive]
            c = np.bincount(flat, minlength=T * V).reshape(T, V)
            counts[m] = c
            si[m] = si_table_from_counts(c) if method == "exact" else np.zeros((T, 0))
            vals = np.arange(V)
            nz = np.maximum(n_alive, 1)
            mu = (c * vals).sum(axis=1) / nz
            mean[m] = mu
            std[m] = np.sqrt(np.maximum((c * vals**2).sum(axis=1) / nz - mu**2, 0.0))
        return cls(tuple(samples), counts, si, mean, std, n_alive, method, sigma_floor)

    @property
    def horizon(self) -> int:
        return int(self.alive.shape[0])

    def covers(self, k: int) -> bool:
        """Whether there is a prediction for k steps after the assessment."""
        return 1 <= k <= self.horizon and self.alive[k - 1] > 0

    def absorb(self, k: int, observed: dict[str, int]) -> None:
        """The paper's per-step marginals are not conditioned on the path: nothing to do."""

    def surprise(self, k: int, marginal: str, value: int) -> float:
        """SI of an observed value k steps after the assessment (caller checks covers(k))."""
        if self.method == "gaussian":
            return si_gaussian(self.mean[marginal][k - 1], self.std[marginal][k - 1], value, self.sigma_floor)
        row = self.si[marginal][k - 1]
        return float(row[value]) if 0 <= value < row.shape[0] else 0.0


def si_weighted(values: np.ndarray, weights: np.ndarray, e: int) -> float:
    """Exact SI of e under the pmf of particles (values, weights): sum of p(E) over p(E) <= p(e)."""
    total = weights.sum()
    if total <= 0.0 or e < 0 or not len(values):
        return 0.0
    pmf = np.bincount(values, weights=weights) / total
    if e >= len(pmf) or pmf[e] <= 0.0:
        return 0.0
    return float(pmf[pmf <= pmf[e] * (1.0 + 1e-9)].sum())  # ties up to rounding of the weighted sums


@dataclass
class ConditionedPredictions:
    """The experience buffer as weighted particles: the prediction at each step is conditioned on what
    the vehicle has reported since the assessment.

    Each of the chosen goal's rollouts is a particle with its predicted count per marginal and step.
    After the observation e_k at step k, every particle is reweighted by how well it explained it,

        w_i <- alive_i(k) prod_m exp(-|e_{k,m} - v_{i,m}(k)| / bandwidth)

    so the prediction for step k+1 comes from the rollouts that agree with what was just seen. A
    mismatch that the rollouts can explain is absorbed at once and does not fire again on the next
    step; an observation that no particle explains (SI <= delta) still does. Only the last
    observation weighs (w_i restarts from alive_i(k) each step): multiplying the weights over a whole
    path leaves one or two rollouts standing within twenty steps, since rollouts drift apart in
    position, and a predictive of two particles is surprised by everything. The per-step marginals
    of `PredictionTables` are the special case of never reweighting (the paper's trigger).
    """

    values: dict[str, np.ndarray]  # marginal -> (T, N) predicted counts
    alive: np.ndarray  # (T, N) bool: rollout i still running at step k
    weights: np.ndarray  # (N,)
    bandwidth: float = 1.0
    method: str = "exact"
    sigma_floor: float = 1.0

    @classmethod
    def from_samples(cls, samples: dict[str, np.ndarray], alive: np.ndarray, method="exact", sigma_floor=1.0,
                     bandwidth=1.0):
        n = alive.shape[1]
        return cls({m: np.asarray(v, np.int64) for m, v in samples.items()}, alive, np.full(n, 1.0 / max(n, 1)),
                   bandwidth, method, sigma_floor)

    @property
    def horizon(self) -> int:
        return int(self.alive.shape[0])

    def _w(self, k: int) -> np.ndarray:
        return self.weights * self.alive[k - 1]

    def covers(self, k: int) -> bool:
        return 1 <= k <= self.horizon and self._w(k).sum() > 1e-300

    def surprise(self, k: int, marginal: str, value: int) -> float:
        w, v = self._w(k), self.values[marginal][k - 1]
        if self.method == "gaussian":
            mu = float((w * v).sum() / w.sum())
            sd = math.sqrt(max(float((w * (v - mu) ** 2).sum() / w.sum()), 0.0))
            return si_gaussian(mu, sd, value, self.sigma_floor)
        return si_weighted(v, w, int(value))

    def absorb(self, k: int, observed: dict[str, int]) -> None:
        """Condition on the observation at step k (call after its surprise was checked)."""
        if not self.covers(k):
            return
        w = self.alive[k - 1] / max(self.alive.shape[1], 1)  # the last step only: see the class doc
        for m, e in observed.items():
            w = w * np.exp(-np.abs(self.values[m][k - 1] - int(e)) / self.bandwidth)
        total = w.sum()
        # no particle explains it at all: keep the step's survivors rather than divide by zero
        self.weights = w / total if total > 1e-300 else self._w(k) / self._w(k).sum()


# -- the trigger: when does what the vehicle reports say the last assessment no longer holds?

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


def make_trigger(kind: str, delta: dict[str, float], rollouts: int) -> ThresholdTrigger | EvidenceTrigger:
    if kind == "evidence":
        return EvidenceTrigger(dict(delta), floor=1.0 / (rollouts + 1))
    return ThresholdTrigger(dict(delta))
