"""The chart's two states: unchanged, or changed at some step tau, with what the sensor saw weighing them.

A population's charts go stale at times the prior fit has seen (`change_rate`, tau uniform over
`change_step_lo..change_step_hi`), and once a chart has changed a group of it survives with
probability rho ~ Beta(a_c, b_c) (`changed_trust`, `changed_trust_strength`). One time-invariant
trust cannot say that confirmations before tau are no evidence about the map after it, nor that
at step 0 a change still to come has not happened. Hypotheses here: tau = each step of the
support, and "never" (no change within the mission); the likelihood of what was seen under tau:

    a chart hazard seen at a step >= tau      counts toward the changed state's Beta (a confirmation)
    a refutation at a step >= tau             counts against it (Beta-binomial, so a group kept whole
                                              or lost whole is not counted as independent hazards)
    a refutation before tau, or with "never"  CONTRADICTION_ODDS each: the chart was wrong unchanged
    N hazards no map had found at steps >= tau
                                              ((mu0 + mu1) / mu0)^N, mu0 + mu1 and mu0 the fitted hazards
                                              no chart had per cell, changed and not (`changed_new_per_cell`,
                                              `unchanged_new_per_cell`): the Poisson ratio of the finds. The
                                              cells seen empty are not counted (their exp(-mu1 V) took the
                                              change from rovers that had not yet reached the moved
                                              clusters: those land near the goals, not uniformly;
                                              docs/experiments.md, candidate 3)

Not the default: no shipped prior file sets `change_rate`, because none of the five variants measured
on the training seeds (docs/experiments.md, "A map that goes stale at a known time") met the decision
rule; this is the fourth, the one with the best pooled figures.

Each chart hazard counts once, at the last step it was seen (in view and reported), so a cluster seen
again after tau says the chart held. Under tau > now the chart is unchanged now: the same likelihood
as "never" until tau comes, which is why P(changed by now) rises with the step before any evidence.
"""
from __future__ import annotations

import math

import numpy as np

# P(a chart hazard in view is not reported although the chart holds): sensors and charts are not
# perfect, so one refutation does not prove a change (not fitted: the shipped charts are exact)
CONTRADICTION_ODDS = 0.05


class ChartState:
    def __init__(self, n_chart: int, rate: float, step_lo: int, step_hi: int, trust: float, strength: float,
                 changed_per_cell: float = 0.0, unchanged_per_cell: float = 0.0):
        lo, hi = int(step_lo), int(max(step_lo, step_hi))
        self.taus = np.arange(lo, hi + 1)
        self.log_prior = np.log(np.append(np.full(len(self.taus), rate / len(self.taus)), 1.0 - rate)
                                + 1e-300)
        self.a_c, self.b_c = trust * strength, (1.0 - trust) * strength
        self.last_seen = np.full(n_chart, -1)  # step each chart hazard was last seen in view and reported
        self.refuted_at: list[int] = []  # the step of each refutation (an a-priori hazard or a seen one gone)
        self.step = -1
        # the Poisson rates of hazards no map had per cell: mu0 with the chart unchanged, mu0 + mu1 changed
        self.mu0, self.mu1 = unchanged_per_cell, max(changed_per_cell - unchanged_per_cell, 0.0)
        self.finds = self.mu0 > 0.0 and self.mu1 > 0.0  # else finds are no evidence of a change
        self.found_at: list[tuple[int, int]] = []  # (step, hazards no map had found)
        self._key = self._value = None

    def see(self, step: int, confirmed_ids, refutations: int, found: int = 0) -> None:
        self.step = max(self.step, int(step))
        if len(confirmed_ids):
            self.last_seen[np.asarray(confirmed_ids, int)] = step
        self.refuted_at += [int(step)] * int(refutations)
        if self.finds and found:
            self.found_at.append((int(step), int(found)))

    def posterior(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(P(each hypothesis), whether the chart has changed by now under it, the changed state's Beta (a, b) under
        it), hypotheses the support's taus then "never"; cached while nothing new was seen."""
        key = (self.step, len(self.refuted_at), int(self.last_seen.sum()), len(self.found_at))
        if self._key == key:
            return self._value
        ref = np.array(self.refuted_at, int)
        seen = self.last_seen[self.last_seen >= 0]
        taus = self.taus
        C = (seen[None, :] >= taus[:, None]).sum(axis=1) if len(seen) else np.zeros(len(taus), int)
        R = (ref[None, :] >= taus[:, None]).sum(axis=1) if len(ref) else np.zeros(len(taus), int)
        E = len(ref) - R
        a, b = self.a_c + C, self.b_c + R
        log_like = E * math.log(CONTRADICTION_ODDS) + _log_beta(a, b) - _log_beta(self.a_c, self.b_c)
        if self.found_at:
            f = np.array(self.found_at)
            since = f[None, :, 0] >= taus[:, None]
            log_like = log_like + (since * f[None, :, 1]).sum(axis=1) * math.log1p(self.mu1 / self.mu0)
        log_like = np.append(log_like, len(ref) * math.log(CONTRADICTION_ODDS))
        lp = self.log_prior + log_like
        p = np.exp(lp - lp.max())
        p /= p.sum()
        changed = np.append(taus <= self.step, False)
        self._key, self._value = key, (p, changed, np.append(a, 1.0), np.append(b, 1.0))
        return self._value

    def p_changed(self) -> float:
        """P(the chart has changed by the last step seen)."""
        p, changed, _, _ = self.posterior()
        return float(p[changed].sum())

    def draw_rho(self, n_maps: int, rng: np.random.Generator) -> np.ndarray:
        """(n_maps,) each sampled map's P(a chart group is kept): 1 in the maps whose chart is unchanged now, a
        draw of the changed state's Beta under the map's tau in the others."""
        p, changed, a, b = self.posterior()
        h = np.minimum(np.searchsorted(np.cumsum(p), rng.random(n_maps), side="right"), len(p) - 1)
        rho = np.ones(n_maps)
        ch = changed[h]
        if ch.any():
            rho[ch] = rng.beta(a[h[ch]], b[h[ch]])
        return rho


def _log_beta(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.vectorize(math.lgamma)(a) + np.vectorize(math.lgamma)(b) - np.vectorize(math.lgamma)(a + b)
