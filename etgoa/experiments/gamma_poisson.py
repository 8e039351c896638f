"""Empirical Bayes for the belief's unmapped-hazard rate: the Gamma(alpha0, beta0) per cell that maximises
the marginal likelihood of the hazard counts seen per mission (lab-side: it needs scipy).

The belief (`companion.map_belief`) updates its rate as one shared by the cells it pools: N sightings over
V cells seen turn Gamma(alpha0, beta0) into Gamma(alpha0 + N, beta0 + V). Under that model a mission's
count over its C cells, n | lambda ~ Poisson(lambda C), lambda ~ Gamma(alpha0, beta0), is negative
binomial: NB(shape alpha0, p = beta0 / (beta0 + C)), mean alpha0 C / beta0, variance mean (1 + C / beta0).
The MLE of the mean is the sample mean whatever the shape (the NB's score in its mean is
sum(x - m) (s / (m (m + s)))), so the fit is a 1-D profile likelihood in the shape, solved by
`scipy.optimize.minimize_scalar` on log shape (bounded: no starting point to choose, and a flat
likelihood at large shape, a Poisson, is the cap, not a failure).

Why not the method of moments: on a population of mostly empty worlds and a few crowded ones the sample
variance is dominated by the crowded ones and the moments give a shape several times the MLE's: a prior
that predicts zero hazards in far fewer missions than there are, and lets fewer sightings move it.
One Gamma cannot hold two modes (most missions none, some many); the MLE is the one Gamma whose
predictive (P(0) above all) is closest to the population's in the likelihood's sense: a small shape,
a prior worth few cells, that the first sightings or empty views overrule.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import gammaln

SHAPE_BOUNDS = (1e-4, 1e6)  # beyond 1e6 the NB is a Poisson to every digit a count shows


def nb_loglik(shape: float, mean: float, x: np.ndarray, w: np.ndarray) -> float:
    """sum_i w_i log NB(x_i; shape, mean)."""
    s, m = shape, mean
    return float((w * (gammaln(x + s) - gammaln(s) - gammaln(x + 1.0)
                       + s * np.log(s / (s + m)) + x * np.log(m / (s + m)))).sum())


def fit_counts(pairs, cells: float) -> tuple[float, float, float]:
    """(alpha0, beta0 in cells, mean count) of the per-cell Gamma maximising the weighted NB likelihood of
    `pairs` = (weight, count) per mission over `cells` cells each. No overdispersion (or no hazards at
    all) gives the shape bound: a rate known exactly."""
    w = np.array([a for a, _ in pairs], float)
    x = np.array([b for _, b in pairs], float)
    m = float((w * x).sum() / w.sum())
    if m <= 0:  # no mission had any: the likelihood has no maximum; a weak prior of 1e-3 per mission
        return SHAPE_BOUNDS[0], SHAPE_BOUNDS[0] * cells / 1e-3, 0.0
    lo, hi = np.log(SHAPE_BOUNDS[0]), np.log(SHAPE_BOUNDS[1])
    res = minimize_scalar(lambda t: -nb_loglik(float(np.exp(t)), m, x, w), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-6})
    s = float(np.exp(res.x))
    # the total rate Lambda = lambda C ~ Gamma(s, s / m), so per cell the rate parameter is s C / m
    return s, s * cells / m, m


def p_zero(alpha0: float, beta0: float, cells: float) -> float:
    """P(no hazard in a mission of `cells` cells) under the Gamma(alpha0, beta0) per cell."""
    return float((beta0 / (beta0 + cells)) ** alpha0)
