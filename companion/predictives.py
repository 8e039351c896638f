"""The experience buffer: what the last assessment's rollouts predicted the vehicle would report.

`PredictionTables` (the paper's) keeps the per-step marginals of the chosen goal's rollouts and
precomputes, when an assessment is made, SI for every step and every possible count, so checking
an observation is one lookup. `ConditionedPredictions` keeps the rollouts as weighted particles
and conditions the prediction for the next step on what the vehicle reported.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.surprise import si_gaussian, si_table_from_counts, si_weighted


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
