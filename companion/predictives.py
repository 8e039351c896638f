"""The experience buffer: what the last assessment's rollouts predicted the vehicle would report.

Two predictives, [assessment] predictive, each scoring with the `SurpriseIndex` it was given:

    marginal     `PredictionTables` (the paper's): the per-step marginals of the chosen goal's
                 rollouts, tabulated when the assessment is made, so an observation is one lookup
    conditioned  `ConditionedPredictions`: the rollouts as weighted particles, the prediction for
                 the next step conditioned on what the vehicle just reported

Only the second takes observations in, so only it is a `ConditionedPredictive`; the core asks the
predictive which it is rather than the spec which it named. `predictive_for` is the one place
that reads the spec's choice.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from companion import watch_kernel as wk  # its kernels exist only with numba; read at call time
from companion.surprise import ExactSI, SurpriseIndex, si_for


class Predictive(Protocol):
    """What the last assessment's rollouts predict the vehicle reports k steps on, per marginal."""

    @property
    def horizon(self) -> int: ...

    def covers(self, k: int) -> bool:
        """Whether there is a prediction for k steps after the assessment."""

    def surprise(self, k: int, marginal: str, value: int) -> float:
        """SI of an observed value k steps after the assessment (the caller checks covers(k))."""


@runtime_checkable
class ConditionedPredictive(Predictive, Protocol):
    """A predictive that takes in what the vehicle reports, so its rollouts carry weights: the core
    hands it each step after checking the step's surprise, and the outlook reads the weights."""

    weights: np.ndarray  # (N,) one per rollout of the chosen goal

    def absorb(self, k: int, observed: dict[str, int]) -> None:
        """Condition on the observation k steps after the assessment."""

    def outlook_terms(self, delivered: np.ndarray) -> tuple[float, float, float]:
        """(sum w, sum (w / sum w) * delivered, sum (w / sum w)^2): the outlook's weighted rate and its ESS."""


@dataclass
class PredictionTables:
    """The experience buffer: per-step predicted marginals of the chosen goal's rollouts.

    Row k - 1 holds the prediction for k steps after the assessment. Only rollouts still
    running at that step (not yet delivered or broken) contribute, since the vehicle is
    observed only while it runs.
    """

    marginals: tuple[str, ...]
    counts: dict[str, np.ndarray]  # marginal -> (T, V) rollout counts per value
    mean: dict[str, np.ndarray]  # marginal -> (T,)
    std: dict[str, np.ndarray]  # marginal -> (T,)
    alive: np.ndarray  # (T,) rollouts contributing at each step
    si: SurpriseIndex = ExactSI()
    tables: dict[str, Any] = field(default_factory=dict)  # marginal -> what `si` tabulated of its counts

    @classmethod
    def from_samples(cls, samples: dict[str, np.ndarray], alive: np.ndarray, si: SurpriseIndex = ExactSI()):
        """samples: marginal -> (T, N) observed values per step and rollout; alive (T, N) bool."""
        counts, tables, mean, std = {}, {}, {}, {}
        T = alive.shape[0]
        n_alive = alive.sum(axis=1)
        for m, s in samples.items():
            V = int(s.max()) + 1 if s.size else 1
            flat = (np.arange(T)[:, None] * V + s)[alive]
            c = np.bincount(flat, minlength=T * V).reshape(T, V)
            counts[m] = c
            vals = np.arange(V)
            nz = np.maximum(n_alive, 1)
            mu = (c * vals).sum(axis=1) / nz
            mean[m] = mu
            std[m] = np.sqrt(np.maximum((c * vals**2).sum(axis=1) / nz - mu**2, 0.0))
            tables[m] = si.tabulate(c, mean[m], std[m])
        return cls(tuple(samples), counts, mean, std, n_alive, si, tables)

    @property
    def horizon(self) -> int:
        return int(self.alive.shape[0])

    def covers(self, k: int) -> bool:
        """Whether there is a prediction for k steps after the assessment."""
        return 1 <= k <= self.horizon and self.alive[k - 1] > 0

    def surprise(self, k: int, marginal: str, value: int) -> float:
        """SI of an observed value k steps after the assessment (caller checks covers(k))."""
        return self.si.lookup(self.tables[marginal], k, value)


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
    si: SurpriseIndex = ExactSI()
    # (k, the weights it was made of, their product with step k's alive mask, its sum): a step asks for the
    # same product four times (covers, one SI per marginal, absorb), and the weights change only in absorb
    _step_w: tuple | None = field(default=None, init=False, repr=False, compare=False)

    @classmethod
    def from_samples(cls, samples: dict[str, np.ndarray], alive: np.ndarray, si: SurpriseIndex = ExactSI(),
                     bandwidth=1.0):
        n = alive.shape[1]
        return cls({m: np.asarray(v, np.int64) for m, v in samples.items()}, alive, np.full(n, 1.0 / max(n, 1)),
                   bandwidth, si)

    @property
    def horizon(self) -> int:
        return int(self.alive.shape[0])

    @property
    def n(self) -> int:
        """Rollouts (particles) of the chosen goal."""
        return int(self.alive.shape[1])

    def predicted(self, marginal: str, k: int) -> np.ndarray:
        """(N,) each rollout's predicted count of `marginal` k steps after the assessment."""
        return self.values[marginal][k - 1]

    def running(self, k: int) -> np.ndarray:
        """(N,) which rollouts still run k steps after the assessment."""
        return self.alive[k - 1]

    def _w(self, k: int) -> np.ndarray:
        return self._w_sum(k)[0]

    def _w_sum(self, k: int) -> tuple[np.ndarray, float]:
        c = self._step_w
        if c is None or c[0] != k or c[1] is not self.weights:
            w = self.weights * self.running(k)
            c = self._step_w = (k, self.weights, w, w.sum())
        return c[2], c[3]

    def covers(self, k: int) -> bool:
        return 1 <= k <= self.horizon and self._w_sum(k)[1] > 1e-300

    def surprise(self, k: int, marginal: str, value: int) -> float:
        return self.si.weighted(self.predicted(marginal, k), self._w(k), value)

    def absorb(self, k: int, observed: dict[str, int]) -> None:
        """Condition on the observation at step k (call after its surprise was checked)."""
        if not self.covers(k):
            return
        w = self.running(k) / max(self.n, 1)  # the last step only: see the class doc
        for m, e in observed.items():
            w = w * np.exp(-np.abs(self.predicted(m, k) - int(e)) / self.bandwidth)
        total = w.sum()
        # no particle explains it at all: keep the step's survivors rather than divide by zero
        self.weights = w / total if total > 1e-300 else self._w(k) / self._w(k).sum()

    def outlook_terms(self, delivered: np.ndarray) -> tuple[float, float, float]:
        """(sum w, sum (w / sum w) * delivered, sum (w / sum w)^2), the latter two 0 when the weights sum to 0."""
        total = float(self.weights.sum())
        if total <= 0.0:
            return total, 0.0, 0.0
        w = self.weights / total
        return total, float((w * delivered).sum()), float((w * w).sum())


class CompiledConditionedPredictions(ConditionedPredictions):
    """`ConditionedPredictions` on the compiled path (`companion.watch_kernel`): the same weights and SIs, bit for
    bit, from compiled loops instead of a few dozen numpy calls per step. Exact SI only (the Gaussian reads
    moments, which the numpy class works out in a handful of calls). Its rows come from `rows`
    (`experience.ExperienceRows`: made as they are read), not from whole (T, N) arrays."""

    rows: Any = None  # experience.ExperienceRows or experience.ArrayRows

    @classmethod
    def from_rows(cls, rows, si: SurpriseIndex = ExactSI(), bandwidth=1.0):
        p = cls({}, None, np.full(rows.n, 1.0 / max(rows.n, 1)), bandwidth, si)
        p.rows = rows
        p._table = np.ones(0)
        return p

    @classmethod
    def from_samples(cls, samples: dict[str, np.ndarray], alive: np.ndarray, si: SurpriseIndex = ExactSI(),
                     bandwidth=1.0):
        from companion.experience import ArrayRows

        return cls.from_rows(ArrayRows({m: np.asarray(v, np.int64) for m, v in samples.items()}, alive), si,
                             bandwidth)

    @property
    def horizon(self) -> int:
        return self.rows.horizon

    @property
    def n(self) -> int:
        return self.rows.n

    def predicted(self, marginal: str, k: int) -> np.ndarray:
        return self.rows.values(marginal, k)

    def running(self, k: int) -> np.ndarray:
        return self.rows.alive(k)

    def _w_sum(self, k: int) -> tuple[np.ndarray, float]:
        c = self._step_w
        if c is None or c[0] != k or c[1] is not self.weights:
            w, total = wk.step_weights(self.weights, self.rows.alive(k))
            c = self._step_w = (k, self.weights, w, total)
        return c[2], c[3]

    def surprise(self, k: int, marginal: str, value: int) -> float:
        w, total = self._w_sum(k)
        return wk.si_exact(self.rows.values(marginal, k), w, total, int(value))

    def _exp_table(self, reach: int) -> np.ndarray:
        """exp(-d / bandwidth) for d = 0..reach, by numpy's exp of the same numbers the numpy absorb divides."""
        if len(self._table) <= reach:
            self._table = np.exp(-np.arange(max(reach + 1, 2 * len(self._table), 64)) / self.bandwidth)
        return self._table

    def absorb(self, k: int, observed: dict[str, int]) -> None:
        if not self.covers(k):
            return
        if 1 <= len(observed) <= 2:  # one compiled pass: no stacking of the rows, the checks made in it
            ms = list(observed)
            es = [int(observed[m]) for m in ms]
            v0 = self.rows.values(ms[0], k)
            v1 = self.rows.values(ms[-1], k)
            alive, n = self.rows.alive(k), max(self.rows.n, 1)
            table = self._exp_table(0)
            while True:
                w, total, status = wk.absorb_step(v0, v1, len(ms), es[0], es[-1], alive, n, table)
                if status != 2:
                    break
                table = self._exp_table(2 * len(table))
            if status == 1:  # off the table's whole numbers: the numpy rule
                return ConditionedPredictions.absorb(self, k, observed)
            self._take(w, total, k)
            return
        es = np.array([int(e) for e in observed.values()], np.int64)
        rows = np.stack([self.rows.values(m, k) for m in observed]) if len(es) else np.zeros((0, self.rows.n),
                                                                                             np.int64)
        if len(es) and (es.min() < 0 or rows.min() < 0):  # off the table's whole numbers: the numpy rule
            return ConditionedPredictions.absorb(self, k, observed)
        table = self._exp_table(int(max(es.max(), rows.max())) if len(es) else 0)
        w, total = wk.absorbed(rows, es, self.rows.alive(k), max(self.rows.n, 1), table)
        self._take(w, total, k)

    def _take(self, w: np.ndarray, total: float, k: int) -> None:
        # no particle explains it at all: keep the step's survivors rather than divide by zero
        if total > 1e-300:
            self.weights = w / total
        else:
            w_k, t_k = self._w_sum(k)
            self.weights = w_k / t_k

    def outlook_terms(self, delivered: np.ndarray) -> tuple[float, float, float]:
        return wk.outlook_terms(self.weights, delivered)


def predictive_for(assessment, compiled: bool = False) -> Callable[[Any], Predictive]:
    """How each assessment's experience buffer (`experience.rows_for`) becomes the predictive the spec's
    [assessment] names (predictive, si_method, gaussian_sigma_floor, bandwidth): a maker of one from the rows.
    `compiled`: the conditioned one with the exact SI watches on the compiled path
    (`CompiledConditionedPredictions`, which reads rows as it needs them; the others take them whole)."""
    si = si_for(assessment.si_method, assessment.gaussian_sigma_floor)
    if assessment.predictive == "conditioned":
        if compiled and isinstance(si, ExactSI):
            return partial(CompiledConditionedPredictions.from_rows, si=si, bandwidth=assessment.bandwidth)
        return partial(_of_whole, ConditionedPredictions.from_samples, si=si, bandwidth=assessment.bandwidth)
    if assessment.predictive == "marginal":
        return partial(_of_whole, PredictionTables.from_samples, si=si)
    raise ValueError(f"unknown predictive {assessment.predictive!r}")


def _of_whole(make, rows, **settings) -> Predictive:
    return make(*rows.whole(), **settings)
