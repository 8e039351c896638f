"""The motion model learnt online: how often the vehicle's commanded action slips, in and out of dust.

The transition function replaces the commanded action by one of the other three with
probability p_a everywhere, and inside dust the result slips again with probability p_d. What
the companion can see is whether the cell the vehicle reached is the one the commanded action
leads to. Outside dust that mismatch happens with probability p_a; inside dust with

    s_d = 1 - [(1 - p_a)(1 - p_d) + p_a p_d / 3]     (two slips cancel when their offsets sum to 4)

so each is a Bernoulli rate with a conjugate Beta posterior,

    p_a ~ Beta(n0 p_a0 + slips_out, n0 (1 - p_a0) + kept_out)
    s_d ~ Beta(n0 s_d0 + slips_dust, n0 (1 - s_d0) + kept_dust)

with the prior means (p_a0, s_d0) from the spec's [vehicle] table, each moved by a shift on the
log-odds scale (`shifted`; the prior fit learns it from a population whose truths slip otherwise
than their specs say, 0 keeps [vehicle]'s value), and n0 pseudo-observations.
A rollout's model draws (p_a, s_d) and inverts the second line: p_d = (s_d - p_a) / (1 - 4 p_a / 3).
Moves the grid edge blocks tell nothing (a slip into the edge and a kept move can look alike
only when the commanded move is itself blocked), so those steps are not counted.

With `components` (a prior file's `[[prior.motion_components]]`) the prior is instead a mixture: each
component j a pair of such Betas, centred by its own shifts and worth its own strengths, at weight w_j. The
counts are the same; a component's weight is updated by their Beta-binomial likelihood under it,

    w_j' ~ w_j B(a_j + slips_out, b_j + kept_out) / B(a_j, b_j) x (the same in dust)

and each draw picks a component by w' and then (p_a, s_d) from its Betas with the counts added. A population
whose truths sit at a few points (the shipped one: four) is its own prior that way: what a rover learns of
p_a then also says what it should expect in dust, which two independent Betas cannot (docs/experiments.md,
candidate F).
"""
from __future__ import annotations

import math

import numpy as np


def dust_total_slip(p_a, p_d):
    """P(the reached cell differs from the commanded one | in dust)."""
    return 1.0 - ((1.0 - p_a) * (1.0 - p_d) + p_a * p_d / 3.0)


def dust_slip_from_total(s_d, p_a):
    """Invert `dust_total_slip` for p_d (clipped to [0, 1])."""
    denom = np.maximum(1.0 - 4.0 * np.asarray(p_a) / 3.0, 1e-9)
    # np.clip's values by np.maximum and np.minimum (NaN stays NaN in both), at a fifth of its fixed cost
    return np.minimum(np.maximum((np.asarray(s_d) - p_a) / denom, 0.0), 1.0)


def shifted(p: float, shift: float) -> float:
    """p moved by `shift` on the log-odds scale; 0 and 1 (a spec's "never" and "always") stay put."""
    if shift == 0.0 or not 0.0 < p < 1.0:
        return float(p)
    return float(1.0 / (1.0 + math.exp(-(math.log(p / (1.0 - p)) + shift))))


class MotionBelief:
    def __init__(self, action_noise: float, dust_slip: float, strength: float = 20.0, dust_strength: float | None = None,
                 shift: float = 0.0, dust_shift: float = 0.0, components=()):
        # components: (weight, shift, dust_shift, strength, dust_strength) each; () keeps the one pair of Betas
        self.mixture = _Mixture(action_noise, dust_slip, components) if len(components) else None
        # the dust centre is the spec's total slip shifted, not the total slip of a shifted action_noise:
        # the fit reads each rate's truths apart
        s0 = shifted(float(dust_total_slip(action_noise, dust_slip)), dust_shift)
        action_noise = shifted(float(action_noise), shift)
        dust_strength = strength if dust_strength is None else dust_strength
        # a spec may say "never slips" (0) or "always" (1): a Beta needs both counts above zero,
        # so half a pseudo-observation keeps the other outcome possible
        floor = 0.5
        self.out = [max(strength * action_noise, floor), max(strength * (1.0 - action_noise), floor)]  # p_a
        self.dust = [max(dust_strength * s0, floor), max(dust_strength * (1.0 - s0), floor)]  # s_d

    def observe(self, commanded_cell: int, start_cell: int, reached_cell: int, in_dust: bool) -> None:
        """One step: the cell the commanded action leads to from start_cell, and the one reached."""
        if commanded_cell == start_cell:  # commanded into the edge: a slip may look the same
            return
        counts = self.dust if in_dust else self.out
        counts[0 if reached_cell != commanded_cell else 1] += 1.0
        if self.mixture is not None:
            self.mixture.observe(in_dust, reached_cell != commanded_cell)

    @property
    def action_noise(self) -> float:
        if self.mixture is not None:
            return self.mixture.means()[0]
        a, b = self.out
        return a / (a + b)

    @property
    def dust_slip(self) -> float:
        if self.mixture is not None:
            return float(dust_slip_from_total(self.mixture.means()[1], self.action_noise))
        a, b = self.dust
        return float(dust_slip_from_total(a / (a + b), self.action_noise))

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """n draws of (p_a, p_d) from the posterior."""
        if self.mixture is not None:
            return self.mixture.sample(n, rng)
        p_a = rng.beta(*self.out, n)
        s_d = rng.beta(*self.dust, n)
        return p_a, dust_slip_from_total(s_d, p_a)


class _Mixture:
    """The mixture prior's components and the counted steps (`MotionBelief` keeps the one-pair counts beside)."""

    def __init__(self, action_noise: float, dust_slip: float, components):
        c = np.asarray(components, float).reshape(-1, 5)
        if (c[:, 0] <= 0.0).any() or (c[:, 3:] <= 0.0).any():
            raise ValueError("motion components need weights and strengths above 0")
        s_spec = float(dust_total_slip(action_noise, dust_slip))
        floor = 0.5  # as the one pair's: a Beta needs both counts above zero
        pa = np.array([shifted(float(action_noise), d) for d in c[:, 1]])
        sd = np.array([shifted(s_spec, d) for d in c[:, 2]])
        self.log_w = np.log(c[:, 0] / c[:, 0].sum())
        self.out0 = np.stack([np.maximum(c[:, 3] * pa, floor), np.maximum(c[:, 3] * (1.0 - pa), floor)])
        self.dust0 = np.stack([np.maximum(c[:, 4] * sd, floor), np.maximum(c[:, 4] * (1.0 - sd), floor)])
        self.counts = np.zeros(4)  # slips out of dust, kept out of dust, slips in dust, kept in dust
        self._key, self._post = None, None

    def observe(self, in_dust: bool, slipped: bool) -> None:
        self.counts[(2 if in_dust else 0) + (0 if slipped else 1)] += 1.0

    def posterior(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(each component's posterior weight, its out-of-dust Beta (2, J), its in-dust Beta (2, J))."""
        key = tuple(self.counts)
        if self._key != key:
            out = self.out0 + self.counts[:2, None]
            dust = self.dust0 + self.counts[2:, None]
            lw = self.log_w + _log_beta(out) - _log_beta(self.out0) + _log_beta(dust) - _log_beta(self.dust0)
            w = np.exp(lw - lw.max())
            self._key, self._post = key, (w / w.sum(), out, dust)
        return self._post

    def means(self) -> tuple[float, float]:
        """The posterior means of p_a and of the total slip in dust."""
        w, out, dust = self.posterior()
        return float((w * out[0] / out.sum(axis=0)).sum()), float((w * dust[0] / dust.sum(axis=0)).sum())

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        w, out, dust = self.posterior()
        j = np.minimum(np.searchsorted(np.cumsum(w), rng.random(n), side="right"), len(w) - 1)
        p_a = rng.beta(out[0, j], out[1, j])
        s_d = rng.beta(dust[0, j], dust[1, j])
        return p_a, dust_slip_from_total(s_d, p_a)


def _log_beta(ab: np.ndarray) -> np.ndarray:
    """log B(a, b) per column of a (2, J) array."""
    lg = np.vectorize(math.lgamma)
    return lg(ab[0]) + lg(ab[1]) - lg(ab[0] + ab[1])
