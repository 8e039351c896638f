"""Surprise Index (Zagorecki et al.), as ET-GOA uses it to decide when to re-assess.

Exact, for a discrete predicted pmf p and an observed value e (inclusive of ties):

    SI(e) = sum_{E : p(E) <= p(e)} p(E)

so a certain and correct prediction gives 1 and a value the model gave no mass gives 0.
Gaussian (the authors' code, which had only 25 rollouts): with d = |x - mu|,

    SI(x) = F(mu - d) + 1 - F(mu + d) = erfc(d / (sigma sqrt 2)),  sigma floored.

Which of the two a mission uses ([assessment] si_method) is chosen once, by `si_for`: the
predictives hold a `SurpriseIndex` and never ask which one it is.

The predictives an observation is scored against: `companion.predictives`; when the scores
say to re-assess: `companion.triggers`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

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


def si_weighted(values: np.ndarray, weights: np.ndarray, e: int) -> float:
    """Exact SI of e under the pmf of particles (values, weights): sum of p(E) over p(E) <= p(e)."""
    total = weights.sum()
    if total <= 0.0 or e < 0 or not len(values):
        return 0.0
    pmf = np.bincount(values, weights=weights) / total
    if e >= len(pmf) or pmf[e] <= 0.0:
        return 0.0
    return float(pmf[pmf <= pmf[e] * (1.0 + 1e-9)].sum())  # ties up to rounding of the weighted sums


class SurpriseIndex(Protocol):
    """How an observed count is scored against a predicted distribution of counts."""

    def tabulate(self, counts: np.ndarray, mean: np.ndarray, std: np.ndarray) -> Any:
        """What scoring needs of one marginal's rollout counts (T, V) and their per-step moments,
        computed once when the assessment is made so that a step costs a lookup."""

    def lookup(self, table: Any, k: int, value: int) -> float:
        """SI of `value` k steps after the assessment, from what `tabulate` made."""

    def weighted(self, values: np.ndarray, weights: np.ndarray, value: int) -> float:
        """SI of `value` under the weighted particles (values, weights)."""


@dataclass(frozen=True)
class ExactSI:
    """The definition over the predicted pmf itself: ties included, a value no rollout predicted scores 0."""

    def tabulate(self, counts: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
        return si_table_from_counts(counts)

    def lookup(self, table: np.ndarray, k: int, value: int) -> float:
        row = table[k - 1]
        return float(row[value]) if 0 <= value < row.shape[0] else 0.0

    def weighted(self, values: np.ndarray, weights: np.ndarray, value: int) -> float:
        return si_weighted(values, weights, int(value))


@dataclass(frozen=True)
class GaussianSI:
    """The authors' code: the two-sided tail of a normal with the prediction's mean and floored spread."""

    sigma_floor: float = 1.0

    def tabulate(self, counts: np.ndarray, mean: np.ndarray, std: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return mean, std  # a normal reads nothing of the counts but their moments

    def lookup(self, table: tuple[np.ndarray, np.ndarray], k: int, value: int) -> float:
        mean, std = table
        return si_gaussian(mean[k - 1], std[k - 1], value, self.sigma_floor)

    def weighted(self, values: np.ndarray, weights: np.ndarray, value: int) -> float:
        total = weights.sum()
        mu = float((weights * values).sum() / total)
        sd = math.sqrt(max(float((weights * (values - mu) ** 2).sum() / total), 0.0))
        return si_gaussian(mu, sd, value, self.sigma_floor)


def si_for(method: str, sigma_floor: float = 1.0) -> SurpriseIndex:
    """The SI the spec's [assessment] si_method names (gaussian_sigma_floor: the Gaussian's floor)."""
    if method == "exact":
        return ExactSI()
    if method == "gaussian":
        return GaussianSI(sigma_floor)
    raise ValueError(f"unknown SI method {method!r}")
